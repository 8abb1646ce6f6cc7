//! Each tracker step on its own (docs/ARCHITECTURE.md's table): the Gaussian
//! map's invariant, the keyframe test and store, the starting pose,
//! relocalisation's PnP on placed points, and a custom pruner chain reaching
//! the tracker through the builder.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

mod common;

use gsgtrack_lie::rng::Rng;
use gsgtrack_lie::{Action, LieGroup, SE3, SO3};
use gsgtrack_prune::{EdgeContext, PruneError, Pruner, PrunerChain, Verdict};
use gsgtrack_splat::{CpuRenderer, LearningRates};
use gsgtrack_structure::Pinhole;
use gsgtrack_track::config::{KeyframeConfig, RelocConfig, TrackingConfig};
use gsgtrack_track::init::robust_extent;
use gsgtrack_track::insert::Candidate;
use gsgtrack_track::keyframes::{Keyframe, KeyframeStore};
use gsgtrack_track::map::GaussianMap;
use gsgtrack_track::reloc::{Placed, pnp_placed};
use gsgtrack_track::tracking::predict_start;
use gsgtrack_track::{Frame, FrameStatus, Tracker, TrackerConfig, View};
use nalgebra::{Vector3, Vector6};

/// A frame whose mask is a centred square covering half of each side.
fn square_frame(index: usize, w: usize, h: usize) -> Frame {
    let mask = (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            x >= w / 4 && x < 3 * w / 4 && y >= h / 4 && y < 3 * h / 4
        })
        .collect();
    Frame {
        index,
        width: w,
        height: h,
        rgb: (0..3 * w * h).map(|i| (i % 7) as f32 / 7.0).collect(),
        mask,
        occluder: None,
        intrinsics: Pinhole::new(60.0, 60.0, w as f64 / 2.0, h as f64 / 2.0),
        depth: None,
    }
}

fn view(index: usize) -> View {
    View::of(&square_frame(index, 64, 64), [32, 32], 0.1).unwrap()
}

fn keyframe(frame: usize, cam_from_obj: SE3<f64>) -> Keyframe {
    let v = view(frame);
    let n = v.pixels();
    Keyframe {
        view: v,
        cam_from_obj,
        depth: vec![0.5; n],
        confidence: vec![5.0; n],
        surround: None,
    }
}

/// A pose turned `deg` degrees about the camera's y axis, 0.5 m ahead.
fn turned(deg: f64) -> SE3<f64> {
    SE3::from_parts(
        SO3::exp(&Vector3::new(0.0, deg.to_radians(), 0.0)),
        Vector3::new(0.0, 0.0, 0.5),
    )
}

#[test]
fn the_map_keeps_tags_in_step_with_the_model() {
    let mut map = GaussianMap::new(LearningRates::default()).unwrap();
    let v = view(3);
    let cands: Vec<Candidate> = (0..v.pixels())
        .filter(|&i| v.mask[i])
        .map(|i| Candidate {
            pixel: i,
            point: Vector3::new((i % 32) as f64 * 0.01, (i / 32) as f64 * 0.01, 0.0),
            normal: Vector3::new(0.0, 0.0, -1.0),
            color: [0.5; 3],
            confidence: 3.0,
            footprint: 0.01,
        })
        .collect();
    let mut rng = Rng::new(7);
    // Each sample with one companion behind it.
    let added = map.insert(&v, &cands, 8, 100, 1, 3, &mut rng);
    assert!(added > 0 && added.is_multiple_of(2), "added {added}");
    assert_eq!(map.len(), added);
    assert_eq!(map.tags().len(), map.len());
    assert!(map.tags().iter().all(|&t| t == 3));
    let first = map.len();
    let second = map.insert(&v, &cands, 8, 50, 0, 9, &mut rng);
    assert_eq!(map.len(), first + second);
    assert_eq!(map.tags().len(), map.len());
    assert_eq!(
        map.tags().iter().filter(|&&t| t == 9).count(),
        map.len() - first
    );
    // Dropping every Gaussian of frame 3 leaves exactly frame 9's.
    let keep: Vec<bool> = map.tags().iter().map(|&t| t == 9).collect();
    let means_kept: Vec<[f32; 3]> = (0..map.len())
        .filter(|&g| keep[g])
        .map(|g| map.model().means[g])
        .collect();
    map.retain(&keep);
    assert_eq!(map.len(), means_kept.len());
    assert!(map.tags().iter().all(|&t| t == 9));
    assert_eq!(map.model().means, means_kept);
    // A checkpoint whose tags do not match its model is refused by name.
    let (model, adam, mut tags) = map.into_parts();
    tags.push(1);
    let err = GaussianMap::from_parts(model, adam, tags).unwrap_err();
    assert!(err.to_string().contains("insertion tags"), "{err}");
}

#[test]
fn the_keyframe_test_needs_rotation_or_an_interval() {
    let cfg = KeyframeConfig {
        rotation_threshold_deg: 10.0,
        max_interval: 0,
        max_keyframes: 0,
        carry_back_correction: true,
    };
    let mut store = KeyframeStore::new();
    assert!(
        store.is_keyframe(0, &turned(0.0), &cfg),
        "an empty store takes any frame"
    );
    store.push(keyframe(0, turned(0.0)), 0);
    store.push(keyframe(5, turned(20.0)), 0);
    assert!(!store.is_keyframe(9, &turned(9.0), &cfg));
    assert!(
        !store.is_keyframe(9, &turned(25.0), &cfg),
        "5 degrees from frame 5"
    );
    assert!(store.is_keyframe(9, &turned(30.5), &cfg));
    assert!(store.is_keyframe(9, &turned(-10.5), &cfg));
    let every_3 = KeyframeConfig {
        max_interval: 3,
        ..cfg
    };
    assert!(!store.is_keyframe(7, &turned(20.0), &every_3));
    assert!(store.is_keyframe(8, &turned(20.0), &every_3));
}

#[test]
fn a_full_store_drops_the_most_redundant_keyframe_never_the_first_or_newest() {
    let mut store = KeyframeStore::new();
    for (f, deg) in [(0, 0.0), (1, 30.0), (2, 31.0), (3, 60.0)] {
        assert!(store.push(keyframe(f, turned(deg)), 4).is_empty());
    }
    // Frames 1 and 2 are 1 degree apart: the older of the two goes.
    assert_eq!(store.push(keyframe(4, turned(90.0)), 4), vec![1]);
    let frames: Vec<usize> = store.as_slice().iter().map(|k| k.view.frame).collect();
    assert_eq!(frames, vec![0, 2, 3, 4]);
    // The newest stays even when it is the most redundant: its twin goes.
    assert_eq!(store.push(keyframe(5, turned(90.5)), 4), vec![4]);
    assert_eq!(store.last().unwrap().view.frame, 5);
    assert_eq!(store.as_slice()[0].view.frame, 0);
    let frames: Vec<usize> = store.as_slice().iter().map(|k| k.view.frame).collect();
    assert_eq!(frames, vec![0, 2, 3, 5]);
    assert!(store.find(4).is_none() && store.find(3).is_some());
}

#[test]
fn tracking_starts_from_the_keyframes_rotation_rate() {
    let mut cfg = TrackingConfig::default();
    let kfs = [keyframe(0, turned(0.0)), keyframe(4, turned(8.0))];
    let last = turned(10.0);
    // 8 degrees over 4 frames: 2 degrees a frame, about the object centre.
    let start = predict_start(&kfs, Some(last), false, &cfg);
    assert!((start.rotation_distance(&turned(12.0))).to_degrees() < 1e-9);
    assert_eq!(start.translation(), last.translation());
    // After a lost frame, or with the option off: the previous pose.
    assert_eq!(predict_start(&kfs, Some(last), true, &cfg), last);
    cfg.constant_velocity = false;
    assert_eq!(predict_start(&kfs, Some(last), false, &cfg), last);
    assert_eq!(predict_start(&[], None, false, &cfg), SE3::identity());
}

#[test]
fn the_rotation_rate_over_a_longer_span_averages_the_keyframes() {
    // Keyframes every 3 frames, the middle one corrected 3 degrees too far.
    let kfs = [
        keyframe(0, turned(0.0)),
        keyframe(3, turned(6.0)),
        keyframe(6, turned(9.0)),
    ];
    let last = turned(9.0);
    let one = TrackingConfig::default();
    assert_eq!(one.velocity_span, 1);
    // Last interval: 3 degrees over 3 frames.
    let start = predict_start(&kfs, Some(last), false, &one);
    assert!((start.rotation_distance(&turned(10.0))).to_degrees() < 1e-9);
    // Two intervals: 9 degrees over 6 frames.
    let two = TrackingConfig {
        velocity_span: 2,
        ..TrackingConfig::default()
    };
    let start = predict_start(&kfs, Some(last), false, &two);
    assert!((start.rotation_distance(&turned(10.5))).to_degrees() < 1e-9);
    // Fewer keyframes than the span needs: the longest span there is.
    let three = TrackingConfig {
        velocity_span: 3,
        ..TrackingConfig::default()
    };
    let start = predict_start(&kfs, Some(last), false, &three);
    assert!((start.rotation_distance(&turned(10.5))).to_degrees() < 1e-9);
    let start = predict_start(&kfs[..2], Some(last), false, &three);
    assert!((start.rotation_distance(&turned(11.0))).to_degrees() < 1e-9);
}

#[test]
fn pnp_on_placed_points_recovers_the_pose_and_writes_depth() {
    let v = view(2);
    let truth = SE3::exp(&Vector6::new(0.01, -0.02, 0.6, 0.1, -0.2, 0.05));
    // Object points on a bumpy surface seen through every mask pixel.
    let obj_from_cam = truth.inverse();
    let points: Vec<Option<Vector3<f64>>> = (0..v.pixels())
        .map(|i| {
            v.mask[i].then(|| {
                let z = 0.6 + 0.02 * ((i % 5) as f64 - 2.0);
                obj_from_cam.act(&v.intrinsics.unproject_pixel(i, v.width(), z))
            })
        })
        .collect();
    let placed = Placed {
        points,
        confidence: vec![4.0; v.pixels()],
    };
    let cfg = RelocConfig::default();
    let (inliers, pose) = pnp_placed(&placed, &v, &cfg).unwrap();
    assert_eq!(inliers, v.mask.iter().filter(|&&m| m).count());
    assert!(pose.rotation_distance(&truth).to_degrees() < 1e-3);
    assert!((pose.translation() - truth.translation()).norm() < 1e-4);
    // The placed geometry as a depth target at the true pose.
    let (mut depth, mut conf) = (vec![0.0f32; v.pixels()], vec![1.0f32; v.pixels()]);
    placed.write_depth(&truth, &mut depth, &mut conf);
    for i in 0..v.pixels() {
        if v.mask[i] {
            let z = 0.6 + 0.02 * ((i % 5) as f32 - 2.0);
            assert!((depth[i] - z).abs() < 1e-5 && conf[i] == 4.0, "pixel {i}");
        } else {
            assert!(depth[i] == 0.0 && conf[i] == 1.0, "pixel {i}");
        }
    }
    // Too few points for the inlier floor: no pose.
    let strict = RelocConfig {
        min_inliers: inliers + 1,
        ..cfg
    };
    assert!(pnp_placed(&placed, &v, &strict).is_none());
}

#[test]
fn the_robust_extent_ignores_two_percent_outliers() {
    let mut pts: Vec<Vector3<f64>> = (0..1000)
        .map(|i| {
            let t = i as f64 / 999.0;
            Vector3::new(t * 0.3, (t * 7.0).fract() * 0.4, 0.0)
        })
        .collect();
    let clean = robust_extent(&pts);
    assert!((clean - 0.5).abs() < 0.03, "{clean}");
    pts.extend(std::iter::repeat_n(Vector3::new(10.0, 10.0, 10.0), 10));
    assert!((robust_extent(&pts) - clean).abs() < 0.02);
    assert_eq!(robust_extent(&[]), 0.0);
}

/// Drops every edge and counts its calls.
struct DropAll;

impl Pruner for DropAll {
    fn name(&self) -> &'static str {
        "drop_all"
    }
    fn judge(&self, ctx: &EdgeContext<'_>) -> Result<Verdict, PruneError> {
        Ok(Verdict {
            pruner: self.name().into(),
            keep: false,
            score: ctx.u as f64,
            threshold: 0.0,
            reason: "test pruner".into(),
        })
    }
}

#[test]
fn a_custom_pruner_chain_reaches_the_tracker() {
    let mut cfg = TrackerConfig::default();
    cfg.crop.size = [48, 48];
    cfg.init.iterations = 20;
    cfg.init.gaussians = 400;
    cfg.tracking.iterations = 5;
    cfg.mapping.iterations = 6;
    cfg.keyframe.max_interval = 2;
    let (frames, prior) = common::mustard(8, 3, false, &cfg);
    let mut tracker = Tracker::builder(cfg, Box::new(prior), CpuRenderer::new())
        .pruners(PrunerChain::new(vec![Box::new(DropAll)], true))
        .build()
        .unwrap();
    for frame in &frames {
        tracker.step(frame).unwrap();
    }
    let results = tracker.results();
    assert_eq!(results[0].status, FrameStatus::Initialised);
    // The rotation tracking contributed is logged per frame: the angle
    // from where it started to where it ended.
    for r in &results[1..] {
        let d = r
            .start_cam_from_obj
            .rotation_distance(&r.tracked_cam_from_obj)
            .to_degrees();
        assert!(
            (r.tracking_rotation_deg - d).abs() < 1e-9,
            "frame {}",
            r.frame
        );
    }
    assert!(results[1..].iter().any(|r| r.tracking_rotation_deg > 0.01));
    let keyframes: Vec<_> = results[1..].iter().filter(|r| r.keyframe).collect();
    assert!(keyframes.len() >= 3, "{} keyframes", keyframes.len());
    for r in &keyframes {
        assert!(!r.pruning.is_empty(), "frame {}: no edge judged", r.frame);
        for rec in &r.pruning {
            assert!(!rec.keep);
            assert_eq!(rec.verdicts.len(), 1);
            assert_eq!(rec.verdicts[0].pruner, "drop_all");
        }
        // Every edge dropped: no geometric optimisation ran.
        assert!(r.geometric.is_none(), "frame {}", r.frame);
    }
    assert_eq!(tracker.graph().edge_count(), 0);
    assert_eq!(tracker.pruners().names(), vec!["drop_all"]);
    assert_eq!(
        tracker.pruners().log().len(),
        keyframes.iter().map(|r| r.pruning.len()).sum::<usize>()
    );
    assert_eq!(tracker.keyframes().len(), keyframes.len() + 1);
    assert_eq!(tracker.map().tags().len(), tracker.model().len());
}

#[test]
fn a_correction_beyond_every_edge_is_refused() {
    use gsgtrack_prune::EdgeRecord;
    use gsgtrack_track::structure::beyond_edges;
    let verdict = |pruner: &str, score: f64| Verdict {
        pruner: pruner.into(),
        keep: true,
        score,
        threshold: 30.0,
        reason: String::new(),
    };
    let record = |keep: bool, verdicts: Vec<Verdict>| EdgeRecord {
        current: 9,
        u: 3,
        v: 9,
        keep,
        verdicts,
        injected: None,
        depth_fit: None,
    };
    let tracked = turned(0.0);
    let records = vec![
        record(
            true,
            vec![verdict("confidence", 0.9), verdict("pose_consistency", 4.0)],
        ),
        record(true, vec![verdict("pose_consistency", 10.0)]),
        // A dropped edge does not widen the range.
        record(false, vec![verdict("pose_consistency", 40.0)]),
    ];
    let twelve = turned(12.0);
    assert!((twelve.rotation_distance(&tracked).to_degrees() - 12.0).abs() < 1e-9);
    assert!(beyond_edges(&tracked, &twelve, &records, 0.0));
    assert!(!beyond_edges(&tracked, &twelve, &records, 3.0));
    assert!(!beyond_edges(&tracked, &turned(9.0), &records, 0.0));
    // No edge with a pose verdict: nothing to compare with, never refused.
    let no_pose = vec![record(true, vec![verdict("chamfer", 0.01)])];
    assert!(!beyond_edges(&tracked, &turned(90.0), &no_pose, 0.0));
    assert!(!beyond_edges(&tracked, &turned(90.0), &[], 0.0));
    assert!(!beyond_edges(&tracked, &twelve, &records, f64::INFINITY));
}

#[test]
fn the_farthest_edge_is_the_largest_kept_pose_verdict() {
    use gsgtrack_prune::EdgeRecord;
    use gsgtrack_track::structure::farthest_edge_deg;
    let rec = |keep: bool, score: f64| EdgeRecord {
        current: 5,
        u: 2,
        v: 5,
        keep,
        verdicts: vec![Verdict {
            pruner: "pose_consistency".into(),
            keep,
            score,
            threshold: 30.0,
            reason: String::new(),
        }],
        injected: None,
        depth_fit: None,
    };
    assert_eq!(
        farthest_edge_deg(&[rec(true, 3.0), rec(true, 7.5), rec(false, 50.0)]),
        Some(7.5)
    );
    // A pose that PnP could not find scores infinity and drops the edge; it
    // is never the range.
    assert_eq!(farthest_edge_deg(&[rec(true, f64::INFINITY)]), None);
    assert_eq!(farthest_edge_deg(&[]), None);
}

#[test]
fn a_half_view_projects_the_object_onto_the_same_place() {
    let v = View::of(&square_frame(0, 64, 64), [32, 32], 0.1).unwrap();
    let h = v.half().unwrap();
    assert_eq!((h.width(), h.height()), (16, 16));
    assert_eq!(h.crop.scale, v.crop.scale * 0.5);
    // A point seen at (u, v) in the view lands at (u / 2, v / 2) in the
    // half view: the intrinsics halve in continuous pixel coordinates.
    let p = Vector3::new(0.01, -0.02, 0.5);
    let (a, b) = (
        v.intrinsics.project(&p).unwrap(),
        h.intrinsics.project(&p).unwrap(),
    );
    assert!((a / 2.0 - b).norm() < 1e-12, "{a} {b}");
    // Colours are the 2 x 2 means; the mask keeps its area.
    let m = |x: usize, y: usize, c: usize| v.rgb[3 * (y * 32 + x) + c];
    let mean = (m(2, 4, 1) + m(3, 4, 1) + m(2, 5, 1) + m(3, 5, 1)) / 4.0;
    assert!((h.rgb[3 * (2 * 16 + 1) + 1] - mean).abs() < 1e-6);
    // The mask where three of the block's four are set.
    for (i, &set) in h.mask.iter().enumerate() {
        let (x, y) = (i % 16, i / 16);
        let n = [(0, 0), (1, 0), (0, 1), (1, 1)]
            .iter()
            .filter(|(dx, dy)| v.mask[(2 * y + dy) * 32 + 2 * x + dx])
            .count();
        assert_eq!(set, n >= 3, "({x}, {y})");
    }
    assert!(h.mask.iter().any(|&m| m) && !h.mask.iter().all(|&m| m));
    // 16 -> 8 -> 4, then too small to halve.
    let q = h.half().and_then(|q| q.half()).unwrap();
    assert_eq!(q.width(), 4);
    assert!(q.half().is_none());
}

/// The mean over the model's Gaussians of `|x| / z` and `|y| / z` in the
/// camera (the object frame is the camera's here), against the mean of the
/// same over the view's masked pixel centres.
fn lateral_ratio(map: &GaussianMap, v: &View) -> f64 {
    let means = &map.model().means;
    let of = |p: Vector3<f64>| (p.x.abs() + p.y.abs()) / p.z;
    let model = means
        .iter()
        .map(|m| of(Vector3::new(m[0].into(), m[1].into(), m[2].into())))
        .sum::<f64>()
        / means.len() as f64;
    let pixels: Vec<usize> = (0..v.pixels()).filter(|&i| v.mask[i]).collect();
    let image = pixels
        .iter()
        .map(|&i| of(v.intrinsics.unproject_pixel(i, v.width(), 1.0)))
        .sum::<f64>()
        / pixels.len() as f64;
    model / image
}

#[test]
fn the_first_frame_along_the_rays_drops_the_pointmaps_own_focal_length() {
    use gsgtrack_track::init::{ScaleConfig, initialise};
    let frame = square_frame(0, 64, 64);
    let v = View::of(&frame, [32, 32], 0.1).unwrap();
    let n = v.pixels();
    // A plane 0.5 m ahead, predicted as a network with a focal length 10%
    // longer than the camera's would: lateral offsets 1 / 1.1 of the true.
    let points: Vec<[f32; 3]> = (0..n)
        .map(|i| {
            let p = v.intrinsics.unproject_pixel(i, v.width(), 0.5);
            [(p.x / 1.1) as f32, (p.y / 1.1) as f32, p.z as f32]
        })
        .collect();
    let pred = gsgtrack_track::prior::PairPrediction {
        points_u: points.clone(),
        points_v: points,
        confidence_u: vec![5.0; n],
        confidence_v: vec![5.0; n],
    };
    let mut cfg = TrackerConfig {
        scale: ScaleConfig::None,
        ..TrackerConfig::default()
    };
    cfg.init.iterations = 0;
    let mut ratio = |along_rays: bool| {
        cfg.init.along_rays = along_rays;
        let mut map = GaussianMap::new(LearningRates::default()).unwrap();
        let init = initialise(
            &mut CpuRenderer::new(),
            &mut map,
            &frame,
            &v,
            &pred,
            &cfg,
            Some(SE3::identity()),
            &mut Rng::new(3),
        )
        .unwrap();
        assert!(map.len() > 100, "{} Gaussians", map.len());
        // The depths are the pointmap's either way.
        assert!(
            init.depth
                .iter()
                .all(|&d| d == 0.0 || (d - 0.5).abs() < 1e-6)
        );
        lateral_ratio(&map, &v)
    };
    // At the pointmap's points the model is 1 / 1.1 as wide as the image
    // says; along the camera's rays it is as wide.
    let (raw, along) = (ratio(false), ratio(true));
    assert!((raw - 1.0 / 1.1).abs() < 0.02, "pointmap: {raw}");
    assert!((along - 1.0).abs() < 0.02, "along the rays: {along}");
}

/// The first view bent by 10% across its width (the depth a pair prior's
/// smooth error gives), and the true flat surface 0.5 m away.
fn bent(v: &View, i: usize) -> f64 {
    let x = ((i % v.width()) as f64 + 0.5) / v.width() as f64 * 2.0 - 1.0;
    0.5 * (1.0 + 0.1 * x)
}

#[test]
fn fusing_a_second_prediction_of_the_first_view_halves_its_bend() {
    use gsgtrack_lie::Sim3;
    use gsgtrack_structure::{Edge, Pointmaps, StructureGraph};
    let pose = turned(0.0);
    let mut kf = keyframe(0, pose);
    let v = kf.view.clone();
    let n = v.pixels();
    let k = v.intrinsics;
    let cam = |i: usize, z: f64| {
        let (x, y) = ((i % v.width()) as f64 + 0.5, (i / v.width()) as f64 + 0.5);
        k.unproject(x, y, z)
    };
    for (i, d) in kf.depth.iter_mut().enumerate() {
        *d = if v.mask[i] { bent(&v, i) as f32 } else { 0.0 };
    }
    // The model: one Gaussian on each bent mask pixel.
    let mut map = GaussianMap::new(LearningRates::default()).unwrap();
    let cands: Vec<Candidate> = (0..n)
        .filter(|&i| v.mask[i])
        .map(|i| Candidate {
            pixel: i,
            point: pose.inverse().act(&cam(i, bent(&v, i))),
            normal: Vector3::new(0.0, 0.0, -1.0),
            color: [0.5; 3],
            confidence: 5.0,
            footprint: 0.005,
        })
        .collect();
    let mut rng = Rng::new(3);
    map.insert(&v, &cands, 8, cands.len(), 0, 0, &mut rng);
    assert!(map.len() > 50, "{} Gaussians", map.len());
    // A later pair predicts the first view flat (its frame: camera 0's).
    let mut graph = StructureGraph::new();
    graph
        .add_node(gsgtrack_track::structure::node_of(
            &v,
            pose,
            kf.depth.clone(),
            kf.confidence.clone(),
        ))
        .unwrap();
    let v3 = view(3);
    graph
        .add_node(gsgtrack_track::structure::node_of(
            &v3,
            pose,
            vec![0.5; n],
            vec![5.0; n],
        ))
        .unwrap();
    let flat: Vec<[f32; 3]> = (0..n)
        .map(|i| {
            let p = cam(i, 0.5);
            [p.x as f32, p.y as f32, p.z as f32]
        })
        .collect();
    let edge = Edge::new(
        Pointmaps {
            points_u: flat.clone(),
            points_v: flat,
            confidence_u: vec![5.0; n],
            confidence_v: vec![5.0; n],
        },
        Sim3::from_se3(&pose.inverse(), 1.0).unwrap(),
    );
    graph.add_edge(0, 3, edge).unwrap();
    let mut store = KeyframeStore::new();
    store.push(kf, 0);
    let error = |depth: &[f32], i: usize| (f64::from(depth[i]) / 0.5 - 1.0).abs();
    let before: Vec<f64> = (0..n)
        .map(|i| error(&store.as_slice()[0].depth, i))
        .collect();
    let means_before = map.model().means.clone();
    // The model's depth of the first view: the bent one it was built from.
    let model_depth = store.as_slice()[0].depth.clone();
    let step = gsgtrack_track::fuse::fuse_first_view(
        &mut map,
        &mut store,
        &mut graph,
        3,
        1,
        2.0,
        2,
        &model_depth,
    )
    .expect("the edge predicts the first view");
    assert_eq!(step.count, 2);
    let after = &store.as_slice()[0].depth;
    // Away from the mask's left and right borders (where the box filter
    // averages a one-sided window), the bend is halved.
    let (mut worst, mut judged) = (0.0f64, 0);
    for (i, b) in before.iter().enumerate() {
        let x = i % v.width();
        if v.mask[i] && *b > 0.02 && (11..21).contains(&x) {
            let r = error(after, i) / b;
            worst = worst.max((r - 0.5).abs());
            judged += 1;
        }
    }
    assert!(
        judged > 20 && worst < 0.1,
        "ratio off 0.5 by {worst} over {judged}"
    );
    // The node follows the target, and the object's scale (the median
    // depth) stays.
    assert_eq!(graph.node(0).unwrap().depth, *after);
    let mut d: Vec<f32> = after.iter().copied().filter(|d| *d > 0.0).collect();
    d.sort_by(f32::total_cmp);
    assert!(
        (d[d.len() / 2] - 0.5).abs() < 0.005,
        "median {}",
        d[d.len() / 2]
    );
    // The Gaussians moved along the first camera's rays: same pixel,
    // depth changed like the target's.
    let mut moved = 0;
    for (m0, m1) in means_before.iter().zip(&map.model().means) {
        let (a, b) = (
            pose.act(&Vector3::new(m0[0] as f64, m0[1] as f64, m0[2] as f64)),
            pose.act(&Vector3::new(m1[0] as f64, m1[1] as f64, m1[2] as f64)),
        );
        assert!((a.x / a.z - b.x / b.z).abs() < 1e-5 && (a.y / a.z - b.y / b.z).abs() < 1e-5);
        if (a.z - b.z).abs() > 1e-4 {
            moved += 1;
            assert!((b.z - 0.5).abs() < (a.z - 0.5).abs(), "{} -> {}", a.z, b.z);
        }
    }
    assert!(moved > map.len() / 2, "{moved} of {} moved", map.len());
}

#[test]
fn a_reexpressed_depth_keeps_each_object_point() {
    use gsgtrack_track::structure::reexpress_depth;
    let k = Pinhole::new(150.0, 150.0, 32.0, 32.0);
    let w = 64;
    let ray = |i: usize| k.unproject_pixel(i, w, 1.0);
    // A tilted plane 0.4-0.5 m away, a hole of no depth in it.
    let depth: Vec<f32> = (0..w * w)
        .map(|i| {
            if (20..24).contains(&(i % w)) {
                0.0
            } else {
                0.4 + 0.1 * (i / w) as f32 / w as f32
            }
        })
        .collect();
    let from = SE3::from_parts(
        SO3::exp(&Vector3::new(0.1, -0.2, 0.05)),
        Vector3::new(0.01, -0.02, 0.45),
    );
    // Moved 2 cm away along the optical axis: every depth 2 cm more.
    let away = SE3::from_translation(Vector3::new(0.0, 0.0, 0.02)) * from;
    let d = reexpress_depth(&depth, ray, &from, &away);
    for (a, b) in depth.iter().zip(&d) {
        if *a == 0.0 {
            assert_eq!(*b, 0.0);
        } else {
            assert!((b - a - 0.02).abs() < 1e-6, "{a} -> {b}");
        }
    }
    // Turned 3 degrees about the object centre: z of the same object
    // point in the new camera, pixel by pixel.
    let turned = from * SE3::from_parts(SO3::exp(&Vector3::new(0.0, 0.05, 0.0)), Vector3::zeros());
    let d = reexpress_depth(&depth, ray, &from, &turned);
    for i in [0, 5 * w + 7, 40 * w + 50, w * w - 1] {
        let p = from.inverse().act(&(ray(i) * f64::from(depth[i])));
        let z = turned.act(&p).z;
        assert!((f64::from(d[i]) - z).abs() < 1e-6, "{i}: {} vs {z}", d[i]);
        assert!((f64::from(d[i]) - f64::from(depth[i])).abs() > 1e-4);
    }
    // A point that lands behind the new camera has no depth.
    let behind = SE3::from_translation(Vector3::new(0.0, 0.0, -1.0)) * from;
    assert!(
        reexpress_depth(&depth, ray, &from, &behind)
            .iter()
            .all(|&z| z == 0.0)
    );
}
