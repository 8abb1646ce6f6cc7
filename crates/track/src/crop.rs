//! Cropping a frame around its mask and scaling it to the working size
//! (step 1).
//!
//! The rule (also what `scripts/dust3r_pairs.py` implements, so that
//! offline pair predictions match the tracker's crops): take the mask's
//! bounding box in continuous pixel coordinates (pixel `i` spans
//! `[i, i + 1)`), grow each side by `margin` times its larger side, widen
//! the shorter side to the working aspect ratio `W / H` about the same
//! centre; the crop maps `x -> (x - x0) * s` with `s = W / crop_width`.
//! Crop pixel `(i, j)` (centre `(i + 0.5, j + 0.5)`) samples the original
//! image at `x0 + (i + 0.5) / s`. Intrinsics map as `K' = M K`:
//! `fx' = s fx`, `cx' = s (cx - x0)`.

use gsgtrack_structure::Pinhole;
use serde::{Deserialize, Serialize};

/// A crop-and-scale transform.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Crop {
    /// Left edge in original continuous coordinates.
    pub x0: f64,
    /// Top edge in original continuous coordinates.
    pub y0: f64,
    /// Crop pixels per original pixel.
    pub scale: f64,
    /// Working width.
    pub width: usize,
    /// Working height.
    pub height: usize,
}

impl Crop {
    /// The crop of `mask` (`w x h`, row-major) for working size `size`;
    /// `None` if the mask is empty.
    pub fn around_mask(
        mask: &[bool],
        w: usize,
        h: usize,
        size: [usize; 2],
        margin: f64,
    ) -> Option<Self> {
        let (mut x_lo, mut x_hi, mut y_lo, mut y_hi) = (usize::MAX, 0, usize::MAX, 0);
        for (i, _) in mask.iter().enumerate().filter(|(_, m)| **m) {
            let (x, y) = (i % w, i / w);
            x_lo = x_lo.min(x);
            x_hi = x_hi.max(x + 1);
            y_lo = y_lo.min(y);
            y_hi = y_hi.max(y + 1);
        }
        if x_lo == usize::MAX || h == 0 {
            return None;
        }
        let (bw, bh) = ((x_hi - x_lo) as f64, (y_hi - y_lo) as f64);
        let grow = margin * bw.max(bh);
        let (mut cw, mut ch) = (bw + 2.0 * grow, bh + 2.0 * grow);
        let aspect = size[0] as f64 / size[1] as f64;
        if cw / ch < aspect {
            cw = ch * aspect;
        } else {
            ch = cw / aspect;
        }
        let (cx, cy) = (0.5 * (x_lo + x_hi) as f64, 0.5 * (y_lo + y_hi) as f64);
        Some(Self {
            x0: cx - 0.5 * cw,
            y0: cy - 0.5 * ch,
            scale: size[0] as f64 / cw,
            width: size[0],
            height: size[1],
        })
    }

    /// The crop `factor` times as wide and as high about the same centre,
    /// at the same working size (its scale divided by `factor`).
    pub fn widened(&self, factor: f64) -> Self {
        let (w, h) = (
            self.width as f64 / self.scale,
            self.height as f64 / self.scale,
        );
        let (cx, cy) = (self.x0 + 0.5 * w, self.y0 + 0.5 * h);
        Self {
            x0: cx - 0.5 * factor * w,
            y0: cy - 0.5 * factor * h,
            scale: self.scale / factor,
            ..*self
        }
    }

    /// The pixel of this crop at `other`'s crop coordinates `(u, v)`
    /// (continuous, pixel centres at +0.5), if inside.
    pub fn pixel_from(&self, other: &Crop, u: f64, v: f64) -> Option<usize> {
        let (x, y) = (other.x0 + u / other.scale, other.y0 + v / other.scale);
        let (px, py) = (
            ((x - self.x0) * self.scale).floor(),
            ((y - self.y0) * self.scale).floor(),
        );
        (px >= 0.0 && py >= 0.0 && px < self.width as f64 && py < self.height as f64)
            .then(|| py as usize * self.width + px as usize)
    }

    /// The crop's intrinsics.
    pub fn intrinsics(&self, k: &Pinhole) -> Pinhole {
        Pinhole::new(
            k.fx * self.scale,
            k.fy * self.scale,
            (k.cx - self.x0) * self.scale,
            (k.cy - self.y0) * self.scale,
        )
    }

    /// Original continuous coordinates of crop pixel `i`'s centre.
    pub fn source(&self, i: usize) -> (f64, f64) {
        let (cx, cy) = ((i % self.width) as f64 + 0.5, (i / self.width) as f64 + 0.5);
        (self.x0 + cx / self.scale, self.y0 + cy / self.scale)
    }

    /// Bilinear resample of an interleaved image with `channels` channels
    /// (`w x h`); outside the image reads 0.
    pub fn resample_bilinear(&self, img: &[f32], w: usize, h: usize, channels: usize) -> Vec<f32> {
        let mut out = vec![0.0f32; self.width * self.height * channels];
        let at = |x: isize, y: isize, c: usize| -> f32 {
            if x < 0 || y < 0 || x as usize >= w || y as usize >= h {
                0.0
            } else {
                img[(y as usize * w + x as usize) * channels + c]
            }
        };
        for i in 0..self.width * self.height {
            let (sx, sy) = self.source(i);
            // Pixel centres sit at +0.5.
            let (fx, fy) = (sx - 0.5, sy - 0.5);
            let (x, y) = (fx.floor(), fy.floor());
            let (ax, ay) = ((fx - x) as f32, (fy - y) as f32);
            let (x, y) = (x as isize, y as isize);
            for c in 0..channels {
                let top = at(x, y, c) * (1.0 - ax) + at(x + 1, y, c) * ax;
                let bottom = at(x, y + 1, c) * (1.0 - ax) + at(x + 1, y + 1, c) * ax;
                out[i * channels + c] = top * (1.0 - ay) + bottom * ay;
            }
        }
        out
    }

    /// Nearest-neighbour resample (masks, depth); outside reads `fill`.
    pub fn resample_nearest<T: Copy>(&self, img: &[T], w: usize, h: usize, fill: T) -> Vec<T> {
        (0..self.width * self.height)
            .map(|i| {
                let (sx, sy) = self.source(i);
                let (x, y) = (sx.floor(), sy.floor());
                if x < 0.0 || y < 0.0 || x as usize >= w || y as usize >= h {
                    fill
                } else {
                    img[y as usize * w + x as usize]
                }
            })
            .collect()
    }
}

/// Cropping (step 1).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CropConfig {
    /// Working size `[width, height]` every crop is scaled to (ours: the
    /// paper crops to DUSt3R's 512 x 384; a CPU needs fewer pixels).
    pub size: [usize; 2],
    /// Margin around the mask's bounding box, as a fraction of its larger
    /// side (ours).
    pub margin: f64,
}

impl Default for CropConfig {
    fn default() -> Self {
        Self {
            size: [128, 128],
            margin: 0.15,
        }
    }
}
