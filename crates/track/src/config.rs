//! The tracker's configuration: every hyper-parameter, with the paper's
//! value where the paper gives one. Read from TOML
//! (`configs/gsgtrack.toml`); unknown keys are errors naming the key, and
//! [`TrackerConfig::validate`] rejects impossible values naming the field.

use std::path::Path;

use gsgtrack_graph::structure::{ConnectionPolicy, GeometricParams};
use gsgtrack_prune::ChainConfig;
use gsgtrack_splat::density::DensityParams;
use serde::{Deserialize, Serialize};

use crate::TrackError;
use crate::prior::SimulatedProfile;

/// Cropping (DESIGN.md step 1).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CropConfig {
    /// Working size `[width, height]` every crop is scaled to (ours: the
    /// paper crops to DUSt3R's 512 x 384; a CPU needs fewer pixels).
    pub size: [usize; 2],
    /// Margin around the mask's bounding box, as a fraction of its larger
    /// side (ours).
    pub margin: f64,
}

impl Default for CropConfig {
    fn default() -> Self {
        Self {
            size: [128, 128],
            margin: 0.15,
        }
    }
}

/// First-frame initialisation (DESIGN.md step 3).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InitConfig {
    /// Voxel grid and image blocks per side, `K` (ours).
    pub grid: usize,
    /// Gaussians inserted from the first frame (ours), spread over the
    /// image blocks in proportion to their grey-level entropy.
    pub gaussians: usize,
    /// Extra samples behind each inserted point along the negative normal
    /// (ours: 1).
    pub inward_samples: usize,
    /// 3DGS optimisation iterations on the first frame (paper: 325).
    pub iterations: usize,
    /// Weight of the confidence-weighted depth loss (ours).
    pub depth_weight: f64,
}

impl Default for InitConfig {
    fn default() -> Self {
        Self {
            grid: 16,
            gaussians: 3000,
            inward_samples: 1,
            iterations: 325,
            depth_weight: 0.5,
        }
    }
}

/// How a frame's pose is tracked before the structure graph sees it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrackingMethod {
    /// Photometric (and optionally silhouette) alignment of the frozen 3DGS
    /// model (the paper's step 5).
    #[default]
    Photometric,
    /// No rendering: the pair prior between the last keyframe and this
    /// frame, its source pointmap scaled to the keyframe's depth and placed
    /// by the keyframe's pose, then PnP-RANSAC on this frame's pixels (the
    /// `reloc` settings). With `keyframe.max_interval = 1` that chains the
    /// pose between consecutive frames from the prior alone: the
    /// DUSt3R-like baseline of `configs/ablation/baselines.toml`. The
    /// placed pointmap is also the keyframe's depth target.
    PairPnp,
}

/// Pose tracking (DESIGN.md step 5).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrackingConfig {
    /// Track at all (the ablation "without tracking" keeps the previous
    /// pose until the geometric optimisation).
    pub enabled: bool,
    /// Photometric alignment (default) or PnP on the pair prior.
    pub method: TrackingMethod,
    /// Iteration limit (paper: 100; ours: 50). On the 100-frame `ho3d`
    /// sequences 50 scores as well as 100 (ADD-S / ADD AUC 93.0 / 85.9 and
    /// 94.3 / 88.8 against 92.8 / 85.4 and 93.6 / 87.7) at 1.2x the speed;
    /// 30 loses a little (91.8 / 84.0 on the mustard bottle).
    pub iterations: usize,
    /// Stop when the pose update norm falls below this (paper: 1e-4).
    pub stop_update_norm: f64,
    /// Adam learning rate of the translation, metres (ours).
    pub lr_translation: f64,
    /// Adam learning rate of the rotation about the object centre, radians
    /// (ours; 0 holds the rotation: see `constant_velocity`).
    pub lr_rotation: f64,
    /// Start each frame from the previous pose turned by the rotation rate
    /// between the last two keyframes (whose rotations the structure graph
    /// corrected) instead of the previous pose itself (ours; default on).
    pub constant_velocity: bool,
    /// Use the distance-transform silhouette loss (paper: yes; default
    /// here: no). The mask is the *visible* object: where a hand covers it,
    /// the silhouette term pushes the rendered object out of the hand, which
    /// the tracker can only do by shrinking it, i.e. by moving it away. On
    /// the synthetic `ho3d` preset this drifted the depth by 15 cm over 30
    /// frames (ADD-S AUC 84.8 with it, 98.0 without; README "Tracker").
    pub silhouette: bool,
    /// Its weight against the L1 photometric loss (ours).
    pub silhouette_weight: f64,
    /// Photometric loss inside the mask only (ours; default off). Outside
    /// the visible mask may be an occluder, where a black target drags the
    /// pose; but the whole-crop loss is what keeps the translation from
    /// drifting (README "Tracker": with this and
    /// `mapping.photometric_in_mask` on, the 60-frame demo scores ADD-S /
    /// ADD AUC 84.9 / 76.5 instead of 96.8 / 93.1, with a better model).
    pub photometric_in_mask: bool,
    /// Leave out of the whole-crop photometric loss the pixels outside the
    /// mask but inside its convex hull (ours; default on): there the object
    /// is most likely hidden by an occluder (fingers across it), and a black
    /// target pushes the object away from the hand, i.e. the depth drifts.
    /// The silhouette term, when on, does not penalise alpha there either.
    /// On the 100-frame `ho3d` mustard bottle: ADD-S / ADD AUC 92.8 / 85.4
    /// with it, 28.4 / 23.2 without (the depth ran off by 70 cm).
    pub ignore_occluded: bool,
}

impl Default for TrackingConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            method: TrackingMethod::Photometric,
            iterations: 50,
            stop_update_norm: 1e-4,
            lr_translation: 1e-3,
            lr_rotation: 5e-3,
            constant_velocity: true,
            silhouette: false,
            silhouette_weight: 0.05,
            photometric_in_mask: false,
            ignore_occluded: true,
        }
    }
}

/// Keyframe selection (DESIGN.md step 6).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct KeyframeConfig {
    /// A frame is a keyframe when its rotation geodesic distance to every
    /// node exceeds this, degrees (ours).
    pub rotation_threshold_deg: f64,
    /// Also a keyframe when this many frames passed since the last one
    /// (ours; 0: never). Photometric tracking underestimates rotation about
    /// the object's own axis (a one-view model gives rotation about a point
    /// of its surface almost the image motion of a shift), so a keyframe
    /// test on the estimated rotation alone can wait forever.
    pub max_interval: usize,
    /// Keyframes kept, with their structure-graph nodes and edges (ours;
    /// 0: all). Past it, the most redundant one is dropped: the keyframe,
    /// other than the first and the newest, whose rotation is nearest to
    /// another kept keyframe's. This bounds memory and the per-keyframe
    /// cost over long sequences (a keyframe with its edges holds about
    /// 1 MB at the 128 x 128 working size) while keeping the viewpoints
    /// spread out for relocalisation and graph connections.
    pub max_keyframes: usize,
}

impl Default for KeyframeConfig {
    fn default() -> Self {
        Self {
            rotation_threshold_deg: 10.0,
            max_interval: 3,
            max_keyframes: 64,
        }
    }
}

/// The structure graph, its pruners and its optimisation (steps 7, 8).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GraphConfig {
    /// Build the structure graph (the ablation "without graph": no).
    pub enabled: bool,
    /// Which earlier nodes a keyframe connects to.
    pub connect: ConnectionPolicy,
    /// Prune edges (the ablation "without pruning": no).
    pub prune: bool,
    /// The pruner chain.
    pub pruners: ChainConfig,
    /// Run the geometric optimisation (the ablation "without geometric
    /// optimisation": no).
    pub optimize: bool,
    /// Its parameters (paper: confidence >= 2, about 300 iterations).
    pub geometric: GeometricParams,
    /// Take only the rotation from the geometric optimisation and keep the
    /// tracked translation (the object centre's position in the camera)
    /// (ours; see the README).
    pub keep_tracked_translation: bool,
}

/// The tracker's pruner chain: the paper's three pruners, with thresholds
/// (ours) set on the simulated reference profile: `tau_c` 0.1, because
/// heavily occluded frames (a hand over half the object) score 0.1-0.45
/// while failed pairs score below 0.1; `tau_r` 30 degrees, because the
/// tracked rotation between keyframes can be 10-20 degrees off before the
/// graph corrects it, and symmetry flips score 150-180; Chamfer 8% of the
/// diameter, because the reference profile's 4% low-frequency depth field
/// alone gives good pairs 2-5%; PnP inliers within 2 crop pixels.
pub fn tracker_chain() -> ChainConfig {
    use gsgtrack_prune::{ChamferPruner, ConfidencePruner, PoseConsistencyPruner, PrunerConfig};
    ChainConfig {
        pruners: vec![
            PrunerConfig::Confidence(ConfidencePruner {
                min_mean_product: 0.1,
            }),
            PrunerConfig::Chamfer(ChamferPruner {
                max_relative: 0.08,
                ..ChamferPruner::default()
            }),
            PrunerConfig::PoseConsistency(PoseConsistencyPruner {
                max_rotation_deg: 30.0,
                pnp: gsgtrack_prune::pnp::PnpParams {
                    reprojection_threshold_px: 2.0,
                    ..gsgtrack_prune::pnp::PnpParams::default()
                },
                ..PoseConsistencyPruner::default()
            }),
        ],
        short_circuit: true,
    }
}

impl Default for GraphConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            connect: ConnectionPolicy::default(),
            prune: true,
            pruners: tracker_chain(),
            optimize: true,
            geometric: GeometricParams::default(),
            keep_tracked_translation: true,
        }
    }
}

/// Joint 3DGS and pose refinement on keyframes (DESIGN.md step 9).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MappingConfig {
    /// Iterations per keyframe (paper: 125).
    pub iterations: usize,
    /// Density control every this many iterations (paper: 25).
    pub densify_every: usize,
    /// Learning rate of the Gaussian means (paper: 3.2e-5).
    pub lr_means: f32,
    /// Weight of the confidence-weighted depth loss (ours).
    pub depth_weight: f64,
    /// Earlier keyframes rendered alongside the current one at each
    /// iteration, round robin (ours), so the model does not forget them.
    pub window: usize,
    /// Refine the keyframe's pose jointly (paper: yes).
    pub refine_pose: bool,
    /// Gaussians added per new keyframe where the render leaves the mask
    /// uncovered (ours).
    pub insert_gaussians: usize,
    /// New Gaussians projecting outside the mask of at least this many
    /// reference frames are pruned after the refinement (ours: 2).
    pub prune_outside_views: usize,
    /// Keyframe refinement's L1 photometric loss inside the mask only
    /// (ours; default off). Outside the visible mask is background *or an
    /// occluder*: a black target there teaches the model that the part of
    /// the object under the hand is empty, and every keyframe erases some
    /// more of it (the reason the default model's PSNR at the true views
    /// is low). On alone, the floaters it no longer removes drag the
    /// whole-crop tracking away; with `tracking.photometric_in_mask` it
    /// gives the better model and rotation but worse translation (see
    /// `TrackingConfig::photometric_in_mask`).
    pub photometric_in_mask: bool,
    /// The same hull-gap rule as `tracking.ignore_occluded`, for the
    /// keyframe refinement (ours; default off: on the 100-frame mustard
    /// bottle its first 40 frames' rotation error grew faster with it).
    pub ignore_occluded: bool,
    /// Where the structure graph gives no depth target (graph off, or no
    /// edge survived), take it from the pair prior between the previous
    /// keyframe and this one, scaled to the previous keyframe's depth and
    /// placed by its pose, instead of the model's own render (ours; default
    /// off). New Gaussians then come from the prior's geometry: the
    /// GS-SLAM-like baseline of `configs/ablation/baselines.toml` (graph
    /// off, this on).
    pub insert_from_prior: bool,
    /// Density-control thresholds (3DGS's defaults; the paper's "size
    /// threshold 3" is not specific enough to map onto them, so 3DGS's
    /// screen-radius limit of 20 pixels is kept), with a model-size cap of
    /// 8000 (ours) that keeps the per-frame cost bounded.
    pub density: DensityParams,
}

impl Default for MappingConfig {
    fn default() -> Self {
        Self {
            iterations: 125,
            densify_every: 25,
            lr_means: 3.2e-5,
            depth_weight: 0.5,
            window: 2,
            refine_pose: true,
            insert_gaussians: 800,
            prune_outside_views: 2,
            photometric_in_mask: false,
            ignore_occluded: false,
            insert_from_prior: false,
            density: DensityParams {
                max_gaussians: Some(8000),
                ..DensityParams::default()
            },
        }
    }
}

/// Where the metric scale comes from (RGB alone has none).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "source", rename_all = "snake_case", deny_unknown_fields)]
pub enum ScaleConfig {
    /// The sequence's first depth map (as the paper uses HO3D's first-frame
    /// ground truth).
    FirstFrameDepth,
    /// The object's diameter in metres, given by the user.
    ObjectDiameter {
        /// Metres.
        diameter: f64,
    },
    /// Up to scale: the first pointmap's own units.
    None,
}

/// The pair prior's settings.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PriorConfig {
    /// The simulated prior's profile (DESIGN.md's reference profile by
    /// default).
    pub simulated: SimulatedProfile,
}

/// Relocalisation (DESIGN.md step 4).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RelocConfig {
    /// Keyframes tried (nearest by frame id first).
    pub max_keyframes: usize,
    /// Fewest PnP inliers for an accepted pose.
    pub min_inliers: usize,
    /// PnP-RANSAC settings.
    pub pnp: gsgtrack_prune::pnp::PnpParams,
}

impl Default for RelocConfig {
    fn default() -> Self {
        Self {
            max_keyframes: 4,
            min_inliers: 30,
            pnp: gsgtrack_prune::pnp::PnpParams {
                reprojection_threshold_px: 3.0,
                ..Default::default()
            },
        }
    }
}

/// Everything.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrackerConfig {
    /// Seed of every random choice.
    pub seed: u64,
    /// Cropping.
    pub crop: CropConfig,
    /// First frame.
    pub init: InitConfig,
    /// Tracking.
    pub tracking: TrackingConfig,
    /// Keyframes.
    pub keyframe: KeyframeConfig,
    /// Structure graph.
    pub graph: GraphConfig,
    /// Mapping.
    pub mapping: MappingConfig,
    /// Scale source.
    pub scale: ScaleConfig,
    /// Pair prior.
    pub prior: PriorConfig,
    /// Relocalisation.
    pub reloc: RelocConfig,
    /// Write a checkpoint every this many frames (0: never).
    pub checkpoint_every: usize,
    /// Rasterizer: `cpu`, `wgpu` or `auto` (a hardware GPU when wgpu finds
    /// one, else the CPU). Read by the CLI, which builds the tracker; a
    /// library user passes its own renderer to `Tracker::new`.
    pub renderer: gsgtrack_splat::Backend,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            crop: CropConfig::default(),
            init: InitConfig::default(),
            tracking: TrackingConfig::default(),
            keyframe: KeyframeConfig::default(),
            graph: GraphConfig::default(),
            mapping: MappingConfig::default(),
            scale: ScaleConfig::FirstFrameDepth,
            prior: PriorConfig::default(),
            reloc: RelocConfig::default(),
            checkpoint_every: 10,
            renderer: gsgtrack_splat::Backend::Auto,
        }
    }
}

impl TrackerConfig {
    /// Parses TOML text (`origin` names it in errors) and validates it.
    pub fn from_toml(text: &str, origin: &str) -> Result<Self, TrackError> {
        let cfg: TrackerConfig =
            toml::from_str(text).map_err(|e| TrackError::Config(format!("{origin}: {e}")))?;
        cfg.validate()
            .map_err(|m| TrackError::Config(format!("{origin}: {m}")))?;
        Ok(cfg)
    }

    /// Reads and validates a TOML file.
    pub fn load(path: &Path) -> Result<Self, TrackError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| TrackError::Config(format!("{}: {e}", path.display())))?;
        Self::from_toml(&text, &path.display().to_string())
    }

    /// Checks every value, naming the first bad field.
    pub fn validate(&self) -> Result<(), String> {
        let pos = |name: &str, v: f64| {
            if v > 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(format!("{name} must be positive, got {v}"))
            }
        };
        let nonneg = |name: &str, v: f64| {
            if v >= 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(format!("{name} must be >= 0, got {v}"))
            }
        };
        if self.crop.size[0] < 16 || self.crop.size[1] < 16 {
            return Err(format!(
                "crop.size must be at least 16 x 16, got {:?}",
                self.crop.size
            ));
        }
        nonneg("crop.margin", self.crop.margin)?;
        if self.init.grid < 2 {
            return Err(format!(
                "init.grid must be at least 2, got {}",
                self.init.grid
            ));
        }
        if self.init.gaussians == 0 {
            return Err("init.gaussians must be positive".into());
        }
        nonneg("init.depth_weight", self.init.depth_weight)?;
        pos("tracking.lr_translation", self.tracking.lr_translation)?;
        nonneg("tracking.lr_rotation", self.tracking.lr_rotation)?;
        nonneg("tracking.stop_update_norm", self.tracking.stop_update_norm)?;
        nonneg(
            "tracking.silhouette_weight",
            self.tracking.silhouette_weight,
        )?;
        pos(
            "keyframe.rotation_threshold_deg",
            self.keyframe.rotation_threshold_deg,
        )?;
        if self.mapping.densify_every == 0 {
            return Err("mapping.densify_every must be positive".into());
        }
        pos("mapping.lr_means", f64::from(self.mapping.lr_means))?;
        nonneg("mapping.depth_weight", self.mapping.depth_weight)?;
        if let ScaleConfig::ObjectDiameter { diameter } = self.scale {
            pos("scale.diameter", diameter)?;
        }
        self.prior
            .simulated
            .validate()
            .map_err(|m| format!("prior.simulated.{m}"))?;
        Ok(())
    }
}
