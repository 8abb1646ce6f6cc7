//! The model's figures: the render-based image metrics of each frame
//! (PSNR/SSIM at the estimated and at the true pose, IoU), the report's
//! panels, the share of floaters and the Chamfer distance.

use std::path::{Path, PathBuf};

use gsgtrack_lie::{Action, LieGroup, SE3};
use nalgebra::Vector3;

use super::{EvalOptions, GroundTruthModel, Prediction, xyz};
use crate::EvalError;
use crate::io::Sequence;
use crate::io::image::read_png;
use crate::metrics;

/// One frame beside the model: the frame, the render at the estimated
/// pose and their absolute difference on the visible mask (tripled, as
/// the masked metrics compare them), each cut to the mask's bounding box
/// with a margin, side by side on one RGB image.
#[derive(Clone, Debug, PartialEq)]
pub struct Panel {
    /// Frame id.
    pub frame: String,
    /// The frame's PSNR at the estimated pose, dB.
    pub psnr: Option<f64>,
    /// Image width (three tiles and two 4-pixel gaps).
    pub width: usize,
    /// Image height.
    pub height: usize,
    /// RGB in `[0, 1]`, row-major.
    pub rgb: Vec<f32>,
}

impl Panel {
    /// The panel of `frame` (RGB) and `render` (RGB), both `width x
    /// height`, cut around `mask` (the whole image without one).
    pub fn new(
        id: &str,
        psnr: Option<f64>,
        frame: &[f32],
        render: &[f32],
        mask: Option<&[bool]>,
        width: usize,
        height: usize,
    ) -> Self {
        let (mut x0, mut y0, mut x1, mut y1) = (width, height, 0, 0);
        for y in 0..height {
            for x in 0..width {
                if mask.is_none_or(|m| m[y * width + x]) {
                    (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x + 1), y1.max(y + 1));
                }
            }
        }
        if x0 >= x1 {
            (x0, y0, x1, y1) = (0, 0, width, height);
        }
        let pad = ((x1 - x0).max(y1 - y0) / 8).max(4);
        let (x0, y0) = (x0.saturating_sub(pad), y0.saturating_sub(pad));
        let (x1, y1) = ((x1 + pad).min(width), (y1 + pad).min(height));
        let (tw, th, gap) = (x1 - x0, y1 - y0, 4);
        let pw = 3 * tw + 2 * gap;
        let mut rgb = vec![1.0; pw * th * 3];
        for y in 0..th {
            for x in 0..tw {
                let i = (y0 + y) * width + x0 + x;
                let on = mask.is_none_or(|m| m[i]);
                for c in 0..3 {
                    let (f, r) = (frame[3 * i + c], render[3 * i + c]);
                    let d = if on {
                        (3.0 * (r - f).abs()).min(1.0)
                    } else {
                        0.0
                    };
                    for (t, v) in [f, r, d].into_iter().enumerate() {
                        rgb[3 * (y * pw + t * (tw + gap) + x) + c] = v.clamp(0.0, 1.0);
                    }
                }
            }
        }
        Self {
            frame: id.to_string(),
            psnr,
            width: pw,
            height: th,
            rgb,
        }
    }
}

/// The image figures of one frame.
#[derive(Default)]
pub(super) struct FrameImages {
    pub(super) panel: Option<Panel>,
    pub(super) psnr: Option<f64>,
    pub(super) ssim: Option<f64>,
    pub(super) psnr_gt: Option<f64>,
    pub(super) ssim_gt: Option<f64>,
    pub(super) iou: Option<f64>,
}

/// Where the image figures come from: the 3DGS model rendered on the CPU,
/// or the prediction's `renders/`.
pub(super) struct ModelImages<'a> {
    model: Option<(gsgtrack_splat::GaussianModel, gsgtrack_splat::CpuRenderer)>,
    renders: &'a [Option<PathBuf>],
}

impl<'a> ModelImages<'a> {
    pub(super) fn open(pred: &'a Prediction, opts: &EvalOptions) -> Result<Self, EvalError> {
        let model = match (&pred.model, opts.render_model) {
            (Some(path), true) => Some((
                gsgtrack_splat::ply::read(path).map_err(|e| EvalError::io(path, e))?,
                gsgtrack_splat::CpuRenderer::new(),
            )),
            _ => None,
        };
        Ok(Self {
            model,
            renders: &pred.renders,
        })
    }

    /// Frame `i`'s figures: the model at the estimated pose `est` and at
    /// the ground-truth pose in the estimate's frame `gt_pose`, or the
    /// render file.
    pub(super) fn frame(
        &mut self,
        gt: &Sequence,
        i: usize,
        est: &SE3<f64>,
        gt_pose: &SE3<f64>,
        opts: &EvalOptions,
        panel: bool,
    ) -> Result<FrameImages, EvalError> {
        if self.model.is_none() && self.renders[i].is_none() {
            // Nothing to compare: do not read the frame.
            return Ok(FrameImages::default());
        }
        let frame = gt.rgb(i)?;
        let mask = gt.mask(i)?;
        if mask.as_ref().is_some_and(|m| !m.iter().any(|&v| v)) {
            // The object is not visible: nothing to compare.
            return Ok(FrameImages::default());
        }
        let compare = |rendered: &[f32]| -> Result<(f64, f64), EvalError> {
            match mask.as_deref().filter(|_| opts.masked_image_metrics) {
                Some(m) => metrics::masked_crop_psnr_ssim(rendered, &frame, gt.width, gt.height, m),
                None => Ok((
                    metrics::psnr(rendered, &frame, 3, None)?,
                    metrics::ssim(rendered, &frame, gt.width, gt.height, 3, None)?,
                )),
            }
        };
        let Some((model, renderer)) = &mut self.model else {
            let Some(path) = &self.renders[i] else {
                return Ok(FrameImages::default());
            };
            let img = read_png(path)?;
            if (img.width, img.height) != (gt.width, gt.height) {
                return Err(EvalError::io(
                    path,
                    format!(
                        "render is {}x{}, the sequence {}x{}",
                        img.width, img.height, gt.width, gt.height
                    ),
                ));
            }
            let rendered = img.to_rgb_f32();
            let (p, s) = compare(&rendered)?;
            let panel = panel.then(|| {
                Panel::new(
                    &gt.frames[i],
                    Some(p),
                    &frame,
                    &rendered,
                    mask.as_deref(),
                    gt.width,
                    gt.height,
                )
            });
            return Ok(FrameImages {
                panel,
                psnr: Some(p),
                ssim: Some(s),
                ..FrameImages::default()
            });
        };
        let mut render = |pose: &SE3<f64>| -> Result<gsgtrack_splat::RenderOutput, EvalError> {
            use gsgtrack_splat::Renderer;
            let cam = gsgtrack_splat::Camera::new(gt.intrinsics, gt.width, gt.height, pose.cast())
                .map_err(|e| EvalError::Invalid(e.to_string()))?;
            renderer
                .render(model, &cam, &gsgtrack_splat::RenderSettings::default())
                .map_err(|e| EvalError::Invalid(e.to_string()))
        };
        let at_est = render(est)?;
        let at_gt = render(gt_pose)?;
        let (p, s) = compare(&at_est.rgb)?;
        let (pg, sg) = compare(&at_gt.rgb)?;
        let iou = match &mask {
            Some(m) => Some(metrics::silhouette_iou(
                &at_est.alpha,
                m,
                gt.occluder_mask(i)?.as_deref(),
            )),
            None => None,
        };
        let panel = panel.then(|| {
            Panel::new(
                &gt.frames[i],
                Some(p),
                &frame,
                &at_est.rgb,
                mask.as_deref(),
                gt.width,
                gt.height,
            )
        });
        Ok(FrameImages {
            panel,
            psnr: Some(p),
            ssim: Some(s),
            psnr_gt: Some(pg),
            ssim_gt: Some(sg),
            iou,
        })
    }
}

/// The ground-truth surface points (the mesh's samples, else its vertices).
fn gt_surface(model: &GroundTruthModel) -> Vec<[f64; 3]> {
    if model.surface.is_empty() {
        model.points.iter().map(xyz).collect()
    } else {
        model.surface.clone()
    }
}

/// [`Summary::floater_pct`] of the model at `path`: the opaque Gaussians
/// whose centre, moved into the ground-truth object frame, projects onto
/// the background of some frame at its ground-truth pose (outside the mask
/// dilated by `floater_margin_px` and outside `masks_occluder/`); `None`
/// when the model has no opaque Gaussian or the sequence no masks.
pub(super) fn floater_pct(
    path: &Path,
    fix: &SE3<f64>,
    gt: &Sequence,
    gt_poses: &[SE3<f64>],
    opts: &EvalOptions,
) -> Result<Option<f64>, EvalError> {
    let gaussians = gsgtrack_splat::ply::read(path).map_err(|e| EvalError::io(path, e))?;
    let to_gt = fix.inverse();
    let centres: Vec<Vector3<f64>> = (0..gaussians.len())
        .filter(|&i| gaussians.opacity(i) > 0.5)
        .map(|i| {
            let m = gaussians.means[i];
            to_gt.act(&Vector3::new(
                f64::from(m[0]),
                f64::from(m[1]),
                f64::from(m[2]),
            ))
        })
        .collect();
    if centres.is_empty() {
        return Ok(None);
    }
    let (w, h) = (gt.width, gt.height);
    let k = gt.intrinsics.to_f64();
    let mut floating = vec![false; centres.len()];
    let mut any_mask = false;
    for (i, pose) in gt_poses.iter().enumerate() {
        let Some(mask) = gt.mask(i)? else { continue };
        any_mask = true;
        let near = gsgtrack_splat::loss::edt::dilate(&mask, w, h, opts.floater_margin_px);
        let occluder = gt.occluder_mask(i)?;
        for (c, f) in centres.iter().zip(floating.iter_mut()) {
            if *f {
                continue;
            }
            let Some(uv) = k.project(&pose.act(c)) else {
                continue;
            };
            let (u, v) = (uv.x, uv.y);
            if !(u >= 0.0 && v >= 0.0 && u < w as f64 && v < h as f64) {
                continue;
            }
            let p = v as usize * w + u as usize;
            *f = !near[p] && occluder.as_ref().is_none_or(|o| !o[p]);
        }
    }
    let far = floating.iter().filter(|&&f| f).count();
    Ok(any_mask.then(|| 100.0 * far as f64 / centres.len() as f64))
}

pub(super) fn chamfer_cm(
    path: &Path,
    fix: &SE3<f64>,
    model: &GroundTruthModel,
    opts: &EvalOptions,
) -> Result<f64, EvalError> {
    let points = gsgtrack_splat::ply::read_points(path)
        .map_err(|e| EvalError::Invalid(e.to_string()))?
        .points;
    if points.is_empty() {
        return Err(EvalError::io(path, "the reconstruction has no points"));
    }
    // gt_obj_from_est_obj = gt_0^-1 est_0 = fix^-1, with fix = est_0^-1 gt_0.
    let to_gt = fix.inverse();
    let pred: Vec<[f64; 3]> = points
        .iter()
        .map(|p| {
            xyz(&to_gt.act(&Vector3::new(
                f64::from(p[0]),
                f64::from(p[1]),
                f64::from(p[2]),
            )))
        })
        .collect();
    let surface = gt_surface(model);
    let (a, b) = if opts.chamfer_voxel_m > 0.0 {
        (
            metrics::voxel_downsample(&pred, opts.chamfer_voxel_m),
            metrics::voxel_downsample(&surface, opts.chamfer_voxel_m),
        )
    } else {
        (pred, surface)
    };
    Ok(metrics::chamfer(&a, &b) * 100.0)
}
