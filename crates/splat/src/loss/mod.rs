//! Image losses with their gradients with respect to the rendered images.
//!
//! Each returns `(value, gradient)`, the gradient laid out like the input
//! image, ready for [`OutputGrads`](crate::OutputGrads). Masks are
//! per-pixel weights in `[0, 1]` (1 = counted); means are over the
//! counted pixels (channels included for RGB).

pub mod edt;
mod ssim;

pub use ssim::{SsimWindow, ssim, ssim_loss, ssim_loss_masked};

use crate::SplatError;

fn check(name: &str, got: usize, want: usize) -> Result<(), SplatError> {
    if got == want {
        Ok(())
    } else {
        Err(SplatError::Size(format!(
            "{name} has {got} values, expected {want}"
        )))
    }
}

/// Masked L1 photometric loss `sum_p m_p sum_c |I - I*| / (3 sum_p m_p)`.
/// Gradient: `m_p sign(I - I*) / (3 sum m)`.
pub fn l1_rgb(
    render: &[f32],
    target: &[f32],
    mask: Option<&[f32]>,
) -> Result<(f64, Vec<f32>), SplatError> {
    check("target", target.len(), render.len())?;
    let np = render.len() / 3;
    if let Some(m) = mask {
        check("mask", m.len(), np)?;
    }
    let weight = |p: usize| mask.map_or(1.0, |m| m[p]);
    let total: f64 = (0..np).map(|p| f64::from(weight(p))).sum::<f64>() * 3.0;
    if total <= 0.0 {
        return Ok((0.0, vec![0.0; render.len()]));
    }
    let mut value = 0.0f64;
    let mut grad = vec![0.0f32; render.len()];
    let inv = (1.0 / total) as f32;
    for (i, (r, t)) in render.iter().zip(target).enumerate() {
        let w = weight(i / 3);
        let d = r - t;
        value += f64::from(w * d.abs());
        grad[i] = w
            * inv
            * if d > 0.0 {
                1.0
            } else if d < 0.0 {
                -1.0
            } else {
                0.0
            };
    }
    Ok((value / total, grad))
}

/// The paper's confidence-weighted depth loss as a weighted mean,
/// `L_D = sum_p m_p C_p |D - D*| / sum_p m_p C_p`, over pixels with a
/// target (`target > 0` and finite; negative confidences count as 0).
/// Gradient: `m_p C_p sign(D - D*) / sum m C`. The paper does not give the
/// normalisation; dividing by the confidences too keeps the term's weight
/// independent of how the confidence is calibrated (DUSt3R's runs from 1 to
/// tens: divided by `sum m` alone, a confidence of 10 made the depth term
/// ten times heavier than its weight says, and on ground-truth poses it
/// cost the model 1.5 dB).
pub fn depth_l1(
    depth: &[f32],
    target: &[f32],
    confidence: &[f32],
    mask: Option<&[f32]>,
) -> Result<(f64, Vec<f32>), SplatError> {
    check("target depth", target.len(), depth.len())?;
    check("confidence", confidence.len(), depth.len())?;
    if let Some(m) = mask {
        check("mask", m.len(), depth.len())?;
    }
    let valid = |p: usize| target[p] > 0.0 && target[p].is_finite();
    let weight = |p: usize| {
        if valid(p) {
            mask.map_or(1.0, |m| m[p])
        } else {
            0.0
        }
    };
    let total: f64 = (0..depth.len())
        .map(|p| f64::from(weight(p) * confidence[p].max(0.0)))
        .sum();
    let mut grad = vec![0.0f32; depth.len()];
    if total <= 0.0 || !total.is_finite() {
        return Ok((0.0, grad));
    }
    let mut value = 0.0;
    for p in 0..depth.len() {
        let w = weight(p) * confidence[p].max(0.0);
        if w == 0.0 {
            continue;
        }
        let d = depth[p] - target[p];
        value += f64::from(w * d.abs());
        grad[p] = (f64::from(w) / total) as f32
            * if d > 0.0 {
                1.0
            } else if d < 0.0 {
                -1.0
            } else {
                0.0
            };
    }
    Ok((value / total, grad))
}

/// Distance maps of a target silhouette for [`silhouette`].
#[derive(Clone, Debug)]
pub struct SilhouetteMaps {
    /// Distance from a mask pixel to the nearest non-mask pixel (0 outside).
    pub inside: Vec<f32>,
    /// Distance from a non-mask pixel to the mask (0 inside).
    pub outside: Vec<f32>,
}

impl SilhouetteMaps {
    /// Exact Euclidean transforms of `mask` (true = object). A mask with no
    /// object pixel, or no background pixel, has no finite distances; then
    /// the missing side's distances are set to the image diagonal, so that
    /// the loss stays finite and still pulls the silhouette the right way.
    pub fn new(mask: &[bool], width: usize, height: usize) -> Result<Self, SplatError> {
        check("mask", mask.len(), width * height)?;
        let (mut inside, mut outside) = edt::inside_outside(mask, width, height);
        let diag = ((width * width + height * height) as f32).sqrt();
        for v in inside.iter_mut().chain(outside.iter_mut()) {
            if !v.is_finite() {
                *v = diag;
            }
        }
        Ok(Self { inside, outside })
    }
}

/// The distance-transform silhouette loss of the tracker's step 5 (`docs/ARCHITECTURE.md`):
/// `L_s = mean_p( D_in(p) (1 - A(p)) + D_out(p) A(p) )` with `A` the
/// rendered alpha, `D_in` the distance into the target mask and `D_out`
/// the distance from it (pixels). This form (instead of the paper's
/// `D_S (1 - S~) + D_S~ (1 - S)`, whose second term has no gradient with
/// `D_S~` held fixed) pulls alpha into the mask and pushes it out of the
/// background even where the two do not overlap. Gradient with respect to
/// alpha: `(D_out - D_in) / n`.
pub fn silhouette(alpha: &[f32], maps: &SilhouetteMaps) -> Result<(f64, Vec<f32>), SplatError> {
    check("silhouette maps", maps.inside.len(), alpha.len())?;
    let n = alpha.len() as f64;
    let mut value = 0.0;
    let mut grad = vec![0.0f32; alpha.len()];
    for p in 0..alpha.len() {
        let (di, dout) = (maps.inside[p], maps.outside[p]);
        value += f64::from(di * (1.0 - alpha[p]) + dout * alpha[p]);
        grad[p] = ((f64::from(dout) - f64::from(di)) / n) as f32;
    }
    Ok((value / n, grad))
}
