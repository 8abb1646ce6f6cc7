//! Input frames and their working-size crops.

use gsgtrack_lie::SE3;
use gsgtrack_splat::Camera;
use gsgtrack_structure::Pinhole;
use serde::{Deserialize, Serialize};

use crate::TrackError;
use crate::crop::Crop;

/// One input frame at full resolution.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// Index in the sequence (0-based, consecutive).
    pub index: usize,
    /// Image width.
    pub width: usize,
    /// Image height.
    pub height: usize,
    /// Interleaved RGB in `[0, 1]`.
    pub rgb: Vec<f32>,
    /// Object mask (visible part).
    pub mask: Vec<bool>,
    /// Occluder mask (a hand or tool that may hide the object), when the
    /// sequence has one: where it is set and the object mask is not, the
    /// object may be hidden, so no loss claims it is absent there.
    pub occluder: Option<Vec<bool>>,
    /// Intrinsics, continuous pixel coordinates.
    pub intrinsics: Pinhole,
    /// Depth in metres (0 = none), only used as the scale source of the
    /// first frame when configured so.
    pub depth: Option<Vec<f32>>,
}

impl Frame {
    /// Checks sizes and values.
    pub fn validate(&self) -> Result<(), TrackError> {
        let n = self.width * self.height;
        let bad = |m: String| TrackError::Input(format!("frame {}: {m}", self.index));
        if n == 0 {
            return Err(bad("empty image".into()));
        }
        if self.rgb.len() != 3 * n {
            return Err(bad(format!(
                "RGB has {} values for {}x{} pixels",
                self.rgb.len(),
                self.width,
                self.height
            )));
        }
        let per_pixel = |name: &str, len: Option<usize>| match len {
            Some(l) if l != n => Err(bad(format!(
                "{name} has {l} pixels, the image {}x{}",
                self.width, self.height
            ))),
            _ => Ok(()),
        };
        per_pixel("mask", Some(self.mask.len()))?;
        per_pixel("occluder mask", self.occluder.as_ref().map(Vec::len))?;
        per_pixel("depth", self.depth.as_ref().map(Vec::len))?;
        if !self.rgb.iter().all(|v| v.is_finite()) {
            return Err(bad("RGB holds NaN or infinite values".into()));
        }
        self.intrinsics.validate().map_err(|e| bad(e.to_string()))
    }

    /// Whether the mask is empty (the object is not visible).
    pub fn mask_is_empty(&self) -> bool {
        !self.mask.iter().any(|&m| m)
    }
}

/// The masks of a window around a view's crop (ours): the crop holds the
/// visible mask with a margin, so Gaussians that drift beyond it meet no
/// loss, and where an occluder reaches the crop's border mask-based
/// pruning cannot tell background from occluder beyond it. The window is
/// the crop widened about its centre, sampled at the crop's working size
/// (coarser by the widening factor): enough to classify a Gaussian's
/// centre (`mapping.prune_surround`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Surround {
    /// The window's crop transform.
    pub crop: Crop,
    /// The object mask in it.
    pub mask: Vec<bool>,
    /// The occluder mask in it, when the frame has one.
    pub occluder: Option<Vec<bool>>,
}

impl Surround {
    /// The window `factor` times `crop` (a view of `frame`) about its
    /// centre.
    pub fn of(frame: &Frame, crop: &Crop, factor: f64) -> Self {
        let wide = crop.widened(factor);
        Self {
            mask: wide.resample_nearest(&frame.mask, frame.width, frame.height, false),
            occluder: frame
                .occluder
                .as_ref()
                .map(|o| wide.resample_nearest(o, frame.width, frame.height, false)),
            crop: wide,
        }
    }
}

/// A frame cropped around its mask and scaled to the working size.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct View {
    /// Frame index.
    pub frame: usize,
    /// The crop transform.
    pub crop: Crop,
    /// Intrinsics of the crop.
    pub intrinsics: Pinhole,
    /// RGB of the crop.
    pub rgb: Vec<f32>,
    /// Mask of the crop.
    pub mask: Vec<bool>,
    /// Occluder mask of the crop, when the frame has one.
    pub occluder: Option<Vec<bool>>,
}

impl View {
    /// Crops `frame`; `None` if its mask is empty.
    pub fn of(frame: &Frame, size: [usize; 2], margin: f64) -> Option<Self> {
        let crop = Crop::around_mask(&frame.mask, frame.width, frame.height, size, margin)?;
        Some(Self {
            frame: frame.index,
            intrinsics: crop.intrinsics(&frame.intrinsics),
            rgb: crop.resample_bilinear(&frame.rgb, frame.width, frame.height, 3),
            mask: crop.resample_nearest(&frame.mask, frame.width, frame.height, false),
            occluder: frame
                .occluder
                .as_ref()
                .map(|o| crop.resample_nearest(o, frame.width, frame.height, false)),
            crop,
        })
    }

    /// Working width.
    pub fn width(&self) -> usize {
        self.crop.width
    }

    /// Working height.
    pub fn height(&self) -> usize {
        self.crop.height
    }

    /// Pixels.
    pub fn pixels(&self) -> usize {
        self.crop.width * self.crop.height
    }

    /// The view at half its working size, for coarse-to-fine tracking:
    /// each pixel a 2 x 2 block of this one (colours averaged; the mask set
    /// where at least three of the four are (no background claimed), the occluder where any is; an
    /// odd last row or column dropped), the crop's scale and the
    /// intrinsics halved, so that the same pose projects the object onto
    /// the same place. `None` below 8 x 8 pixels.
    pub fn half(&self) -> Option<Self> {
        let (w, h) = (self.width() / 2, self.height() / 2);
        if w < 4 || h < 4 {
            return None;
        }
        let sw = self.width();
        let block = |x: usize, y: usize| {
            let i = 2 * y * sw + 2 * x;
            [i, i + 1, i + sw, i + sw + 1]
        };
        let mut rgb = Vec::with_capacity(w * h * 3);
        let mut mask = Vec::with_capacity(w * h);
        let mut occluder = self.occluder.as_ref().map(|_| Vec::with_capacity(w * h));
        for y in 0..h {
            for x in 0..w {
                let b = block(x, y);
                for c in 0..3 {
                    rgb.push(b.iter().map(|&i| self.rgb[3 * i + c]).sum::<f32>() * 0.25);
                }
                mask.push(b.iter().filter(|&&i| self.mask[i]).count() >= 3);
                if let (Some(out), Some(o)) = (occluder.as_mut(), self.occluder.as_ref()) {
                    out.push(b.iter().any(|&i| o[i]));
                }
            }
        }
        Some(Self {
            frame: self.frame,
            crop: Crop {
                scale: self.crop.scale * 0.5,
                width: w,
                height: h,
                ..self.crop
            },
            intrinsics: self.intrinsics.scaled(0.5, 0.5),
            rgb,
            mask,
            occluder,
        })
    }

    /// The mask as per-pixel loss weights (1 inside, 0 outside).
    pub fn mask_weights(&self) -> Vec<f32> {
        self.mask
            .iter()
            .map(|&m| if m { 1.0 } else { 0.0 })
            .collect()
    }

    /// The renderer's camera for this crop at `cam_from_obj`.
    pub fn camera(&self, cam_from_obj: &SE3<f64>) -> Result<Camera, TrackError> {
        Ok(Camera::new(
            self.intrinsics.to_f32(),
            self.width(),
            self.height(),
            cam_from_obj.cast(),
        )?)
    }

    /// Grey level (mean of the channels) of each pixel.
    pub fn grey(&self) -> Vec<f32> {
        self.rgb
            .chunks_exact(3)
            .map(|c| (c[0] + c[1] + c[2]) / 3.0)
            .collect()
    }
}
