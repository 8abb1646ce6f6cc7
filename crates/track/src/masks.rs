//! Mask propagation: the object mask of a frame nobody segmented, from the
//! model rendered at the pose tracking will start from, refined against
//! the image by colour.
//!
//! The rule (`propagate_mask`):
//! 1. The predicted silhouette `S` is the render's alpha above
//!    `alpha_threshold` at the predicted pose (what `Tracker::predicted_pose`
//!    returns: the last pose turned by the keyframes' rotation rate).
//! 2. A band of half-width `B = max(min_band_px, band_frac * d)` around its
//!    outline (`d` the diagonal of `S`'s bounding box) is where the
//!    prediction may be wrong: the object moved, or showed a side the model
//!    does not hold yet.
//! 3. Colour models over RGB quantised to `bins` levels a channel: the
//!    object's ([`ColourModel`]) from the first frame's given mask, the one
//!    segmentation that is known right, kept fixed; the background's from
//!    the colours in the ring between `B` and `3 B` outside `S`, this
//!    frame's added to the earlier frames' weighted by
//!    `background_memory` per frame, so that an occluder seen beside the
//!    object once is still known as background when it moves over it.
//!    (Taking the object's colours from the prediction or the render
//!    instead feeds back: Gaussians the mapper inserts on a background
//!    pixel the mask wrongly claimed widen the next prediction, whose
//!    colours then count as the object's; on a 60-frame `ho3d` sequence
//!    the mask grew to 3.5 times the object by frame 31.)
//! 4. Every pixel of `S` dilated by `B` is object where
//!    `L_object(c) p > L_background(c) (1 - p)`, the prior `p` being
//!    `prior_inside` in `S` and `prior_band` outside it; a colour neither
//!    model has seen takes the same floor likelihood in both, so the
//!    prediction decides it (a side of the object the first frame did not
//!    show stays object where the model predicts it). So the mask grows
//!    into newly seen surface of the object's colours, shrinks off
//!    background the prediction overshot, and leaves out an occluder
//!    (a hand) whose colours are the background's.
//! 5. Cleaned: a 3 x 3 majority vote, then only the connected parts that
//!    reach `S`'s core (deeper than `B`) are kept. Optionally
//!    (`min_kept`, off by default), when that keeps less than a share of
//!    `S`'s area, `S` itself is the mask. Off, because it feeds back: on
//!    the meat can's 60-frame `ho3d` sequence a fallback to a silhouette
//!    that had grown over background let the mapper insert Gaussians
//!    there, and the mask grew to 4 times the object (mean IoU 0.57
//!    against 0.75 without); an empty mask instead loses the frame and
//!    hands it to relocalisation.
//!
//! Limits: colours of the object that the first frame does not show are
//! taken for background unless the background lacks them too; the mask reaches at most `B` beyond the prediction, so a pose
//! predicted further off than the band (a fast, unmodelled motion) is not
//! caught up in one frame; an object whose colours are the background's is not separated
//! (the mask falls back towards `S`); a part of the object that the model
//! has never seen and that lies beyond the band is missed until the
//! model grows towards it; a hand of the object's colour is taken for the
//! object. It is a tracker's own segmentation, not a segmenter's:
//! `scripts/` and the README say how to bring masks from one.

use serde::{Deserialize, Serialize};

/// Parameters of [`propagate_mask`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PropagationConfig {
    /// Render alpha above which a pixel is in the predicted silhouette.
    pub alpha_threshold: f32,
    /// Band half-width as a fraction of the silhouette's bounding-box
    /// diagonal.
    pub band_frac: f64,
    /// Smallest band half-width, pixels.
    pub min_band_px: f64,
    /// Quantisation levels per colour channel of the colour models.
    pub bins: usize,
    /// Weight of the earlier frames' background colours, per frame (0:
    /// this frame's ring only).
    pub background_memory: f64,
    /// Prior probability of the object inside the predicted silhouette.
    pub prior_inside: f64,
    /// Prior probability of the object in the band outside it.
    pub prior_band: f64,
    /// Below this share of the predicted silhouette's area, the colour
    /// decision is not trusted and the prediction is the mask (0: never;
    /// see the module's step 5).
    pub min_kept: f64,
}

impl Default for PropagationConfig {
    fn default() -> Self {
        Self {
            alpha_threshold: 0.5,
            band_frac: 0.06,
            min_band_px: 3.0,
            bins: 16,
            background_memory: 0.9,
            prior_inside: 0.8,
            prior_band: 0.3,
            min_kept: 0.0,
        }
    }
}

/// What [`propagate_mask`] found.
#[derive(Clone, Debug, PartialEq)]
pub struct Propagated {
    /// The object mask, row-major.
    pub mask: Vec<bool>,
    /// Pixels of the predicted silhouette.
    pub predicted_pixels: usize,
    /// Band half-width used, pixels.
    pub band_px: f64,
    /// Whether the colours kept under `min_kept` of the prediction, so the
    /// predicted silhouette was used as it is.
    pub fallback: bool,
}

/// A colour histogram over RGB quantised to `bins` levels a channel; the
/// likelihood of a colour is its share of the counts, floored at a
/// twentieth of a uniform cell's (the same floor for every model, so a
/// colour no model has seen favours none).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ColourModel {
    bins: usize,
    counts: Vec<f64>,
    total: f64,
}

impl ColourModel {
    /// An empty model of `bins` levels a channel (clamped to 2..=64).
    pub fn new(bins: usize) -> Self {
        let bins = bins.clamp(2, 64);
        Self {
            bins,
            counts: vec![0.0; bins * bins * bins],
            total: 0.0,
        }
    }

    /// The colours of `rgb` (interleaved, `[0, 1]`) where `mask` is set.
    pub fn from_masked(rgb: &[f32], mask: &[bool], bins: usize) -> Self {
        let mut m = Self::new(bins);
        for (px, _) in rgb.chunks_exact(3).zip(mask).filter(|(_, k)| **k) {
            m.add(px);
        }
        m
    }

    fn cell(&self, c: &[f32]) -> usize {
        let b = self.bins;
        let q = |v: f32| ((v.clamp(0.0, 1.0) * b as f32) as usize).min(b - 1);
        (q(c[0]) * b + q(c[1])) * b + q(c[2])
    }

    /// Counts one colour.
    pub fn add(&mut self, c: &[f32]) {
        let k = self.cell(c);
        self.counts[k] += 1.0;
        self.total += 1.0;
    }

    /// The floored likelihood of colour `c`.
    pub fn likelihood(&self, c: &[f32]) -> f64 {
        let floor = 0.05 / self.counts.len() as f64;
        if self.total <= 0.0 {
            return floor;
        }
        (self.counts[self.cell(c)] / self.total).max(floor)
    }

    /// Colours counted (weighted after [`decay`](Self::decay)).
    pub fn total(&self) -> f64 {
        self.total
    }

    /// Scales every count by `w` (`0 <= w <= 1`): older colours weigh less.
    pub fn decay(&mut self, w: f64) {
        let w = w.clamp(0.0, 1.0);
        self.counts.iter_mut().for_each(|c| *c *= w);
        self.total *= w;
    }

    /// Quantisation levels per channel.
    pub fn bins(&self) -> usize {
        self.bins
    }
}

/// The object mask of an image (`rgb`, interleaved in `[0, 1]`,
/// `width x height`) from the model's alpha rendered at the predicted pose,
/// the object's colours (`object`, from the first frame) and the
/// background's (`background`, the earlier frames', which this frame's ring
/// is added to), by the rule of this module. An empty prediction gives an
/// empty mask (the object is lost) and leaves `background` as it was.
pub fn propagate_mask(
    rgb: &[f32],
    alpha: &[f32],
    width: usize,
    height: usize,
    object: &ColourModel,
    background: &mut ColourModel,
    cfg: &PropagationConfig,
) -> Propagated {
    let n = width * height;
    let predicted: Vec<bool> = alpha.iter().map(|&a| a > cfg.alpha_threshold).collect();
    let count = predicted.iter().filter(|&&p| p).count();
    if count == 0 || rgb.len() != 3 * n || alpha.len() != n {
        return Propagated {
            mask: vec![false; n],
            predicted_pixels: count,
            band_px: 0.0,
            fallback: false,
        };
    }
    let (mut x0, mut y0, mut x1, mut y1) = (width, height, 0, 0);
    for (i, _) in predicted.iter().enumerate().filter(|(_, p)| **p) {
        let (x, y) = (i % width, i / width);
        (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x + 1), y1.max(y + 1));
    }
    let diag = (((x1 - x0).pow(2) + (y1 - y0).pow(2)) as f64).sqrt();
    let band = (cfg.band_frac * diag).max(cfg.min_band_px);
    let (inside, outside) = gsgtrack_splat::loss::edt::inside_outside(&predicted, width, height);
    let b = band as f32;
    if background.bins != object.bins {
        *background = ColourModel::new(object.bins);
    }
    background.decay(cfg.background_memory);
    for i in 0..n {
        if !predicted[i] && outside[i] > b && outside[i] <= 3.0 * b {
            background.add(&rgb[3 * i..3 * i + 3]);
        }
    }
    let decide = object.total() > 0.0 && background.total() > 0.0;
    let raw: Vec<bool> = (0..n)
        .map(|i| {
            let c = &rgb[3 * i..3 * i + 3];
            if !(predicted[i] || outside[i] <= b) {
                false
            } else if decide {
                let p = if predicted[i] {
                    cfg.prior_inside
                } else {
                    cfg.prior_band
                };
                object.likelihood(c) * p > background.likelihood(c) * (1.0 - p)
            } else {
                // Nothing to compare with: the prediction as it is.
                predicted[i]
            }
        })
        .collect();
    let voted = majority3(&raw, width, height);
    let core: Vec<bool> = (0..n).map(|i| predicted[i] && inside[i] > b).collect();
    let core = if core.iter().any(|&c| c) {
        core
    } else {
        predicted.clone()
    };
    let mut mask = keep_reaching(&voted, &core, width, height);
    let kept = mask.iter().filter(|&&m| m).count();
    let fallback = cfg.min_kept > 0.0 && (kept as f64) < cfg.min_kept * count as f64;
    if fallback {
        // The colours reject what the model predicts (a pose far off, a
        // lighting change): the prediction stands in.
        mask = predicted;
    }
    Propagated {
        mask,
        predicted_pixels: count,
        band_px: band,
        fallback,
    }
}

/// A 3 x 3 majority vote (5 of the 9, the border counting as unset).
fn majority3(m: &[bool], width: usize, height: usize) -> Vec<bool> {
    let mut out = vec![false; m.len()];
    for y in 0..height {
        for x in 0..width {
            let mut k = 0;
            for yy in y.saturating_sub(1)..=(y + 1).min(height - 1) {
                for xx in x.saturating_sub(1)..=(x + 1).min(width - 1) {
                    k += usize::from(m[yy * width + xx]);
                }
            }
            out[y * width + x] = k >= 5;
        }
    }
    out
}

/// The set pixels of `m` 4-connected to a set pixel of `m` inside `core`.
fn keep_reaching(m: &[bool], core: &[bool], width: usize, height: usize) -> Vec<bool> {
    let mut out = vec![false; m.len()];
    let mut stack: Vec<usize> = (0..m.len()).filter(|&i| m[i] && core[i]).collect();
    for &i in &stack {
        out[i] = true;
    }
    while let Some(i) = stack.pop() {
        let (x, y) = (i % width, i / width);
        let mut visit = |j: usize| {
            if m[j] && !out[j] {
                out[j] = true;
                stack.push(j);
            }
        };
        if x > 0 {
            visit(i - 1);
        }
        if x + 1 < width {
            visit(i + 1);
        }
        if y > 0 {
            visit(i - width);
        }
        if y + 1 < height {
            visit(i + width);
        }
    }
    out
}

/// Intersection over union of two masks (1 when both are empty).
pub fn mask_iou(a: &[bool], b: &[bool]) -> f64 {
    let (mut i, mut u) = (0usize, 0usize);
    for (&x, &y) in a.iter().zip(b) {
        i += usize::from(x && y);
        u += usize::from(x || y);
    }
    if u == 0 { 1.0 } else { i as f64 / u as f64 }
}
