//! Step 9 (and step 3's optimisation): joint refinement of the 3DGS model
//! and the keyframe's pose over several views with L1 photometric plus
//! confidence-weighted depth loss and density control, insertion where the
//! render leaves the mask uncovered, and mask-based pruning of the new
//! Gaussians.

use gsgtrack_lie::rng::Rng;
use gsgtrack_lie::{Action, SE3};
use gsgtrack_splat::density::{DensityParams, DensityStats};
use gsgtrack_splat::loss;
use gsgtrack_splat::{OutputGrads, RenderSettings, Renderer};

use crate::TrackError;
use crate::config::TrackerConfig;
use crate::frame::View;
use crate::insert::candidates;
use crate::keyframes::KeyframeStore;
use crate::map::GaussianMap;
use crate::occlusion::{gaps_if, masked_target, photometric_weights};
use crate::tracking::PoseAdam;
use gsgtrack_graph::structure::point_f64;
use serde::{Deserialize, Serialize};

/// One view of a refinement: the crop, its masked target, a depth target
/// with confidences (0 depth: none), and its pose.
pub struct MapView<'a> {
    /// The crop.
    pub view: &'a View,
    /// Depth target (crop pixels, metres; 0 = none).
    pub depth: &'a [f32],
    /// Confidence of the depth target.
    pub confidence: &'a [f32],
    /// Pose.
    pub pose: SE3<f64>,
}

/// What a refinement needs besides the views.
pub struct RefineSettings<'a> {
    /// Iterations.
    pub iterations: usize,
    /// Density control every this many iterations (0: none).
    pub densify_every: usize,
    /// Density thresholds.
    pub density: &'a DensityParams,
    /// Scene extent for density control (the object radius).
    pub extent: f32,
    /// Weight of the depth loss.
    pub depth_weight: f64,
    /// Refine the pose of view 0.
    pub refine_pose: bool,
    /// Pose learning rates `(translation, rotation)`.
    pub pose_lr: (f64, f64),
    /// L1 photometric loss inside the masks only (else over the whole crop
    /// against the masked image, black outside).
    pub photometric_in_mask: bool,
    /// Leave the masks' hull gaps (likely occluders) out of the whole-crop
    /// loss (see [`hull_gaps`]).
    pub ignore_occluded: bool,
}

/// Joint refinement: the views take turns (view 0, the current keyframe,
/// every `views.len()`-th iteration... round robin), each iteration an L1
/// photometric plus confidence-weighted depth loss; Adam on the model, and
/// on view 0's pose if asked; density control every `densify_every`
/// iterations. Returns the mean loss of the last
/// round and view 0's pose.
pub fn refine<R: Renderer>(
    r: &mut R,
    map: &mut GaussianMap,
    views: &[MapView<'_>],
    s: &RefineSettings<'_>,
    rng: &mut Rng,
) -> Result<(f64, SE3<f64>), TrackError> {
    let settings = RenderSettings::default();
    let targets: Vec<Vec<f32>> = views.iter().map(|v| masked_target(v.view)).collect();
    let weights: Vec<Option<Vec<f32>>> = views
        .iter()
        .map(|v| {
            let gaps = gaps_if(v.view, s.ignore_occluded);
            photometric_weights(v.view, s.photometric_in_mask, gaps.as_deref())
        })
        .collect();
    let masks: Vec<Vec<f32>> = views.iter().map(|v| v.view.mask_weights()).collect();
    let mut pose0 = views
        .first()
        .map(|v| v.pose)
        .ok_or_else(|| TrackError::Input("refinement without views".into()))?;
    let mut pose_adam = PoseAdam::default();
    let mut stats = DensityStats::default();
    let mut recent = Vec::new();
    for it in 0..s.iterations {
        if map.is_empty() {
            break;
        }
        let k = it % views.len();
        let v = &views[k];
        let pose = if k == 0 { pose0 } else { v.pose };
        let cam = v.view.camera(&pose)?;
        let out = r.render(map.model(), &cam, &settings)?;
        let (l1, g_rgb) = loss::l1_rgb(&out.rgb, &targets[k], weights[k].as_deref())?;
        let mut total = l1;
        let g_depth = if s.depth_weight > 0.0 && v.depth.iter().any(|&d| d > 0.0) {
            match loss::depth_l1(&out.depth, v.depth, v.confidence, Some(&masks[k])) {
                Ok((ld, g)) => {
                    total += s.depth_weight * ld;
                    Some(
                        g.iter()
                            .map(|x| x * s.depth_weight as f32)
                            .collect::<Vec<f32>>(),
                    )
                }
                Err(_) => None,
            }
        } else {
            None
        };
        let grads = r.backward(
            &out.tape,
            map.model(),
            &OutputGrads {
                rgb: Some(&g_rgb),
                alpha: None,
                depth: g_depth.as_deref(),
            },
        )?;
        map.adam_step(&grads)?;
        stats.update(&grads, &out);
        if k == 0 && s.refine_pose {
            pose0 = pose_adam.step(&pose0, &grads.pose, s.pose_lr, 1.0).0;
        }
        recent.push(total);
        if recent.len() > views.len() {
            recent.remove(0);
        }
        if s.densify_every > 0 && (it + 1) % s.densify_every == 0 && it + 1 < s.iterations {
            map.densify(&mut stats, s.density, s.extent, rng);
        }
    }
    let mean = recent.iter().sum::<f64>() / recent.len().max(1) as f64;
    Ok((mean, pose0))
}

/// Step 9 on a new keyframe `view` at `cam_from_obj` with its depth target
/// (`depth`, `confidence`): inserts Gaussians where the render leaves the
/// mask uncovered (from the target's geometry), refines the model and the
/// keyframe's pose together with the `cfg.mapping.window` newest stored
/// keyframes, then prunes the new Gaussians that fall outside the masks of
/// several stored keyframes. Returns the refinement's mean loss and the
/// refined pose.
#[allow(clippy::too_many_arguments)]
pub fn map_keyframe<R: Renderer>(
    renderer: &mut R,
    map: &mut GaussianMap,
    keyframes: &KeyframeStore,
    view: &View,
    cam_from_obj: SE3<f64>,
    depth: &[f32],
    confidence: &[f32],
    cfg: &TrackerConfig,
    diameter: f64,
    rng: &mut Rng,
) -> Result<(f64, SE3<f64>), TrackError> {
    let out = map.render(renderer, view, &cam_from_obj)?;
    let uncovered: Vec<bool> = (0..view.pixels())
        .map(|i| view.mask[i] && out.alpha[i] < 0.5)
        .collect();
    let points: Vec<Option<nalgebra::Vector3<f64>>> = (0..view.pixels())
        .map(|i| {
            (depth[i] > 0.0).then(|| {
                view.intrinsics
                    .unproject_pixel(i, view.width(), f64::from(depth[i]))
            })
        })
        .collect();
    let tag = view.frame as u32;
    if uncovered.iter().filter(|&&u| u).count() > 4 {
        let cands = candidates(view, &cam_from_obj, &points, confidence, Some(&uncovered));
        map.insert(
            view,
            &cands,
            cfg.init.grid,
            cfg.mapping.insert_gaussians,
            cfg.init.inward_samples,
            tag,
            rng,
        );
    }
    let m = &cfg.mapping;
    let settings = RefineSettings {
        iterations: m.iterations,
        densify_every: m.densify_every,
        density: &m.density,
        extent: (diameter * 0.5) as f32,
        depth_weight: m.depth_weight,
        refine_pose: m.refine_pose,
        pose_lr: (
            cfg.tracking.lr_translation * 0.2,
            cfg.tracking.lr_rotation * 0.2,
        ),
        photometric_in_mask: m.photometric_in_mask,
        ignore_occluded: m.ignore_occluded,
    };
    let mut views = vec![MapView {
        view,
        depth,
        confidence,
        pose: cam_from_obj,
    }];
    for k in keyframes.as_slice().iter().rev().take(m.window) {
        views.push(MapView {
            view: &k.view,
            depth: &k.depth,
            confidence: &k.confidence,
            pose: k.cam_from_obj,
        });
    }
    let (loss, refined) = refine(renderer, map, &views, &settings, rng)?;
    prune_outside_masks(map, keyframes, tag, m.prune_outside_views);
    Ok((loss, refined))
}

/// Removes the Gaussians tagged `tag` whose centre projects inside the
/// crop but outside the (1-pixel dilated) mask of at least `need` stored
/// keyframes (0: none removed; nothing happens with fewer keyframes).
pub fn prune_outside_masks(
    map: &mut GaussianMap,
    keyframes: &KeyframeStore,
    tag: u32,
    need: usize,
) {
    if need == 0 || keyframes.len() < need {
        return;
    }
    let mut keep = vec![true; map.len()];
    for (g, kp) in keep.iter_mut().enumerate() {
        if map.tags().get(g) != Some(&tag) {
            continue;
        }
        let p = point_f64(&map.model().means[g]);
        let mut outside = 0;
        for k in keyframes.as_slice() {
            let q = k.cam_from_obj.act(&p);
            let Some(uv) = k.view.intrinsics.project(&q) else {
                continue;
            };
            let (w, h) = (k.view.width() as isize, k.view.height() as isize);
            let (x, y) = (uv.x.floor() as isize, uv.y.floor() as isize);
            if x < 0 || y < 0 || x >= w || y >= h {
                continue;
            }
            let near_mask = (-1..=1).any(|dy| {
                (-1..=1).any(|dx| {
                    let (xx, yy) = (x + dx, y + dy);
                    xx >= 0 && yy >= 0 && xx < w && yy < h && k.view.mask[(yy * w + xx) as usize]
                })
            });
            if !near_mask {
                outside += 1;
            }
        }
        if outside >= need {
            *kp = false;
        }
    }
    if keep.iter().any(|k| !k) {
        map.retain(&keep);
    }
}

/// Joint 3DGS and pose refinement on keyframes (step 9).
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
