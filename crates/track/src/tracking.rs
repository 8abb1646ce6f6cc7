//! Steps 4-5: the starting pose of a frame and pose-only tracking against
//! the frozen 3DGS model (L1 photometric plus distance-transform
//! silhouette loss, Adam on the pose about the object centre).

use gsgtrack_lie::{LieGroup, SE3, SO3};
use gsgtrack_splat::loss::{self, SilhouetteMaps};
use gsgtrack_splat::{GaussianModel, OutputGrads, RenderSettings, Renderer};
use nalgebra::{Vector3, Vector6};

use crate::TrackError;
use crate::frame::View;
use crate::keyframes::Keyframe;
use crate::occlusion::{
    OcclusionConfig, PixelClass, classify, gaps_if, masked_target, photometric_weights,
};
use serde::{Deserialize, Serialize};

/// Step 4: where tracking starts. The previous pose (identity before any),
/// turned, when `cfg.constant_velocity` is on and the previous frame was
/// not lost, by the rotation rate between the last keyframe and the one
/// `cfg.velocity_span` keyframes before it (or the first keyframe, when
/// there are fewer; whose poses the structure graph corrected), applied
/// about the object centre.
pub fn predict_start(
    keyframes: &[Keyframe],
    last_pose: Option<SE3<f64>>,
    lost: bool,
    cfg: &TrackingConfig,
) -> SE3<f64> {
    let start = last_pose.unwrap_or_else(SE3::identity);
    // 0 is refused by the configuration's validation (read as 1 here);
    // with fewer keyframes than the span needs, the longest span there is.
    let span = cfg
        .velocity_span
        .max(1)
        .min(keyframes.len().saturating_sub(1));
    if cfg.constant_velocity
        && !lost
        && span > 0
        && let (k0, k1) = (
            &keyframes[keyframes.len() - 1 - span],
            &keyframes[keyframes.len() - 1],
        )
        && k1.view.frame > k0.view.frame
    {
        let gap = (k1.view.frame - k0.view.frame) as f64;
        let step = SO3::exp(
            &((*k1.cam_from_obj.rotation() * k0.cam_from_obj.rotation().inverse()).log() / gap),
        );
        return SE3::from_parts(step * *start.rotation(), *start.translation());
    }
    start
}

/// No tracking: the pose stays at `start`; the outcome's IoU is the
/// render's at `start`.
pub fn hold<R: Renderer>(
    r: &mut R,
    model: &GaussianModel,
    view: &View,
    start: &SE3<f64>,
) -> Result<TrackOutcome, TrackError> {
    let out = r.render(model, &view.camera(start)?, &RenderSettings::default())?;
    Ok(TrackOutcome {
        pose: *start,
        iterations: 0,
        loss: 0.0,
        iou: silhouette_iou(&out.alpha, &view.mask),
    })
}

/// Adam on a pose tangent, rotating about the object centre: with `c` the
/// object origin in the camera frame, the left perturbation is
/// `xi = Ad(translation c) xi_c`, which decouples rotation from
/// translation (a rotation about the camera would swing the object
/// sideways).
#[derive(Clone, Debug, Default)]
pub struct PoseAdam {
    m: Vector6<f64>,
    v: Vector6<f64>,
    t: i32,
}

impl PoseAdam {
    /// One step from the renderer's left-perturbation gradient `g`;
    /// `lr = (translation, rotation)`, `decay` multiplies the rates.
    /// Returns the new pose and the step's norm.
    pub fn step(
        &mut self,
        pose: &SE3<f64>,
        g: &[f64; 6],
        lr: (f64, f64),
        decay: f64,
    ) -> (SE3<f64>, f64) {
        self.t += 1;
        let gl = Vector6::from_column_slice(g);
        let c = *pose.translation();
        let (g_rho, g_phi) = (
            gl.fixed_rows::<3>(0).into_owned(),
            gl.fixed_rows::<3>(3).into_owned(),
        );
        let gp = g_phi - c.cross(&g_rho);
        let grad = Vector6::new(g_rho.x, g_rho.y, g_rho.z, gp.x, gp.y, gp.z);
        self.m = self.m * 0.9 + grad * 0.1;
        self.v = self.v * 0.999 + grad.component_mul(&grad) * 0.001;
        let mh = self.m / (1.0 - 0.9f64.powi(self.t));
        let vh = self.v / (1.0 - 0.999f64.powi(self.t));
        let rates = Vector6::new(lr.0, lr.0, lr.0, lr.1, lr.1, lr.1) * decay;
        let step = rates.component_mul(&mh.zip_map(&vh, |a, b| a / (b.sqrt() + 1e-12)));
        let (s_rho, s_phi) = (
            step.fixed_rows::<3>(0).into_owned(),
            step.fixed_rows::<3>(3).into_owned(),
        );
        let rho: Vector3<f64> = s_rho + c.cross(&s_phi);
        let left = Vector6::new(rho.x, rho.y, rho.z, s_phi.x, s_phi.y, s_phi.z);
        (SE3::exp(&(-left)) * *pose, step.norm())
    }
}

/// The outcome of [`track_pose`].
#[derive(Clone, Debug)]
pub struct TrackOutcome {
    /// The tracked pose.
    pub pose: SE3<f64>,
    /// Iterations run.
    pub iterations: usize,
    /// Loss at the last iteration.
    pub loss: f64,
    /// IoU of the rendered silhouette (alpha > 0.5) with the mask.
    pub iou: f64,
}

/// IoU of `alpha > 0.5` with `mask`.
pub fn silhouette_iou(alpha: &[f32], mask: &[bool]) -> f64 {
    let (mut inter, mut union) = (0usize, 0usize);
    for (a, &m) in alpha.iter().zip(mask) {
        let r = *a > 0.5;
        inter += usize::from(r && m);
        union += usize::from(r || m);
    }
    if union == 0 {
        0.0
    } else {
        inter as f64 / union as f64
    }
}

/// Pose-only optimisation against the frozen model, Adam on the pose,
/// stopping when the update norm falls below `stop_update_norm`. Under the
/// occlusion rule (`occlusion.enabled`): L1 on the object pixels the model
/// covers (rendered alpha above `cover_alpha`; by default those of the
/// starting pose, fixed for the whole optimisation, see
/// [`TrackingPhotometric`]), so that object the model has not seen yet
/// does not pull the pose back to the views it was built from, plus the
/// distance-transform silhouette loss with no penalty on unknown pixels.
/// Without it: L1 on the masked image over the whole crop (hull gaps left
/// out if `ignore_occluded`).
pub fn track_pose<R: Renderer>(
    r: &mut R,
    model: &GaussianModel,
    view: &View,
    start: &SE3<f64>,
    cfg: &TrackingConfig,
    occlusion: &OcclusionConfig,
) -> Result<TrackOutcome, TrackError> {
    let settings = RenderSettings::default();
    let target = masked_target(view);
    let rule = occlusion.enabled;
    let classes = if rule {
        classify(view, occlusion)
    } else {
        Vec::new()
    };
    let gaps: Option<Vec<bool>> = if rule {
        Some(classes.iter().map(|c| *c == PixelClass::Unknown).collect())
    } else {
        gaps_if(view, cfg.ignore_occluded)
    };
    let weights = if rule {
        None
    } else {
        photometric_weights(view, cfg.photometric_in_mask, gaps.as_deref())
    };
    let maps = if cfg.silhouette {
        let mut m = SilhouetteMaps::new(&view.mask, view.width(), view.height())?;
        // Rendered alpha in a hull gap is not penalised: the object may well
        // be there, under the occluder.
        for (d, _) in m
            .outside
            .iter_mut()
            .zip(gaps.iter().flatten())
            .filter(|(_, g)| **g)
        {
            *d = 0.0;
        }
        if rule && !cfg.silhouette_inside {
            // The model may not cover all of the object yet: no pull
            // towards uncovered mask pixels, only away from background.
            m.inside.iter_mut().for_each(|d| *d = 0.0);
        }
        if cfg.silhouette_truncate_px > 0.0 {
            let cap = cfg.silhouette_truncate_px;
            for d in m.inside.iter_mut().chain(m.outside.iter_mut()) {
                *d = d.min(cap);
            }
        }
        Some(m)
    } else {
        None
    };
    // The L1's weights and targets when they do not change with the pose:
    // `whole_crop`'s from the start, `covered_at_start`'s from the first
    // iteration's render (at the starting pose).
    let mut fixed = (rule && cfg.photometric == TrackingPhotometric::WholeCrop).then(|| {
        let w = classes
            .iter()
            .map(|c| f32::from(u8::from(*c != PixelClass::Unknown)))
            .collect::<Vec<f32>>();
        (w, target.clone())
    });
    let mut pose = *start;
    let mut adam = PoseAdam::default();
    let mut loss_value = 0.0;
    let mut iterations = 0;
    for it in 0..cfg.iterations {
        let cam = view.camera(&pose)?;
        let out = r.render(model, &cam, &settings)?;
        let (l1, g_rgb) = if rule {
            // The object pixels the model covers, against the target
            // premultiplied by the rendered alpha: a half-transparent edge
            // is not "too dark", so there is no gain in pushing edges off
            // the mask (which moved the object towards the camera). Object
            // the model has not seen, unknown and background pixels: none
            // (the silhouette term places the outline).
            if fixed.is_none() && cfg.photometric == TrackingPhotometric::CoveredAtStart {
                fixed = Some(covered_pixels(
                    &classes,
                    &out.alpha,
                    &target,
                    cfg.cover_alpha,
                ));
            }
            let per_iteration;
            let (w, premul) = match &fixed {
                Some((w, premul)) => (w, premul),
                None => {
                    per_iteration = covered_pixels(&classes, &out.alpha, &target, cfg.cover_alpha);
                    (&per_iteration.0, &per_iteration.1)
                }
            };
            if w.iter().any(|&x| x > 0.0) {
                loss::l1_rgb(&out.rgb, premul, Some(w))?
            } else {
                (0.0, vec![0.0; out.rgb.len()])
            }
        } else {
            loss::l1_rgb(&out.rgb, &target, weights.as_deref())?
        };
        let mut total = l1;
        let g_alpha = match &maps {
            Some(m) => {
                let (ls, g) = loss::silhouette(&out.alpha, m)?;
                total += cfg.silhouette_weight * ls;
                Some(
                    g.iter()
                        .map(|x| x * cfg.silhouette_weight as f32)
                        .collect::<Vec<f32>>(),
                )
            }
            None => None,
        };
        let grads = r.backward(
            &out.tape,
            model,
            &OutputGrads {
                rgb: Some(&g_rgb),
                alpha: g_alpha.as_deref(),
                depth: None,
            },
        )?;
        loss_value = total;
        iterations = it + 1;
        let (next, norm) = adam.step(
            &pose,
            &grads.pose,
            (cfg.lr_translation, cfg.lr_rotation),
            0.98f64.powi(it as i32),
        );
        pose = next;
        if norm < cfg.stop_update_norm {
            break;
        }
    }
    let iou = if iterations > 0 {
        let out = r.render(model, &view.camera(&pose)?, &settings)?;
        silhouette_iou(&out.alpha, &view.mask)
    } else {
        0.0
    };
    Ok(TrackOutcome {
        pose,
        iterations,
        loss: loss_value,
        iou,
    })
}

/// [`track_pose`] on the view at half size for `cfg.coarse_iterations`
/// (when set and the view can be halved, [`View::half`]), then at full size
/// from where it ended; the outcome counts both levels' iterations.
pub fn track_coarse_to_fine<R: Renderer>(
    r: &mut R,
    model: &GaussianModel,
    view: &View,
    start: &SE3<f64>,
    cfg: &TrackingConfig,
    occlusion: &OcclusionConfig,
) -> Result<TrackOutcome, TrackError> {
    let half = (cfg.coarse_iterations > 0).then(|| view.half()).flatten();
    let Some(half) = half else {
        return track_pose(r, model, view, start, cfg, occlusion);
    };
    let coarse = TrackingConfig {
        iterations: cfg.coarse_iterations,
        ..cfg.clone()
    };
    let c = track_pose(r, model, &half, start, &coarse, occlusion)?;
    let mut o = track_pose(r, model, view, &c.pose, cfg, occlusion)?;
    o.iterations += c.iterations;
    Ok(o)
}

/// The object pixels a render covers (alpha above `cover_alpha`) as
/// weights, and `target` premultiplied by the render's alpha there: the
/// pixels and targets of [`TrackingPhotometric::CoveredAtStart`] when
/// `alpha` is the render at the starting pose.
pub fn covered_pixels(
    classes: &[PixelClass],
    alpha: &[f32],
    target: &[f32],
    cover_alpha: f32,
) -> (Vec<f32>, Vec<f32>) {
    let mut premul = target.to_vec();
    let w = classes
        .iter()
        .zip(alpha)
        .enumerate()
        .map(|(i, (c, &a))| {
            if *c == PixelClass::Object && a > cover_alpha {
                for v in &mut premul[3 * i..3 * i + 3] {
                    *v *= a;
                }
                1.0
            } else {
                0.0
            }
        })
        .collect();
    (w, premul)
}

/// Which pixels pose tracking's L1 compares under the occlusion rule.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrackingPhotometric {
    /// The object pixels the model covers at each iteration, against the
    /// target premultiplied by that iteration's rendered alpha (the
    /// default before 2026-12-16).
    Covered,
    /// Object and background pixels (not unknown ones) against the masked
    /// image, black outside the mask: the silhouette held by the
    /// photometric term itself.
    WholeCrop,
    /// The object pixels the model covers at the starting pose, against
    /// the target premultiplied by that render's alpha, both fixed for the
    /// whole optimisation: a pose that uncovers them pays for it, where
    /// with `covered` (pixels and targets re-chosen at every iteration)
    /// covering fewer pixels, or only the flat ones, lowers the loss.
    #[default]
    CoveredAtStart,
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
    /// Every frame's pose is given ([`crate::Tracker::step_at`]: ground
    /// truth, or another tracker's): no tracking, the keyframes are mapped
    /// at the given poses and not refined, and the graph's correction is
    /// not applied; the model is built in the given poses' object frame
    /// (which must be metric, like the tracker's scale). The mapping's
    /// upper bound: what the model becomes when the poses are right.
    Given,
}

/// Pose tracking (step 5).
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
    /// Iterations at half the working size before the `iterations` at full
    /// size (coarse to fine; ours, default 0: none). At the 128 x 128
    /// working size a half-size iteration still costs about half a full
    /// one, and 30 + 20 tracked worse than 50 at full size (docs/RESULTS.md "Coarse
    /// to fine").
    pub coarse_iterations: usize,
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
    /// The rate of `constant_velocity` is measured over this many keyframe
    /// intervals, back from the last keyframe (ours; 1: the last two
    /// keyframes). A longer span averages out one keyframe's correction
    /// error, which a one-interval rate carries into every frame until the
    /// next keyframe; it follows a change of speed later.
    pub velocity_span: usize,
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
    /// Under the occlusion rule, the photometric term compares only the
    /// object pixels where the rendered alpha is above this (ours).
    pub cover_alpha: f32,
    /// Under the occlusion rule, which pixels the L1 compares (ours:
    /// `covered_at_start`; on the four 60-frame `ho3d` sequences of the
    /// README, mean ADD-S / ADD AUC@10cm 72.8 / 52.0 and mean rotation
    /// error 12.0 degrees against 56.3 / 43.2 and 25.6 with `covered`).
    pub photometric: TrackingPhotometric,
    /// Under the occlusion rule, the silhouette term also pulls the
    /// rendered alpha up on mask pixels (the paper's symmetric term); off,
    /// it only pushes alpha off the background, since mask pixels the
    /// model does not cover yet are mostly surface it has not seen, and
    /// pulling towards them moves the object towards the camera (ours).
    pub silhouette_inside: bool,
    /// The silhouette term's distances are capped at this many pixels
    /// (ours; 0: no cap, the paper's untruncated distance transform). With
    /// a cap, alpha far from the mask (a floater, or haze the model left
    /// past an edge) costs a constant per unit of alpha and so exerts no
    /// pull on the pose: only the edge band within the cap places the
    /// outline, as truncated distances do in silhouette trackers.
    pub silhouette_truncate_px: f32,
}

impl Default for TrackingConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            method: TrackingMethod::Photometric,
            iterations: 50,
            coarse_iterations: 0,
            stop_update_norm: 1e-4,
            lr_translation: 1e-3,
            lr_rotation: 5e-3,
            constant_velocity: true,
            velocity_span: 1,
            silhouette: false,
            silhouette_weight: 0.05,
            photometric_in_mask: false,
            ignore_occluded: true,
            cover_alpha: 0.5,
            photometric: TrackingPhotometric::CoveredAtStart,
            silhouette_inside: false,
            silhouette_truncate_px: 0.0,
        }
    }
}
