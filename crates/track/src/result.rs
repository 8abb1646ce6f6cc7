//! What the tracker reports: per-frame results with timings, the
//! checkpointable state and the final reconstruction.

use gsgtrack_lie::SE3;
use gsgtrack_lie::rng::Rng;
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
