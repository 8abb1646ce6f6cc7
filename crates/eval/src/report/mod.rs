//! Evaluation of a tracker's output folder against a ground-truth sequence,
//! and the report: `metrics.json`, an HTML page and PNG plots.
//!
//! The prediction folder (what `gsgtrack run` writes, and what BundleSDF
//! writes) holds:
//! - `poses/NNNNNN.txt` or `ob_in_cam/NNNNNN.txt`: 4x4 `cam_from_obj` per
//!   frame, named like the ground truth's frames; a missing frame counts as
//!   a tracking failure (infinite ADD/ADD-S). The folder may also be a pose
//!   folder itself (`annotated_poses/`, `ob_in_cam/`: `NNNNNN.txt` files
//!   directly in it);
//! - optionally `model.ply`, the 3DGS model in the estimate's object
//!   frame: it is rendered at every estimated pose (the paper's PSNR/SSIM:
//!   `psnr`, `ssim`, and the silhouette IoU `mean_iou`) and at every
//!   ground-truth pose mapped into the estimate's frame by the first-frame
//!   alignment (`psnr_gt`, `ssim_gt`: the model alone, without the pose
//!   error);
//! - without `model.ply`, optionally `renders/NNNNNN.png`: renders at the
//!   estimated poses, for `psnr` and `ssim`;
//! - optionally `points.ply` (a surface point cloud) or `model.ply` (whose
//!   means are used), for the Chamfer distance.
//!
//! PSNR and SSIM are computed on masked object crops by default (see
//! [`metrics::masked_crop_psnr_ssim`]): render and frame composited on
//! black outside the ground-truth mask and cut to its bounding box.
//!
//! Conventions follow BundleSDF's evaluation: the estimate's object frame
//! is only defined up to a choice, so (by default) every estimated pose is
//! aligned by the first frame, `est_i <- est_i est_0^-1 gt_0`, and the
//! reconstruction is mapped into the ground-truth object frame by the same
//! transform, `p <- gt_0^-1 est_0 p`. APE and RPE are computed on the
//! camera trajectory in the object frame (`obj_from_cam`), as evo would on
//! OnePose's camera poses.

mod html;
mod model;
pub mod plot;

pub use html::write_report;
pub use model::Panel;
use model::{FrameImages, ModelImages, chamfer_cm, floater_pct};

use std::path::{Path, PathBuf};

use gsgtrack_lie::{LieGroup, SE3};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::EvalError;
use crate::io::Sequence;
use crate::io::text::read_pose;
use crate::metrics::{self, Alignment};

/// Options of [`evaluate`]; the defaults are the paper's protocol.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EvalOptions {
    /// Align the estimate by the first frame (BundleSDF's convention).
    pub align_first_frame: bool,
    /// Upper threshold of the ADD/ADD-S AUCs, metres (the paper reports
    /// AUCs on [0, 0.3] m; YCB-Video's usual range is 0.1 m).
    pub auc_max_m: f64,
    /// Threshold step of the trapezoid AUC, metres.
    pub auc_step_m: f64,
    /// Frame distance of the RPE pairs.
    pub rpe_delta: usize,
    /// Voxel edge of the Chamfer downsampling, metres (the paper's 5 mm).
    pub chamfer_voxel_m: f64,
    /// PSNR/SSIM on masked object crops (else over the whole image).
    pub masked_image_metrics: bool,
    /// Render `model.ply` for the image metrics when the prediction has
    /// one (else only `renders/` are read).
    pub render_model: bool,
    /// How far outside a frame's mask, in pixels, an opaque Gaussian of
    /// `model.ply` must project to count as a floater (ours: 2).
    pub floater_margin_px: usize,
}

impl Default for EvalOptions {
    fn default() -> Self {
        Self {
            align_first_frame: true,
            auc_max_m: 0.3,
            auc_step_m: 0.001,
            rpe_delta: 1,
            chamfer_voxel_m: 0.005,
            masked_image_metrics: true,
            render_model: true,
            floater_margin_px: 2,
        }
    }
}

/// A tracker's output folder, matched to the ground truth's frames.
#[derive(Clone, Debug)]
pub struct Prediction {
    /// The folder.
    pub dir: PathBuf,
    /// `cam_from_obj` per ground-truth frame (`None`: not tracked).
    pub poses: Vec<Option<SE3<f64>>>,
    /// Rendered image per frame, if the folder holds one.
    pub renders: Vec<Option<PathBuf>>,
    /// The reconstruction file, if any (`points.ply` or `model.ply`).
    pub reconstruction: Option<PathBuf>,
    /// The 3DGS model (`model.ply`), if any.
    pub model: Option<PathBuf>,
}

impl Prediction {
    /// Opens `dir` for the frame ids `frames` (see the module doc for the
    /// layout). Unreadable or malformed pose files are errors naming the
    /// file; a folder without any pose folder is an error.
    pub fn open(dir: impl AsRef<Path>, frames: &[String]) -> Result<Self, EvalError> {
        let dir = dir.as_ref().to_path_buf();
        if !dir.is_dir() {
            return Err(EvalError::io(&dir, "prediction folder does not exist"));
        }
        // The folder itself may be the pose folder (`annotated_poses/`,
        // `ob_in_cam/`, FoundationPose's output) when it holds a pose file
        // of some frame.
        let bare = frames
            .iter()
            .any(|f| dir.join(format!("{f}.txt")).is_file());
        let pose_dir = ["poses", "ob_in_cam"]
            .iter()
            .map(|s| dir.join(s))
            .find(|p| p.is_dir())
            .or_else(|| bare.then(|| dir.clone()))
            .ok_or_else(|| {
                EvalError::io(
                    &dir,
                    "no poses/ (or ob_in_cam/) folder with per-frame 4x4 cam_from_obj files, \
                     and no NAME.txt pose file of a ground-truth frame in the folder itself",
                )
            })?;
        let poses = frames
            .iter()
            .map(|f| {
                let p = pose_dir.join(format!("{f}.txt"));
                if p.exists() {
                    read_pose(&p).map(Some)
                } else {
                    Ok(None)
                }
            })
            .collect::<Result<Vec<_>, _>>()?;
        let renders = frames
            .iter()
            .map(|f| Some(dir.join("renders").join(format!("{f}.png"))).filter(|p| p.exists()))
            .collect();
        let reconstruction = ["points.ply", "model.ply"]
            .iter()
            .map(|s| dir.join(s))
            .find(|p| p.is_file());
        let model = Some(dir.join("model.ply")).filter(|p| p.is_file());
        Ok(Self {
            dir,
            poses,
            renders,
            reconstruction,
            model,
        })
    }
}

/// Per-frame figures.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameMetrics {
    /// Frame id.
    pub frame: String,
    /// ADD in metres (`None`: not tracked).
    pub add_m: Option<f64>,
    /// ADD-S in metres.
    pub adds_m: Option<f64>,
    /// Rotation error, degrees (geodesic).
    pub rotation_error_deg: Option<f64>,
    /// Translation error of `cam_from_obj`, metres.
    pub translation_error_m: Option<f64>,
    /// The object centre's (the mean of the model points) position error
    /// along the true viewing ray through it, metres, signed: positive when
    /// the estimate is too far from the camera
    /// ([`metrics::ray_errors`]).
    #[serde(default)]
    pub depth_error_m: Option<f64>,
    /// Its length across that ray, metres.
    #[serde(default)]
    pub lateral_error_m: Option<f64>,
    /// PSNR of the render at the estimated pose, dB.
    pub psnr: Option<f64>,
    /// SSIM of the render at the estimated pose.
    pub ssim: Option<f64>,
    /// PSNR of the model rendered at the ground-truth pose, dB.
    pub psnr_gt: Option<f64>,
    /// SSIM of the model rendered at the ground-truth pose.
    pub ssim_gt: Option<f64>,
    /// IoU of the silhouette rendered at the estimated pose with the
    /// visible mask, occluder pixels (`masks_occluder/`) left out.
    pub iou: Option<f64>,
}

/// The figures of one evaluation. Areas under curves are in percent.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Ground-truth frames.
    pub frames: usize,
    /// Frames with an estimate.
    pub tracked_frames: usize,
    /// ADD-S AUC on [0, auc_max_m] (VOCap rule), percent.
    pub adds_auc: f64,
    /// ADD AUC (VOCap rule), percent.
    pub add_auc: f64,
    /// ADD-S AUC on [0, 0.1 m] (YCB-Video's range), percent.
    pub adds_auc_10cm: f64,
    /// ADD AUC on [0, 0.1 m], percent.
    pub add_auc_10cm: f64,
    /// ADD-S AUC by the trapezoid rule, percent.
    pub adds_auc_trapezoid: f64,
    /// ADD AUC by the trapezoid rule, percent.
    pub add_auc_trapezoid: f64,
    /// The AUC's upper threshold, metres.
    pub auc_max_m: f64,
    /// Mean ADD over tracked frames, cm.
    pub mean_add_cm: f64,
    /// Mean ADD-S over tracked frames, cm.
    pub mean_adds_cm: f64,
    /// Mean rotation error over tracked frames, degrees.
    pub mean_rotation_error_deg: f64,
    /// Median rotation error over tracked frames, degrees.
    pub median_rotation_error_deg: f64,
    /// Largest rotation error over tracked frames, degrees.
    pub max_rotation_error_deg: f64,
    /// Mean of the signed distance errors along the viewing ray
    /// (`depth_error_m`) over tracked frames, cm: the bias of the object's
    /// distance (positive: too far).
    #[serde(default)]
    pub mean_depth_error_cm: Option<f64>,
    /// Mean of their absolute values, cm.
    #[serde(default)]
    pub mean_abs_depth_error_cm: Option<f64>,
    /// Mean error across the viewing ray (`lateral_error_m`), cm.
    #[serde(default)]
    pub mean_lateral_error_cm: Option<f64>,
    /// APE (translation RMSE) of the camera trajectory in the object frame,
    /// after the first-frame alignment only, cm.
    pub ape_cm: f64,
    /// APE after a further SE(3) Umeyama alignment, cm.
    pub ape_se3_cm: f64,
    /// APE after a Sim(3) Umeyama alignment, cm (`None` with fewer than 3
    /// tracked frames).
    pub ape_sim3_cm: Option<f64>,
    /// RPE (translation RMSE over pairs `rpe_delta` apart), cm.
    pub rpe_cm: Option<f64>,
    /// Mean PSNR of the renders at the estimated poses, dB (the paper's).
    pub psnr: Option<f64>,
    /// Mean SSIM of the renders at the estimated poses.
    pub ssim: Option<f64>,
    /// Mean PSNR of the model at the ground-truth poses, dB.
    pub psnr_gt: Option<f64>,
    /// Mean SSIM of the model at the ground-truth poses.
    pub ssim_gt: Option<f64>,
    /// Mean silhouette IoU at the estimated poses.
    pub mean_iou: Option<f64>,
    /// Smallest per-frame silhouette IoU.
    pub min_iou: Option<f64>,
    /// Chamfer distance of the reconstruction, cm.
    pub chamfer_cm: Option<f64>,
    /// Floaters: of the 3DGS model's opaque Gaussians (opacity above 0.5),
    /// the percentage outside the object's visual hull: whose centre,
    /// after the first-frame alignment, projects onto the background of at
    /// least one frame at its ground-truth pose (beyond
    /// `floater_margin_px` of the mask, not on `masks_occluder/`). They
    /// are what spills past the silhouette in views the model was not
    /// fitted to; `None` without `model.ply` or masks.
    pub floater_pct: Option<f64>,
}

/// An evaluation: the summary, the per-frame figures and what the plots
/// need.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Evaluation {
    /// Headline figures.
    pub summary: Summary,
    /// Options used.
    pub options: EvalOptions,
    /// Per frame.
    pub per_frame: Vec<FrameMetrics>,
    /// Ground-truth camera positions in the object frame, metres.
    pub gt_trajectory: Vec<[f64; 3]>,
    /// Estimated (aligned) camera positions in the object frame; `None`
    /// where not tracked.
    pub est_trajectory: Vec<Option<[f64; 3]>>,
    /// Side-by-side views of the first, the middle and the last frame
    /// (where there is a model or a render to show), for the report.
    #[serde(skip)]
    pub panels: Vec<Panel>,
}

/// The ground-truth object: points for ADD/ADD-S (the model's vertices,
/// metres, object frame) and a surface cloud for the Chamfer distance.
#[derive(Clone, Debug)]
pub struct GroundTruthModel {
    /// Points for ADD/ADD-S.
    pub points: Vec<Vector3<f64>>,
    /// Surface samples for Chamfer.
    pub surface: Vec<[f64; 3]>,
}

impl GroundTruthModel {
    /// The object from a mesh file (any format [`Mesh::read`] takes),
    /// its positions multiplied by `scale` (`0.001` for a model in
    /// millimetres, as BOP's are): its vertices, and `surface_samples`
    /// surface points for the Chamfer distance.
    ///
    /// [`Mesh::read`]: crate::synth::mesh::Mesh::read
    pub fn from_mesh_file(
        path: &Path,
        scale: f32,
        surface_samples: usize,
    ) -> Result<Self, EvalError> {
        if !(scale > 0.0 && scale.is_finite()) {
            return Err(EvalError::Invalid(format!(
                "mesh scale {scale} must be positive"
            )));
        }
        let mesh = crate::synth::mesh::Mesh::read(path)?.scaled(scale);
        Ok(model_from_mesh(&mesh, surface_samples))
    }

    /// The object of a sequence: from the mesh when given (its vertices,
    /// and `surface_samples` surface points for the Chamfer distance),
    /// else from the sequence's `model_points.txt` (no Chamfer).
    pub fn for_sequence(
        seq_dir: &Path,
        mesh: Option<&Path>,
        surface_samples: usize,
    ) -> Result<Self, EvalError> {
        if let Some(m) = mesh {
            return Self::from_mesh_file(m, 1.0, surface_samples);
        }
        let p = seq_dir.join("model_points.txt");
        if !p.exists() {
            return Err(EvalError::Invalid(format!(
                "{} has no model_points.txt: give the object mesh with --model",
                seq_dir.display()
            )));
        }
        Ok(Self {
            points: crate::synth::read_model_points(&p)?,
            surface: Vec::new(),
        })
    }
}

impl Summary {
    /// The figures as `gsgtrack eval` prints them, one per line.
    pub fn text(&self) -> String {
        let opt = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.3}"));
        [
            format!("frames tracked   {} / {}", self.tracked_frames, self.frames),
            format!(
                "ADD-S AUC        {:.2} %   (VOCap, [0, {} m]; trapezoid {:.2}; [0, 0.1 m]: {:.2})",
                self.adds_auc, self.auc_max_m, self.adds_auc_trapezoid, self.adds_auc_10cm
            ),
            format!(
                "ADD AUC          {:.2} %   (trapezoid {:.2}; [0, 0.1 m]: {:.2})",
                self.add_auc, self.add_auc_trapezoid, self.add_auc_10cm
            ),
            format!(
                "mean ADD-S / ADD {:.2} / {:.2} cm, rotation mean {:.2} / max {:.2} deg",
                self.mean_adds_cm,
                self.mean_add_cm,
                self.mean_rotation_error_deg,
                self.max_rotation_error_deg
            ),
            format!(
                "distance error   {} cm mean |along the ray| ({} signed, + too far), {} cm across",
                opt(self.mean_abs_depth_error_cm),
                opt(self.mean_depth_error_cm),
                opt(self.mean_lateral_error_cm)
            ),
            format!(
                "APE              {:.3} cm (SE3-aligned {:.3}, Sim3-aligned {})",
                self.ape_cm,
                self.ape_se3_cm,
                opt(self.ape_sim3_cm)
            ),
            format!("RPE              {} cm", opt(self.rpe_cm)),
            format!(
                "PSNR / SSIM      {} dB / {} (at the true poses {} dB / {}); IoU {}",
                opt(self.psnr),
                opt(self.ssim),
                opt(self.psnr_gt),
                opt(self.ssim_gt),
                opt(self.mean_iou)
            ),
            format!("Chamfer          {} cm", opt(self.chamfer_cm)),
            format!(
                "floaters         {} % of the opaque Gaussians outside the visual hull",
                opt(self.floater_pct)
            ),
        ]
        .join("\n")
    }
}

fn mean(v: impl Iterator<Item = f64>) -> Option<f64> {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    (n > 0).then(|| s / n as f64)
}

fn xyz(v: &Vector3<f64>) -> [f64; 3] {
    [v.x, v.y, v.z]
}

/// Evaluates `pred` against the ground-truth sequence `gt` (which must hold
/// annotated poses for every frame) and the object `model`.
pub fn evaluate(
    gt: &Sequence,
    pred: &Prediction,
    model: &GroundTruthModel,
    opts: &EvalOptions,
) -> Result<Evaluation, EvalError> {
    if model.points.is_empty() {
        return Err(EvalError::Invalid(
            "the ground-truth model has no points".into(),
        ));
    }
    if pred.poses.len() != gt.len() {
        return Err(EvalError::Invalid(format!(
            "{} predicted frames for {} ground-truth frames",
            pred.poses.len(),
            gt.len()
        )));
    }
    if !(opts.auc_max_m > 0.0 && opts.auc_step_m > 0.0 && opts.chamfer_voxel_m >= 0.0) {
        return Err(EvalError::Invalid(format!(
            "invalid evaluation options {opts:?}"
        )));
    }
    let gt_poses = gt.poses()?;
    // The correction est_0^-1 gt_0 (identity without first-frame alignment).
    let fix = if opts.align_first_frame {
        let e0 = pred.poses.first().copied().flatten().ok_or_else(|| {
            EvalError::Invalid(format!(
                "first-frame alignment needs an estimate for the first frame ({})",
                gt.frames.first().map_or("-", |s| s.as_str())
            ))
        })?;
        e0.inverse() * gt_poses[0]
    } else {
        SE3::identity()
    };
    let est: Vec<Option<SE3<f64>>> = pred.poses.iter().map(|p| p.map(|e| e * fix)).collect();

    let mut images = ModelImages::open(pred, opts)?;
    let centre = if model.points.is_empty() {
        Vector3::zeros()
    } else {
        model.points.iter().sum::<Vector3<f64>>() / model.points.len() as f64
    };
    let mut per_frame = Vec::with_capacity(gt.len());
    let mut panels = Vec::new();
    let shown = [0, gt.len() / 2, gt.len().saturating_sub(1)];
    for (i, (g, e)) in gt_poses.iter().zip(&est).enumerate() {
        let mut im = match (pred.poses[i], e) {
            (Some(raw), Some(_)) => {
                images.frame(gt, i, &raw, &(*g * fix.inverse()), opts, shown.contains(&i))?
            }
            _ => FrameImages::default(),
        };
        panels.extend(im.panel.take());
        let ray = e.map(|e| metrics::ray_errors(g, &e, &centre));
        per_frame.push(FrameMetrics {
            frame: gt.frames[i].clone(),
            add_m: e.map(|e| metrics::add(g, &e, &model.points)),
            adds_m: e.map(|e| metrics::adds(g, &e, &model.points)),
            rotation_error_deg: e.map(|e| g.rotation_distance(&e).to_degrees()),
            translation_error_m: e.map(|e| (e.translation() - g.translation()).norm()),
            depth_error_m: ray.map(|r| r.0),
            lateral_error_m: ray.map(|r| r.1),
            psnr: im.psnr,
            ssim: im.ssim,
            psnr_gt: im.psnr_gt,
            ssim_gt: im.ssim_gt,
            iou: im.iou,
        });
    }
    let errors = |f: fn(&FrameMetrics) -> Option<f64>| {
        per_frame
            .iter()
            .map(|m| f(m).unwrap_or(f64::INFINITY))
            .collect::<Vec<f64>>()
    };
    let (add_e, adds_e) = (errors(|m| m.add_m), errors(|m| m.adds_m));

    // Trajectories of the camera in the object frame.
    let gt_traj: Vec<[f64; 3]> = gt_poses
        .iter()
        .map(|g| xyz(g.inverse().translation()))
        .collect();
    let est_traj: Vec<Option<[f64; 3]>> = est
        .iter()
        .map(|e| e.map(|e| xyz(e.inverse().translation())))
        .collect();
    let tracked: Vec<usize> = (0..gt.len()).filter(|&i| est[i].is_some()).collect();
    let gt_t: Vec<SE3<f64>> = tracked.iter().map(|&i| gt_poses[i].inverse()).collect();
    let est_t: Vec<SE3<f64>> = tracked
        .iter()
        .filter_map(|&i| est[i].map(|e| e.inverse()))
        .collect();
    let (ape, ape_se3, ape_sim3) = if tracked.is_empty() {
        (f64::INFINITY, f64::INFINITY, None)
    } else {
        let ape = metrics::ape_translation_rmse(&gt_t, &est_t, Alignment::None)?;
        let se3 = if tracked.len() >= 3 {
            metrics::ape_translation_rmse(&gt_t, &est_t, Alignment::Se3).unwrap_or(ape)
        } else {
            ape
        };
        let sim3 = (tracked.len() >= 3)
            .then(|| metrics::ape_translation_rmse(&gt_t, &est_t, Alignment::Sim3).ok())
            .flatten();
        (ape, se3, sim3)
    };
    let rpe = rpe_with_gaps(&gt_poses, &est, opts.rpe_delta);
    let chamfer = match &pred.reconstruction {
        Some(path) => Some(chamfer_cm(path, &fix, model, opts)?),
        None => None,
    };
    let floaters = match &pred.model {
        Some(path) => floater_pct(path, &fix, gt, &gt_poses, opts)?,
        None => None,
    };
    let frame_mean = |f: fn(&FrameMetrics) -> Option<f64>| mean(per_frame.iter().filter_map(f));
    let mut rot: Vec<f64> = per_frame
        .iter()
        .filter_map(|m| m.rotation_error_deg)
        .collect();
    rot.sort_by(f64::total_cmp);
    let median_rot = if rot.is_empty() {
        f64::INFINITY
    } else if rot.len() % 2 == 1 {
        rot[rot.len() / 2]
    } else {
        0.5 * (rot[rot.len() / 2 - 1] + rot[rot.len() / 2])
    };
    let summary = Summary {
        frames: gt.len(),
        tracked_frames: tracked.len(),
        adds_auc: metrics::auc_vocap(&adds_e, opts.auc_max_m),
        add_auc: metrics::auc_vocap(&add_e, opts.auc_max_m),
        adds_auc_10cm: metrics::auc_vocap(&adds_e, 0.1),
        add_auc_10cm: metrics::auc_vocap(&add_e, 0.1),
        adds_auc_trapezoid: metrics::auc_trapezoid(&adds_e, opts.auc_max_m, opts.auc_step_m),
        add_auc_trapezoid: metrics::auc_trapezoid(&add_e, opts.auc_max_m, opts.auc_step_m),
        auc_max_m: opts.auc_max_m,
        mean_add_cm: frame_mean(|m| m.add_m).map_or(f64::INFINITY, |v| v * 100.0),
        mean_adds_cm: frame_mean(|m| m.adds_m).map_or(f64::INFINITY, |v| v * 100.0),
        mean_rotation_error_deg: frame_mean(|m| m.rotation_error_deg).unwrap_or(f64::INFINITY),
        median_rotation_error_deg: median_rot,
        max_rotation_error_deg: rot.last().copied().unwrap_or(f64::INFINITY),
        mean_depth_error_cm: frame_mean(|m| m.depth_error_m).map(|v| v * 100.0),
        mean_abs_depth_error_cm: frame_mean(|m| m.depth_error_m.map(f64::abs)).map(|v| v * 100.0),
        mean_lateral_error_cm: frame_mean(|m| m.lateral_error_m).map(|v| v * 100.0),
        ape_cm: ape * 100.0,
        ape_se3_cm: ape_se3 * 100.0,
        ape_sim3_cm: ape_sim3.map(|v| v * 100.0),
        rpe_cm: rpe.map(|v| v * 100.0),
        psnr: frame_mean(|m| m.psnr),
        ssim: frame_mean(|m| m.ssim),
        psnr_gt: frame_mean(|m| m.psnr_gt),
        ssim_gt: frame_mean(|m| m.ssim_gt),
        mean_iou: frame_mean(|m| m.iou),
        min_iou: per_frame.iter().filter_map(|m| m.iou).reduce(f64::min),
        chamfer_cm: chamfer,
        floater_pct: floaters,
    };
    Ok(Evaluation {
        summary,
        options: opts.clone(),
        per_frame,
        gt_trajectory: gt_traj,
        est_trajectory: est_traj,
        panels,
    })
}

/// RPE over the pairs `(i, i + delta)` where both frames are tracked.
fn rpe_with_gaps(gt: &[SE3<f64>], est: &[Option<SE3<f64>>], delta: usize) -> Option<f64> {
    if delta == 0 {
        return None;
    }
    let mut se = 0.0;
    let mut n = 0usize;
    for i in 0..gt.len().saturating_sub(delta) {
        if let (Some(a), Some(b)) = (est[i], est[i + delta]) {
            // Camera poses in the object frame: obj_from_cam.
            let pair_gt = [gt[i].inverse(), gt[i + delta].inverse()];
            let pair_est = [a.inverse(), b.inverse()];
            let e = metrics::rpe_translation_rmse(&pair_gt, &pair_est, 1).ok()?;
            se += e * e;
            n += 1;
        }
    }
    (n > 0).then(|| (se / n as f64).sqrt())
}

/// The `--json` object: the summary's headline keys.
pub fn summary_json(e: &Evaluation) -> serde_json::Value {
    let mut v = serde_json::to_value(&e.summary).unwrap_or(serde_json::Value::Null);
    // JSON has no infinity: an untracked sequence reads as null.
    if let serde_json::Value::Object(map) = &mut v {
        for (_, x) in map.iter_mut() {
            if x.as_f64().is_some_and(|f| !f.is_finite()) {
                *x = serde_json::Value::Null;
            }
        }
    }
    v
}

/// The ground-truth model from a mesh: its vertices for ADD/ADD-S (as
/// BundleSDF) and `surface_samples` area-uniform surface points for the
/// Chamfer distance.
pub fn model_from_mesh(
    mesh: &crate::synth::mesh::Mesh,
    surface_samples: usize,
) -> GroundTruthModel {
    GroundTruthModel {
        points: mesh
            .positions
            .iter()
            .map(|p| Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])))
            .collect(),
        surface: mesh.sample_surface(surface_samples, 0),
    }
}
