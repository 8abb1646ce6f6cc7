//! The occlusion rule shared by tracking, mapping and mask-based pruning:
//! which pixels a loss compares, and what it asks of them.
//!
//! Every crop pixel is one of three classes ([`PixelClass`], made by
//! [`classify`]):
//! - **object**: inside the visible mask; photometric and depth loss, and
//!   the rendered alpha is pulled to 1;
//! - **unknown**: may hide the object (an occluder in front of it): no loss
//!   at all, and mask-based pruning does not count it against a Gaussian;
//! - **background**: certainly not the object and not occluding it: the
//!   rendered alpha is pulled to 0.
//!
//! Unknown pixels are the occluder mask when the sequence ships one
//! (`masks_occluder/`, as HO3D's hand masks), else the gaps of the mask
//! inside its convex hull ([`hull_gaps`]: fingers across the object), in
//! both cases dilated by [`OcclusionConfig::dilate_px`] (the occluder's
//! edge, where masks disagree by a pixel or two) and never on the mask.
//!
//! With the rule off (`occlusion.enabled = false`) the losses are the
//! earlier whole-crop L1 against the masked image, black outside, which
//! teaches the model that an occluded part of the object is empty.

/// The mask dilation the rule uses (shared with the evaluation).
pub use gsgtrack_splat::loss::edt::dilate;
use serde::{Deserialize, Serialize};

use crate::frame::View;

/// The class of a crop pixel (see the module doc).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum PixelClass {
    /// Inside the visible mask.
    Object,
    /// Neither the object nor in front of it.
    Background,
    /// May hide the object: no loss.
    Unknown,
}

/// The occlusion rule (ours; see the module doc).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OcclusionConfig {
    /// Use the three-class rule (else the whole-crop L1 of earlier
    /// versions, kept for the ablation).
    pub enabled: bool,
    /// Use the sequence's occluder masks when it has them.
    pub occluder_masks: bool,
    /// Without occluder masks, take the mask's hull gaps as unknown.
    pub hull_gaps: bool,
    /// Dilation of the unknown region, pixels of the working crop.
    pub dilate_px: usize,
    /// Weight of the alpha terms (object to 1, background to 0) against
    /// the photometric L1, in mapping.
    pub alpha_weight: f64,
}

impl Default for OcclusionConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            occluder_masks: true,
            hull_gaps: true,
            dilate_px: 2,
            alpha_weight: 0.5,
        }
    }
}

/// The three classes of `view`'s pixels under `cfg`.
pub fn classify(view: &View, cfg: &OcclusionConfig) -> Vec<PixelClass> {
    classify_masks(
        &view.mask,
        view.occluder.as_deref(),
        (view.width(), view.height()),
        cfg,
        cfg.dilate_px,
    )
}

/// [`classify`] on bare masks (`w x h`), the unknown region dilated by
/// `dilate_px` pixels.
pub fn classify_masks(
    mask: &[bool],
    occluder: Option<&[bool]>,
    (w, h): (usize, usize),
    cfg: &OcclusionConfig,
    dilate_px: usize,
) -> Vec<PixelClass> {
    let unknown = match (occluder, cfg.occluder_masks, cfg.hull_gaps) {
        (Some(o), true, _) => dilate(o, w, h, dilate_px),
        (_, _, true) => dilate(&hull_gaps(mask, w, h), w, h, dilate_px),
        _ => vec![false; mask.len()],
    };
    mask.iter()
        .zip(&unknown)
        .map(|(&m, &u)| {
            if m {
                PixelClass::Object
            } else if u {
                PixelClass::Unknown
            } else {
                PixelClass::Background
            }
        })
        .collect()
}

/// Photometric weights of the three-class rule: 1 on object pixels, 0
/// elsewhere.
pub fn object_weights(classes: &[PixelClass]) -> Vec<f32> {
    classes
        .iter()
        .map(|c| f32::from(u8::from(*c == PixelClass::Object)))
        .collect()
}

/// The alpha terms of the three-class rule: `weight` times the mean over
/// all pixels of `1 - alpha` on object pixels and `alpha` on background
/// pixels (unknown pixels: nothing). Returns the value and its gradient
/// with respect to alpha.
pub fn alpha_loss(alpha: &[f32], classes: &[PixelClass], weight: f64) -> (f64, Vec<f32>) {
    let n = alpha.len().max(1) as f64;
    let g = (weight / n) as f32;
    let mut value = 0.0f64;
    let grad = alpha
        .iter()
        .zip(classes)
        .map(|(&a, c)| match c {
            PixelClass::Object => {
                value += f64::from(1.0 - a);
                -g
            }
            PixelClass::Background => {
                value += f64::from(a);
                g
            }
            PixelClass::Unknown => 0.0,
        })
        .collect();
    (value * weight / n, grad)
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
pub(crate) fn gaps_if(view: &View, ignore_occluded: bool) -> Option<Vec<bool>> {
    ignore_occluded.then(|| hull_gaps(&view.mask, view.width(), view.height()))
}
