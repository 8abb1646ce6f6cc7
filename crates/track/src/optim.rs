//! The two optimisations on the 3DGS model: pose-only tracking against the
//! frozen model (DESIGN.md step 5) and joint model + pose refinement on
//! keyframes (steps 3 and 9).

use gsgtrack_lie::rng::Rng;
use gsgtrack_lie::{LieGroup, SE3};
use gsgtrack_splat::density::{DensityParams, DensityStats, densify_and_prune_tagged};
use gsgtrack_splat::loss::{self, SilhouetteMaps};
use gsgtrack_splat::{
    Adam, Camera, GaussianModel, Intrinsics, OutputGrads, RenderOutput, RenderSettings, Renderer,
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
    let weights: Vec<f32> = view
        .mask
        .iter()
        .map(|&m| if m { 1.0 } else { 0.0 })
        .collect();
    let maps = if cfg.silhouette {
        Some(SilhouetteMaps::new(
            &view.mask,
            view.width(),
            view.height(),
        )?)
    } else {
        None
    };
    let mut pose = *start;
    let mut adam = PoseAdam::default();
    let mut loss_value = 0.0;
    let mut iterations = 0;
    let mut last: Option<RenderOutput> = None;
    for it in 0..cfg.iterations {
        let cam = camera(view, &pose)?;
        let out = r.render(model, &cam, &settings)?;
        let (l1, g_rgb) = loss::l1_rgb(
            &out.rgb,
            &target,
            cfg.photometric_in_mask.then_some(&weights[..]),
        )?;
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
        last = Some(out);
        if norm < cfg.stop_update_norm {
            break;
        }
    }
    let iou = match last {
        Some(_) => {
            let out = r.render(model, &camera(view, &pose)?, &settings)?;
            silhouette_iou(&out.alpha, &view.mask)
        }
        None => 0.0,
    };
    Ok(TrackOutcome {
        pose,
        iterations,
        loss: loss_value,
        iou,
    })
}

/// The tracking objective at `pose`: L1 on the masked image (inside the
/// mask only if so configured) plus the weighted silhouette loss, and its
/// gradients with respect to the images.
struct Objective<'a> {
    view: &'a View,
    target: Vec<f32>,
    weights: Vec<f32>,
    maps: Option<SilhouetteMaps>,
    cfg: &'a TrackingConfig,
}

impl Objective<'_> {
    fn eval<R: Renderer>(
        &self,
        r: &mut R,
        model: &GaussianModel,
        pose: &SE3<f64>,
        want_grad: bool,
    ) -> Result<(f64, Option<[f64; 6]>, RenderOutput), TrackError> {
        let settings = RenderSettings::default();
        let cam = camera(self.view, pose)?;
        let out = r.render(model, &cam, &settings)?;
        let (l1, g_rgb) = loss::l1_rgb(
            &out.rgb,
            &self.target,
            self.cfg.photometric_in_mask.then_some(&self.weights[..]),
        )?;
        let mut total = l1;
        let mut g_alpha = None;
        if let Some(m) = &self.maps {
            let (ls, g) = loss::silhouette(&out.alpha, m)?;
            total += self.cfg.silhouette_weight * ls;
            g_alpha = Some(
                g.iter()
                    .map(|x| x * self.cfg.silhouette_weight as f32)
                    .collect::<Vec<f32>>(),
            );
        }
        let grad = if want_grad {
            Some(
                r.backward(
                    model,
                    &cam,
                    &settings,
                    &OutputGrads {
                        rgb: Some(&g_rgb),
                        alpha: g_alpha.as_deref(),
                        depth: None,
                    },
                )?
                .pose,
            )
        } else {
            None
        };
        Ok((total, grad, out))
    }
}

/// Pose-only tracking by preconditioned gradient descent with a
/// backtracking line search: coordinates `(t, r theta)` (translation, and
/// rotation about the object centre times the object radius `radius`, so
/// both move surface points by comparable amounts); each step is accepted
/// only if the loss decreases, else halved; stops when the accepted step
/// moves surface points by less than `stop_update_norm` metres.
pub fn track_pose_line_search<R: Renderer>(
    r: &mut R,
    model: &GaussianModel,
    view: &View,
    start: &SE3<f64>,
    cfg: &TrackingConfig,
    radius: f64,
) -> Result<TrackOutcome, TrackError> {
    let obj = Objective {
        view,
        target: masked_target(view),
        weights: view
            .mask
            .iter()
            .map(|&m| if m { 1.0 } else { 0.0 })
            .collect(),
        maps: if cfg.silhouette {
            Some(SilhouetteMaps::new(
                &view.mask,
                view.width(),
                view.height(),
            )?)
        } else {
            None
        },
        cfg,
    };
    let radius = radius.max(1e-3);
    let mut pose = *start;
    let (mut f, g, _) = obj.eval(r, model, &pose, true)?;
    let mut g = g.unwrap_or([0.0; 6]);
    let mut step_len = cfg.lr_translation; // metres of surface motion
    let mut iterations = 0;
    let mut evals = 1;
    while iterations < cfg.iterations && evals < 3 * cfg.iterations {
        iterations += 1;
        let c = *pose.translation();
        let gl = Vector6::from_column_slice(&g);
        let (g_rho, g_phi) = (
            gl.fixed_rows::<3>(0).into_owned(),
            gl.fixed_rows::<3>(3).into_owned(),
        );
        // Gradient in (t, r theta) coordinates about the object centre.
        let g_c_phi = g_phi - c.cross(&g_rho);
        let gu = Vector6::new(
            g_rho.x,
            g_rho.y,
            g_rho.z,
            g_c_phi.x / radius,
            g_c_phi.y / radius,
            g_c_phi.z / radius,
        );
        let norm = gu.norm();
        if norm < 1e-300 {
            break;
        }
        let mut accepted = false;
        for _ in 0..6 {
            let du = -gu * (step_len / norm);
            let (s_t, s_phi) = (
                du.fixed_rows::<3>(0).into_owned(),
                du.fixed_rows::<3>(3).into_owned() / radius,
            );
            let rho: Vector3<f64> = s_t - c.cross(&s_phi);
            let left = Vector6::new(rho.x, rho.y, rho.z, s_phi.x, s_phi.y, s_phi.z);
            let cand = SE3::exp(&left) * pose;
            let (fc, gc, _) = obj.eval(r, model, &cand, true)?;
            evals += 1;
            if fc < f {
                pose = cand;
                f = fc;
                g = gc.unwrap_or([0.0; 6]);
                accepted = true;
                break;
            }
            step_len *= 0.5;
        }
        if !accepted || step_len < cfg.stop_update_norm {
            break;
        }
        step_len *= 1.5;
    }
    let out = r.render(model, &camera(view, &pose)?, &RenderSettings::default())?;
    Ok(TrackOutcome {
        pose,
        iterations,
        loss: f,
        iou: silhouette_iou(&out.alpha, &view.mask),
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
    let masks: Vec<Vec<f32>> = views
        .iter()
        .map(|v| {
            v.view
                .mask
                .iter()
                .map(|&m| if m { 1.0 } else { 0.0 })
                .collect()
        })
        .collect();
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
        let (l1, g_rgb) = loss::l1_rgb(&out.rgb, &targets[k], None)?;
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
