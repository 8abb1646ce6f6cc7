//! The two optimisations on the 3DGS model: pose-only tracking against the
//! frozen model (DESIGN.md step 5) and joint model + pose refinement on
//! keyframes (steps 3 and 9).

use gsgtrack_lie::rng::Rng;
use gsgtrack_lie::{LieGroup, SE3};
use gsgtrack_splat::density::{DensityParams, DensityStats, densify_and_prune_tagged};
use gsgtrack_splat::loss::{self, SilhouetteMaps};
use gsgtrack_splat::{
    Adam, Camera, GaussianModel, Intrinsics, OutputGrads, RenderSettings, Renderer,
};
use nalgebra::{Vector3, Vector6};

use crate::TrackError;
use crate::config::TrackingConfig;
use crate::frame::View;

/// The renderer's camera for a view at `cam_from_obj`.
pub fn camera(view: &View, cam_from_obj: &SE3<f64>) -> Result<Camera, TrackError> {
    let k = &view.intrinsics;
    let intr = Intrinsics {
        fx: k.fx as f32,
        fy: k.fy as f32,
        cx: k.cx as f32,
        cy: k.cy as f32,
    };
    Ok(Camera::new(
        intr,
        view.width(),
        view.height(),
        cam_from_obj.cast(),
    )?)
}

/// The view's RGB inside its mask, black outside: the target of a render
/// over a black background, so that alpha outside the mask costs too.
pub fn masked_target(view: &View) -> Vec<f32> {
    view.rgb
        .chunks_exact(3)
        .zip(&view.mask)
        .flat_map(|(c, &m)| if m { [c[0], c[1], c[2]] } else { [0.0; 3] })
        .collect()
}

/// Pixels outside the mask but inside its convex hull: where an occluder
/// (a hand across the object) most likely hides the object, rather than
/// background. Convex hull of the mask pixels' corners (monotone chain),
/// tested at pixel centres.
pub fn hull_gaps(mask: &[bool], width: usize, height: usize) -> Vec<bool> {
    let mut pts: Vec<(f64, f64)> = Vec::new();
    for y in 0..height {
        // The row's extreme mask pixels suffice for the hull.
        let row = &mask[y * width..(y + 1) * width];
        if let (Some(x0), Some(x1)) = (row.iter().position(|&m| m), row.iter().rposition(|&m| m)) {
            for x in [x0, x1 + 1] {
                pts.push((x as f64, y as f64));
                pts.push((x as f64, (y + 1) as f64));
            }
        }
    }
    pts.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    pts.dedup();
    if pts.len() < 3 {
        return vec![false; mask.len()];
    }
    let cross = |o: (f64, f64), a: (f64, f64), b: (f64, f64)| {
        (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
    };
    // Andrew's monotone chain: lower hull left to right, upper right to left.
    let mut hull: Vec<(f64, f64)> = Vec::with_capacity(2 * pts.len());
    for pass in 0..2 {
        let start = hull.len();
        let ordered: Vec<(f64, f64)> = if pass == 0 {
            pts.clone()
        } else {
            pts.iter().rev().copied().collect()
        };
        for p in ordered {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0
            {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    let n = hull.len();
    (0..mask.len())
        .map(|i| {
            if mask[i] || n < 3 {
                return false;
            }
            let c = ((i % width) as f64 + 0.5, (i / width) as f64 + 0.5);
            (0..n).all(|k| cross(hull[k], hull[(k + 1) % n], c) >= 0.0)
        })
        .collect()
}

/// Per-pixel weights of the photometric loss: the mask when `in_mask`;
/// otherwise 1 everywhere except 0 in the mask's hull `gaps` when given
/// (see [`hull_gaps`]); `None`: uniform.
pub fn photometric_weights(view: &View, in_mask: bool, gaps: Option<&[bool]>) -> Option<Vec<f32>> {
    if in_mask {
        return Some(view.mask_weights());
    }
    gaps.map(|g| g.iter().map(|&g| if g { 0.0 } else { 1.0 }).collect())
}

/// The hull gaps of `view`'s mask if `ignore_occluded`.
fn gaps_if(view: &View, ignore_occluded: bool) -> Option<Vec<bool>> {
    ignore_occluded.then(|| hull_gaps(&view.mask, view.width(), view.height()))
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

/// Pose-only optimisation against the frozen model: L1 on the masked
/// image plus the distance-transform silhouette loss, Adam on the pose,
/// stopping when the update norm falls below `stop_update_norm`.
pub fn track_pose<R: Renderer>(
    r: &mut R,
    model: &GaussianModel,
    view: &View,
    start: &SE3<f64>,
    cfg: &TrackingConfig,
) -> Result<TrackOutcome, TrackError> {
    let settings = RenderSettings::default();
    let target = masked_target(view);
    let gaps = gaps_if(view, cfg.ignore_occluded);
    let weights = photometric_weights(view, cfg.photometric_in_mask, gaps.as_deref());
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
        Some(m)
    } else {
        None
    };
    let mut pose = *start;
    let mut adam = PoseAdam::default();
    let mut loss_value = 0.0;
    let mut iterations = 0;
    for it in 0..cfg.iterations {
        let cam = camera(view, &pose)?;
        let out = r.render(model, &cam, &settings)?;
        let (l1, g_rgb) = loss::l1_rgb(&out.rgb, &target, weights.as_deref())?;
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
            model,
            &cam,
            &settings,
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
        let out = r.render(model, &camera(view, &pose)?, &settings)?;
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
/// iterations, keeping `tags` in step. Returns the mean loss of the last
/// round and view 0's pose.
#[allow(clippy::too_many_arguments)]
pub fn refine<R: Renderer>(
    r: &mut R,
    model: &mut GaussianModel,
    adam: &mut Adam,
    tags: &mut Vec<u32>,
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
        if model.is_empty() {
            break;
        }
        let k = it % views.len();
        let v = &views[k];
        let pose = if k == 0 { pose0 } else { v.pose };
        let cam = camera(v.view, &pose)?;
        let out = r.render(model, &cam, &settings)?;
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
            model,
            &cam,
            &settings,
            &OutputGrads {
                rgb: Some(&g_rgb),
                alpha: None,
                depth: g_depth.as_deref(),
            },
        )?;
        adam.step(model, &grads)?;
        stats.update(&grads, &out);
        if k == 0 && s.refine_pose {
            pose0 = pose_adam.step(&pose0, &grads.pose, s.pose_lr, 1.0).0;
        }
        recent.push(total);
        if recent.len() > views.len() {
            recent.remove(0);
        }
        if s.densify_every > 0 && (it + 1) % s.densify_every == 0 && it + 1 < s.iterations {
            densify_and_prune_tagged(model, adam, &mut stats, s.density, s.extent, rng, tags);
        }
    }
    let mean = recent.iter().sum::<f64>() / recent.len().max(1) as f64;
    Ok((mean, pose0))
}
