//! Step 3: the first frame. The pair prior on `(F0, F0)` gives the first
//! pointmap, the configured scale source makes it metric, the object frame
//! is the first camera's axes with its origin at the object's centroid,
//! Gaussians are inserted by entropy-guided sampling and optimised.

use gsgtrack_lie::SE3;
use gsgtrack_lie::rng::Rng;
use gsgtrack_splat::Renderer;
use nalgebra::Vector3;

use crate::TrackError;
use crate::config::TrackerConfig;
use crate::frame::{Frame, View};
use crate::insert::{candidates, confident_pixels};
use crate::map::GaussianMap;
use crate::mapping::{MapView, RefineSettings, refine};
use crate::prior::PairPrediction;
use gsgtrack_structure::point_f64;
use serde::{Deserialize, Serialize};

/// Pixels below this prior confidence are not used for geometry (the
/// paper excludes C < 2).
pub const MIN_CONFIDENCE: f32 = 2.0;

/// What the first frame establishes.
#[derive(Clone, Debug)]
pub struct Initialisation {
    /// `cam_from_obj` of the first frame: a translation to the centroid.
    pub cam_from_obj: SE3<f64>,
    /// The metric scale applied to the first pointmap.
    pub scale: f64,
    /// The object's robust diameter, metres.
    pub diameter: f64,
    /// The first frame's depth target (crop pixels, 0: none).
    pub depth: Vec<f32>,
    /// Its confidence (the prior's).
    pub confidence: Vec<f32>,
    /// The refinement's final mean loss.
    pub loss: f64,
}

/// Step 3 on `frame` (cropped to `view`) with the prior's `pred` on
/// `(view, view)`: scale, object frame, insertion into the empty `map`
/// and `cfg.init.iterations` of refinement. The object frame is the first
/// camera's axes at the object's centroid, or `given`'s (a known
/// `cam_from_obj` of this frame, `tracking.method = "given"`).
#[allow(clippy::too_many_arguments)]
pub fn initialise<R: Renderer>(
    renderer: &mut R,
    map: &mut GaussianMap,
    frame: &Frame,
    view: &View,
    pred: &PairPrediction,
    cfg: &TrackerConfig,
    given: Option<SE3<f64>>,
    rng: &mut Rng,
) -> Result<Initialisation, TrackError> {
    let (w, h) = (view.width(), view.height());
    let min_c = MIN_CONFIDENCE.max(cfg.init.min_confidence);
    let confident = confident_pixels(
        &pred.confidence_u,
        w,
        h,
        min_c,
        cfg.init.whole_neighbourhood,
    );
    let usable_at = |i: usize| view.mask[i] && confident[i] && pred.points_u[i][2] > 0.0;
    let usable: Vec<usize> = (0..w * h).filter(|&i| usable_at(i)).collect();
    if usable.len() < 20 {
        return Err(TrackError::Input(format!(
            "frame {}: only {} confident object pixels in the first pointmap",
            frame.index,
            usable.len()
        )));
    }
    let scale = metric_scale(frame, view, pred, &usable, &cfg.scale)?;
    let points: Vec<Option<Vector3<f64>>> = (0..w * h)
        .map(|i| {
            usable_at(i).then(|| {
                if cfg.init.along_rays {
                    view.intrinsics
                        .unproject_pixel(i, w, f64::from(pred.points_u[i][2]) * scale)
                } else {
                    point_f64(&pred.points_u[i]) * scale
                }
            })
        })
        .collect();
    let cam_pts: Vec<Vector3<f64>> = points.iter().flatten().copied().collect();
    let centroid = cam_pts.iter().fold(Vector3::zeros(), |a, p| a + p) / cam_pts.len() as f64;
    let diameter = robust_extent(&cam_pts);
    // The object frame: the first camera's axes at the centroid, or the
    // given pose's.
    let pose = given.unwrap_or_else(|| SE3::from_translation(centroid));
    let depth: Vec<f32> = points
        .iter()
        .map(|p| p.map_or(0.0, |p| p.z as f32))
        .collect();
    let confidence = pred.confidence_u.clone();
    let cands = candidates(view, &pose, &points, &confidence, None);
    map.insert(
        view,
        &cands,
        cfg.init.grid,
        cfg.init.gaussians,
        cfg.init.inward_samples,
        frame.index as u32,
        rng,
    );
    let density = gsgtrack_splat::density::DensityParams {
        max_gaussians: Some(first_frame_cap(cfg)),
        ..cfg.mapping.density
    };
    let settings = RefineSettings {
        iterations: cfg.init.iterations,
        densify_every: cfg.mapping.densify_every,
        density: &density,
        extent: gsgtrack_splat::density::camera_extent(&[centroid.into()]),
        depth_weight: cfg.init.depth_weight,
        ssim_weight: cfg.mapping.ssim_weight,
        pose_lr: (0.0, 0.0),
        photometric_in_mask: false,
        ignore_occluded: false,
        occlusion: &cfg.occlusion,
        round_robin: false,
        means_lr_final_fraction: 1.0,
    };
    let views = [MapView {
        view,
        depth: &depth,
        confidence: &confidence,
        pose,
        refine_pose: false,
    }];
    let (loss, _) = refine(renderer, map, &views, &settings, rng)?;
    Ok(Initialisation {
        cam_from_obj: pose,
        scale,
        diameter,
        depth,
        confidence,
        loss,
    })
}

/// The model-size cap of the first frame's densification: `init.max_gaussians`
/// within the global `mapping.density.max_gaussians`. The first view alone
/// must not spend the budget that the surface seen later needs.
pub fn first_frame_cap(cfg: &TrackerConfig) -> usize {
    let global = cfg.mapping.density.max_gaussians.unwrap_or(usize::MAX);
    cfg.init.max_gaussians.min(global)
}

/// The factor that makes the first pointmap metric, from the configured
/// source; `usable` are the confident object pixels.
fn metric_scale(
    frame: &Frame,
    view: &View,
    pred: &PairPrediction,
    usable: &[usize],
    source: &ScaleConfig,
) -> Result<f64, TrackError> {
    Ok(match source {
        ScaleConfig::FirstFrameDepth => {
            let depth = frame.depth.as_ref().ok_or_else(|| {
                TrackError::Input(format!("frame {}: scale source first_frame_depth needs the first frame's depth map (depth/{:06}.png)", frame.index, frame.index))
            })?;
            let crop_depth = view
                .crop
                .resample_nearest(depth, frame.width, frame.height, 0.0);
            median(
                usable
                    .iter()
                    .filter(|&&i| crop_depth[i] > 0.0)
                    .map(|&i| f64::from(crop_depth[i]) / f64::from(pred.points_u[i][2]))
                    .collect(),
            )
            .ok_or_else(|| {
                TrackError::Input(format!(
                    "frame {}: the first depth map has no value inside the mask",
                    frame.index
                ))
            })?
        }
        ScaleConfig::ObjectDiameter { diameter } => {
            diameter
                / robust_extent(
                    &usable
                        .iter()
                        .map(|&i| point_f64(&pred.points_u[i]))
                        .collect::<Vec<_>>(),
                )
                .max(1e-9)
        }
        ScaleConfig::None => 1.0,
    })
}

/// The upper median (the element at `len / 2` after sorting).
pub(crate) fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

/// Robust extent of a point cloud: the diagonal of its 2nd-98th percentile
/// box.
pub fn robust_extent(points: &[Vector3<f64>]) -> f64 {
    if points.is_empty() {
        return 0.0;
    }
    let mut span = 0.0;
    for k in 0..3 {
        let mut v: Vec<f64> = points.iter().map(|p| p[k]).collect();
        v.sort_by(f64::total_cmp);
        let lo = v[v.len() * 2 / 100];
        let hi = v[(v.len() * 98 / 100).min(v.len() - 1)];
        span += (hi - lo).powi(2);
    }
    span.sqrt()
}

/// First-frame initialisation (step 3).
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
    /// Model-size cap of the first frame's densification (ours): the cap
    /// policy lets the model grow from here by `mapping.cap_per_keyframe`
    /// per keyframe up to `mapping.density.max_gaussians`.
    pub max_gaussians: usize,
    /// 3DGS optimisation iterations on the first frame (paper: 325).
    pub iterations: usize,
    /// Weight of the confidence-weighted depth loss (ours).
    pub depth_weight: f64,
    /// Prior confidence a first-frame pixel needs to seed geometry (at
    /// least [`MIN_CONFIDENCE`], the paper's 2; ours).
    pub min_confidence: f32,
    /// A first-frame pixel needs that confidence over its whole 3 x 3
    /// window (ours; default off; see
    /// [`crate::insert::confident_pixels`] and
    /// `graph.seed_whole_neighbourhood`).
    pub whole_neighbourhood: bool,
    /// Place the first frame's points along the camera's rays at the
    /// pointmap's depths (its `z`), instead of at the pointmap's own 3D
    /// points (ours). A network's pointmap implies its own focal length
    /// and bends laterally as well as in depth (the `dust3r` profile's
    /// focal error and warp); the camera's intrinsics are given, so only
    /// the depths need to come from the prior, as they do for every later
    /// keyframe (whose depths live on its rays).
    pub along_rays: bool,
    /// Fuse the first keyframe's geometry over its pairs (ours; see
    /// [`crate::fuse::fuse_first_view`]): each later kept edge to the first
    /// keyframe adds its pointmap of the first view to a running average,
    /// and the model is warped along the first camera's rays to follow it.
    pub fuse_first_view: bool,
    /// Radius, in crop pixels, of the box filter that smooths each edge's
    /// depth ratio before it is averaged in.
    pub fuse_radius_px: usize,
}

impl Default for InitConfig {
    fn default() -> Self {
        Self {
            grid: 16,
            gaussians: 3000,
            inward_samples: 1,
            max_gaussians: 4000,
            iterations: 325,
            depth_weight: 0.5,
            min_confidence: 2.0,
            whole_neighbourhood: false,
            along_rays: false,
            fuse_first_view: false,
            fuse_radius_px: 6,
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
