//! What the tracker reports: per-frame results with timings, the
//! checkpointable state and the final reconstruction.

use gsgtrack_lie::rng::Rng;
use gsgtrack_lie::{LieGroup, SE3};
use gsgtrack_prune::EdgeRecord;
use gsgtrack_splat::{Adam, GaussianModel};
use gsgtrack_structure::StructureSnapshot;
use serde::{Deserialize, Serialize};

use crate::keyframes::Keyframe;
use crate::structure::GeometricSummary;

/// How a frame's pose was obtained.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FrameStatus {
    /// The first frame: the object frame is defined here.
    Initialised,
    /// Tracked from the previous pose.
    Tracked,
    /// Recovered by relocalisation against the keyframes.
    Relocalised,
    /// No mask: the previous pose is repeated.
    Lost,
}

/// Wall time of a frame's phases, seconds.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Timings {
    /// Cropping.
    pub crop: f64,
    /// Pair-prior calls.
    pub prior: f64,
    /// Pose tracking (and relocalisation).
    pub tracking: f64,
    /// Structure graph: edges, pruning, geometric optimisation.
    pub graph: f64,
    /// Insertion, refinement, pruning of the model.
    pub mapping: f64,
    /// Everything.
    pub total: f64,
}

/// What happened on one frame (one entry of `run.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameResult {
    /// Frame index.
    pub frame: usize,
    /// The estimate (object frame: the first camera's axes, origin at the
    /// first frame's object centroid).
    pub cam_from_obj: SE3<f64>,
    /// The pose tracking started from (step 4: the previous pose, turned
    /// by the constant-velocity prediction when it is on).
    pub start_cam_from_obj: SE3<f64>,
    /// The pose after tracking, before the structure graph and mapping.
    pub tracked_cam_from_obj: SE3<f64>,
    /// The pose the frame reported online, when the final refinement
    /// (`mapping.final_refine_poses`) has since moved `cam_from_obj`.
    #[serde(default)]
    pub online_cam_from_obj: Option<SE3<f64>>,
    /// The rotation tracking alone contributed: the angle from the
    /// starting pose to the tracked one, degrees (the rest of the frame's
    /// rotation came from the prediction, the graph or the mapping).
    pub tracking_rotation_deg: f64,
    /// How it was obtained.
    pub status: FrameStatus,
    /// Became a keyframe.
    pub keyframe: bool,
    /// Tracking iterations.
    pub tracking_iterations: usize,
    /// Tracking loss at the end.
    pub tracking_loss: f64,
    /// Silhouette IoU after tracking.
    pub iou: f64,
    /// Mean refinement loss (keyframes).
    pub mapping_loss: Option<f64>,
    /// The geometric optimisation (keyframes with edges).
    pub geometric: Option<GeometricSummary>,
    /// Pruner verdicts on this keyframe's edges.
    pub pruning: Vec<EdgeRecord>,
    /// The rotation averaging over the keyframes (`graph.rotation_averaging`).
    #[serde(default)]
    pub rotations: Option<gsgtrack_structure::RotationAveragingReport>,
    /// Gaussians after the frame.
    pub gaussians: usize,
    /// Phase timings.
    pub seconds: Timings,
}

impl FrameResult {
    /// A frame's result before tracking details: `cam_from_obj` as both
    /// the final and the tracked pose, no keyframe, no graph, no mapping.
    pub(crate) fn new(
        frame: usize,
        cam_from_obj: SE3<f64>,
        status: FrameStatus,
        gaussians: usize,
    ) -> Self {
        Self {
            frame,
            cam_from_obj,
            start_cam_from_obj: cam_from_obj,
            tracked_cam_from_obj: cam_from_obj,
            online_cam_from_obj: None,
            tracking_rotation_deg: 0.0,
            status,
            keyframe: false,
            tracking_iterations: 0,
            tracking_loss: 0.0,
            iou: 0.0,
            mapping_loss: None,
            geometric: None,
            pruning: Vec::new(),
            rotations: None,
            gaussians,
            seconds: Timings::default(),
        }
    }
}

/// Moves every frame's reported pose by the keyframes' final poses
/// (`mapping.final_refine_poses`): a keyframe `k` whose final pose is
/// `T'_k` takes it, and every other frame `i` keeps its pose relative to
/// its keyframes, `T'_i = T_i D_i` with `D_k = T_k^-1 T'_k` (the correction
/// in the object frame, which leaves `T_i T_k^-1`, the camera's motion
/// from keyframe `k` to frame `i`, as it was) and `D_i` the geodesic
/// interpolation between the corrections of the keyframes on either side
/// of `i` by frame index (the nearest one's before the first and after the
/// last). `keyframe_poses` are `(frame, final pose)` pairs in any order;
/// frames without a result are ignored. The online pose goes to
/// `online_cam_from_obj` of every frame that moved. Returns how many did.
pub fn carry_keyframe_poses(
    results: &mut [FrameResult],
    keyframe_poses: &[(usize, SE3<f64>)],
) -> usize {
    // (frame, correction, final pose).
    let mut anchors: Vec<(usize, SE3<f64>, SE3<f64>)> = keyframe_poses
        .iter()
        .filter_map(|&(frame, pose)| {
            let r = results.iter().find(|r| r.frame == frame)?;
            Some((frame, r.cam_from_obj.between(&pose), pose))
        })
        .collect();
    anchors.sort_by_key(|a| a.0);
    anchors.dedup_by_key(|a| a.0);
    let (Some(first), Some(last)) = (anchors.first().copied(), anchors.last().copied()) else {
        return 0;
    };
    let mut moved = 0;
    for r in results.iter_mut() {
        // `anchors[j - 1].0 < r.frame <= anchors[j].0`.
        let j = anchors.partition_point(|a| a.0 < r.frame);
        let (d, exact) = match anchors.get(j) {
            Some(a) if a.0 == r.frame => (a.1, Some(a.2)),
            _ if r.frame < first.0 => (first.1, None),
            _ if r.frame > last.0 => (last.1, None),
            _ => {
                let ((f0, d0, _), (f1, d1, _)) = (anchors[j - 1], anchors[j]);
                let t = (r.frame - f0) as f64 / (f1 - f0) as f64;
                (d0.interpolate(&d1, t), None)
            }
        };
        if d.log().norm() < 1e-12 {
            continue;
        }
        let online = r.online_cam_from_obj.unwrap_or(r.cam_from_obj);
        r.cam_from_obj = exact.unwrap_or_else(|| r.cam_from_obj.compose(&d));
        r.online_cam_from_obj = Some(online);
        moved += 1;
    }
    moved
}

/// Carries the newest keyframe's correction back over the frames tracked
/// since the keyframe before it (`keyframe.carry_back_correction`, ours).
/// The last result must be a keyframe `b` whose pose the graph and mapping
/// moved from the tracked one, `T_b = T_b^track C_b` (`C_b` in the object
/// frame). Tracking drifts from the previous keyframe `a` to `b` (its
/// error grows with the distance from `a`), so each frame `i` between them
/// takes the share `(i - a) / (b - a)` of `C_b`, geodesically:
/// `T'_i = T_i C_b^t`, the online pose going to `online_cam_from_obj`.
/// Nothing moves unless `a` exists and every frame from `a + 1` to `b` was
/// tracked (a relocalisation or a lost frame breaks the chain). Returns how
/// many frames moved.
pub fn carry_back_correction(results: &mut [FrameResult]) -> usize {
    let Some((last, earlier)) = results.split_last_mut() else {
        return 0;
    };
    if !last.keyframe || last.status != FrameStatus::Tracked {
        return 0;
    }
    let Some(a) = earlier.iter().rposition(|r| r.keyframe) else {
        return 0;
    };
    let a_frame = earlier[a].frame;
    let between = &mut earlier[a + 1..];
    if between.iter().any(|r| r.status != FrameStatus::Tracked) {
        return 0;
    }
    let correction = last.tracked_cam_from_obj.between(&last.cam_from_obj);
    if correction.log().norm() < 1e-12 {
        return 0;
    }
    let span = (last.frame - a_frame) as f64;
    for r in between.iter_mut() {
        let t = (r.frame - a_frame) as f64 / span;
        let online = r.online_cam_from_obj.unwrap_or(r.cam_from_obj);
        r.cam_from_obj = r
            .cam_from_obj
            .compose(&SE3::identity().interpolate(&correction, t));
        r.online_cam_from_obj = Some(online);
    }
    between.len()
}

/// Everything needed to continue a run (checkpoints).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TrackerState {
    /// The 3DGS model (object frame).
    pub model: GaussianModel,
    /// Its optimiser.
    pub adam: Adam,
    /// Frame that inserted each Gaussian.
    pub tags: Vec<u32>,
    /// The structure graph.
    pub graph: StructureSnapshot,
    /// Keyframes.
    pub keyframes: Vec<Keyframe>,
    /// Last pose.
    pub last_pose: Option<SE3<f64>>,
    /// The previous frame was lost.
    pub lost: bool,
    /// Metric scale applied to the first pointmap.
    pub scale: f64,
    /// Object diameter estimate, metres.
    pub diameter: f64,
    /// The generator.
    pub rng: Rng,
    /// Per-frame results so far (the pruner verdicts included).
    pub results: Vec<FrameResult>,
}

/// The tracker's end product.
#[derive(Clone, Debug)]
pub struct Reconstruction {
    /// The 3DGS model in the object frame.
    pub model: GaussianModel,
    /// Per-frame results (poses included).
    pub results: Vec<FrameResult>,
    /// The fused point cloud of the keyframes' optimised depths
    /// (confidence > 2), object frame, before downsampling.
    pub fused_points: Vec<[f64; 3]>,
    /// Colours of the fused points.
    pub fused_colors: Vec<[f32; 3]>,
    /// Object diameter estimate.
    pub diameter: f64,
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // test code: a panic is the failure report

    use super::*;
    use nalgebra::Vector6;

    fn pose(x: f64, yaw: f64) -> SE3<f64> {
        SE3::exp(&Vector6::new(x, 0.01 * x, 0.5 + x, 0.1 * yaw, yaw, 0.0))
    }

    fn results(n: usize) -> Vec<FrameResult> {
        (0..n)
            .map(|i| {
                FrameResult::new(
                    i,
                    pose(0.01 * i as f64, 0.05 * i as f64),
                    FrameStatus::Tracked,
                    0,
                )
            })
            .collect()
    }

    fn close(a: &SE3<f64>, b: &SE3<f64>) -> f64 {
        a.local(b).norm()
    }

    #[test]
    fn keyframes_take_their_final_poses_and_the_frames_between_keep_their_motion() {
        let mut r = results(9);
        let before = r.clone();
        let d2 = SE3::exp(&Vector6::new(0.003, -0.002, 0.001, 0.02, -0.01, 0.005));
        let d6 = SE3::exp(&Vector6::new(-0.001, 0.004, 0.0, -0.01, 0.03, 0.0));
        // Frame 0 (the gauge) keeps its pose; 2 and 6 move.
        let kf = [
            (6, before[6].cam_from_obj.compose(&d6)),
            (0, before[0].cam_from_obj),
            (2, before[2].cam_from_obj.compose(&d2)),
        ];
        let moved = carry_keyframe_poses(&mut r, &kf);
        for &(f, p) in &kf {
            assert_eq!(r[f].cam_from_obj, p, "frame {f}");
        }
        // The gauge did not move, so it records no online pose.
        assert_eq!(r[0].cam_from_obj, before[0].cam_from_obj);
        assert_eq!(r[0].online_cam_from_obj, None);
        assert_eq!(moved, 8);
        // Frame 1: halfway between the identity and frame 2's correction.
        let d1 = SE3::identity().interpolate(&d2, 0.5);
        assert!(close(&r[1].cam_from_obj, &before[1].cam_from_obj.compose(&d1)) < 1e-12);
        // Frame 4: halfway between frame 2's and frame 6's.
        let d4 = d2.interpolate(&d6, 0.5);
        assert!(close(&r[4].cam_from_obj, &before[4].cam_from_obj.compose(&d4)) < 1e-12);
        // After the last keyframe: its correction, so the camera's motion
        // from keyframe 6 to frames 7 and 8 is what it was.
        for i in 7..9 {
            let was = before[i]
                .cam_from_obj
                .compose(&before[6].cam_from_obj.inverse());
            let now = r[i].cam_from_obj.compose(&r[6].cam_from_obj.inverse());
            assert!(close(&was, &now) < 1e-12, "frame {i}");
            assert_eq!(r[i].online_cam_from_obj, Some(before[i].cam_from_obj));
        }
    }

    /// Frames 0 and 3 are keyframes; 3's pose was corrected from the
    /// tracked one by `c`.
    fn corrected_at_3(c: &SE3<f64>) -> Vec<FrameResult> {
        let mut r = results(4);
        r[0].keyframe = true;
        r[3].keyframe = true;
        r[3].tracked_cam_from_obj = r[3].cam_from_obj;
        r[3].cam_from_obj = r[3].cam_from_obj.compose(c);
        r
    }

    #[test]
    fn a_keyframes_correction_is_carried_back_by_each_frames_share() {
        let c = SE3::exp(&Vector6::new(0.004, -0.002, 0.003, 0.03, -0.02, 0.01));
        let mut r = corrected_at_3(&c);
        let before = r.clone();
        assert_eq!(carry_back_correction(&mut r), 2);
        // The keyframes keep their poses; frames 1 and 2 take a third and
        // two thirds of the correction.
        for i in [0, 3] {
            assert_eq!(r[i], before[i], "frame {i}");
        }
        for (i, t) in [(1, 1.0 / 3.0), (2, 2.0 / 3.0)] {
            let want = before[i]
                .cam_from_obj
                .compose(&SE3::identity().interpolate(&c, t));
            assert!(close(&r[i].cam_from_obj, &want) < 1e-12, "frame {i}");
            assert_eq!(r[i].online_cam_from_obj, Some(before[i].cam_from_obj));
        }
        // Frame 2 takes two of frame 1's steps: the share is geodesic.
        let step = before[1].cam_from_obj.between(&r[1].cam_from_obj);
        let twice = before[2].cam_from_obj.compose(&step).compose(&step);
        assert!(close(&r[2].cam_from_obj, &twice) < 1e-12);
    }

    #[test]
    fn nothing_is_carried_back_across_a_broken_chain_or_from_a_frame_that_is_no_keyframe() {
        let c = SE3::exp(&Vector6::new(0.004, -0.002, 0.003, 0.03, -0.02, 0.01));
        // A relocalised frame between the keyframes.
        let mut r = corrected_at_3(&c);
        r[1].status = FrameStatus::Relocalised;
        let before = r.clone();
        assert_eq!(carry_back_correction(&mut r), 0);
        assert_eq!(r, before);
        // The newest result is not a keyframe.
        let mut r = corrected_at_3(&c);
        r[3].keyframe = false;
        let before = r.clone();
        assert_eq!(carry_back_correction(&mut r), 0);
        assert_eq!(r, before);
        // No earlier keyframe.
        let mut r = corrected_at_3(&c);
        r[0].keyframe = false;
        assert_eq!(carry_back_correction(&mut r), 0);
        // No correction.
        let mut r = corrected_at_3(&SE3::identity());
        assert_eq!(carry_back_correction(&mut r), 0);
        assert_eq!(carry_back_correction(&mut []), 0);
    }

    #[test]
    fn carrying_twice_keeps_the_first_online_pose_and_nothing_moves_without_keyframes() {
        let mut r = results(4);
        let before = r.clone();
        assert_eq!(carry_keyframe_poses(&mut r, &[]), 0);
        // A keyframe the results do not hold is ignored.
        assert_eq!(carry_keyframe_poses(&mut r, &[(10, pose(0.3, 0.3))]), 0);
        assert_eq!(r, before);
        let d = SE3::exp(&Vector6::new(0.002, 0.0, 0.0, 0.0, 0.01, 0.0));
        carry_keyframe_poses(&mut r, &[(1, before[1].cam_from_obj.compose(&d))]);
        let once = r.clone();
        carry_keyframe_poses(&mut r, &[(1, once[1].cam_from_obj.compose(&d))]);
        for i in 0..4 {
            assert_eq!(r[i].online_cam_from_obj, Some(before[i].cam_from_obj));
            let twice = before[i].cam_from_obj.compose(&d).compose(&d);
            assert!(close(&r[i].cam_from_obj, &twice) < 1e-12, "frame {i}");
        }
    }
}
