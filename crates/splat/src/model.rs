//! The Gaussian model: parameters in the forms an optimiser wants.

use crate::SplatError;

/// Spherical-harmonics coefficients per colour channel for degree `d`:
/// `(d + 1)^2`.
pub fn sh_coeffs(degree: usize) -> usize {
    (degree + 1) * (degree + 1)
}

/// A set of 3D Gaussians.
///
/// Parameters are stored as an optimiser updates them: rotations as
/// (unnormalised) quaternions `[w, x, y, z]`, normalised inside the
/// renderer; scales as logarithms; opacities as logits. Colour is the RGB
/// value seen head-on (the degree-0 term, clamped at 0), plus optional
/// higher spherical-harmonics bands up to degree 3 (`sh_rest`, band-major
/// then channel: `[N][(d+1)^2 - 1][3]`); its PLY form is
/// `f_dc = (rgb - 0.5) / C0` as in 3DGS.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GaussianModel {
    /// Centres in the world (object) frame.
    pub means: Vec<[f32; 3]>,
    /// Rotations, quaternions `[w, x, y, z]` (any norm but zero).
    pub rotations: Vec<[f32; 4]>,
    /// Natural logarithms of the three axis scales.
    pub log_scales: Vec<[f32; 3]>,
    /// Opacity logits: `opacity = 1 / (1 + exp(-logit))`.
    pub opacity_logits: Vec<f32>,
    /// Head-on RGB colour (degree-0 term).
    pub colors: Vec<[f32; 3]>,
    /// Spherical-harmonics degree of the view-dependent part (0 to 3).
    pub sh_degree: usize,
    /// Higher SH coefficients, `N * ((sh_degree + 1)^2 - 1) * 3` values.
    pub sh_rest: Vec<f32>,
}

/// Per-Gaussian blocks of `old` values re-laid as blocks of `new`: the
/// first `min(old, new)` values of each kept, the rest zero.
pub(crate) fn relayout(values: &[f32], n: usize, old: usize, new: usize) -> Vec<f32> {
    let mut out = vec![0.0; n * new];
    if old > 0 && new > 0 {
        let k = old.min(new);
        for (dst, src) in out.chunks_exact_mut(new).zip(values.chunks_exact(old)) {
            dst[..k].copy_from_slice(&src[..k]);
        }
    }
    out
}

/// `1 / (1 + exp(-x))`.
#[inline]
pub fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// `ln(p / (1 - p))`, the inverse of [`sigmoid`].
#[inline]
pub fn logit(p: f32) -> f32 {
    (p / (1.0 - p)).ln()
}

impl GaussianModel {
    /// An empty model with the given SH degree (0 to 3).
    pub fn new(sh_degree: usize) -> Result<Self, SplatError> {
        if sh_degree > 3 {
            return Err(SplatError::Model(format!(
                "SH degree {sh_degree} is above 3"
            )));
        }
        Ok(Self {
            sh_degree,
            ..Default::default()
        })
    }

    /// Number of Gaussians.
    pub fn len(&self) -> usize {
        self.means.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.means.is_empty()
    }

    /// Higher SH coefficients per Gaussian (all channels).
    pub fn sh_rest_len(&self) -> usize {
        (sh_coeffs(self.sh_degree) - 1) * 3
    }

    /// Adds a Gaussian from its natural parameters: linear scales and an
    /// opacity in `(0, 1)`; higher SH bands start at zero.
    pub fn push(
        &mut self,
        mean: [f32; 3],
        rotation_wxyz: [f32; 4],
        scale: [f32; 3],
        opacity: f32,
        color: [f32; 3],
    ) {
        self.means.push(mean);
        self.rotations.push(rotation_wxyz);
        self.log_scales.push(scale.map(f32::ln));
        self.opacity_logits
            .push(logit(opacity.clamp(1e-6, 1.0 - 1e-6)));
        self.colors.push(color);
        let k = self.sh_rest_len();
        self.sh_rest.extend(std::iter::repeat_n(0.0, k));
    }

    /// Linear scales of Gaussian `i`.
    pub fn scale(&self, i: usize) -> [f32; 3] {
        self.log_scales[i].map(f32::exp)
    }

    /// Opacity of Gaussian `i`.
    pub fn opacity(&self, i: usize) -> f32 {
        sigmoid(self.opacity_logits[i])
    }

    /// Checks that every array has the model's length and every number is
    /// finite, and that no quaternion is zero.
    pub fn validate(&self) -> Result<(), SplatError> {
        let n = self.len();
        let lens = [
            ("rotations", self.rotations.len()),
            ("log_scales", self.log_scales.len()),
            ("opacity_logits", self.opacity_logits.len()),
            ("colors", self.colors.len()),
            ("sh_rest", self.sh_rest.len() / self.sh_rest_len().max(1)),
        ];
        for (name, l) in lens {
            if l != n && !(name == "sh_rest" && self.sh_degree == 0) {
                return Err(SplatError::Model(format!(
                    "{name} has {l} entries, means {n}"
                )));
            }
        }
        if self.sh_degree > 3 {
            return Err(SplatError::Model(format!(
                "SH degree {} is above 3",
                self.sh_degree
            )));
        }
        if self.sh_rest.len() != n * self.sh_rest_len() {
            return Err(SplatError::Model(format!(
                "sh_rest has {} values, expected {} for degree {}",
                self.sh_rest.len(),
                n * self.sh_rest_len(),
                self.sh_degree
            )));
        }
        let finite = all_finite(self.means.as_flattened())
            && all_finite(self.rotations.as_flattened())
            && all_finite(self.log_scales.as_flattened())
            && all_finite(&self.opacity_logits)
            && all_finite(self.colors.as_flattened())
            && all_finite(&self.sh_rest);
        if !finite {
            return Err(SplatError::Model("a parameter is NaN or infinite".into()));
        }
        if let Some(i) = self
            .rotations
            .iter()
            .position(|q| q.iter().map(|v| v * v).sum::<f32>() == 0.0)
        {
            return Err(SplatError::Model(format!(
                "Gaussian {i} has a zero quaternion"
            )));
        }
        Ok(())
    }

    /// Changes the SH degree to `degree` (0 to 3). The coefficients are
    /// band-major, so raising the degree appends zero coefficients of the
    /// new bands to each Gaussian (the colours do not change) and lowering
    /// it drops the highest bands.
    pub fn set_sh_degree(&mut self, degree: usize) -> Result<(), SplatError> {
        if degree > 3 {
            return Err(SplatError::Model(format!("SH degree {degree} is above 3")));
        }
        let (old, new) = (self.sh_rest_len(), (sh_coeffs(degree) - 1) * 3);
        self.sh_rest = relayout(&self.sh_rest, self.len(), old, new);
        self.sh_degree = degree;
        Ok(())
    }

    /// Keeps the Gaussians for which `keep[i]` is true.
    pub fn retain(&mut self, keep: &[bool]) {
        let k = self.sh_rest_len();
        let mut it = keep.iter();
        self.means.retain(|_| *it.next().unwrap_or(&false));
        let mut it = keep.iter();
        self.rotations.retain(|_| *it.next().unwrap_or(&false));
        let mut it = keep.iter();
        self.log_scales.retain(|_| *it.next().unwrap_or(&false));
        let mut it = keep.iter();
        self.opacity_logits.retain(|_| *it.next().unwrap_or(&false));
        let mut it = keep.iter();
        self.colors.retain(|_| *it.next().unwrap_or(&false));
        if k > 0 {
            let rest: Vec<f32> = self
                .sh_rest
                .chunks_exact(k)
                .zip(keep)
                .filter(|(_, kp)| **kp)
                .flat_map(|(c, _)| c.iter().copied())
                .collect();
            self.sh_rest = rest;
        }
    }
}

/// Whether every value is finite, without a branch per value (the check
/// runs on every render): `v * 0` is 0 for a finite `v` and NaN otherwise,
/// summed lane by lane.
fn all_finite(x: &[f32]) -> bool {
    let mut acc = [0.0f32; 8];
    let mut chunks = x.chunks_exact(8);
    for c in &mut chunks {
        for (a, v) in acc.iter_mut().zip(c) {
            *a += v * 0.0;
        }
    }
    acc.iter().all(|a| *a == 0.0) && chunks.remainder().iter().all(|v| v.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validate_finds_a_non_finite_value_anywhere() {
        let mut m = GaussianModel::new(3).expect("degree 3");
        for i in 0..5 {
            m.push(
                [i as f32, 0.0, 1.0],
                [1.0, 0.0, 0.0, 0.0],
                [0.01; 3],
                0.5,
                [0.2; 3],
            );
        }
        assert!(m.validate().is_ok());
        // 5 x 45 SH values: index 3 lies in a chunk of eight, 224 in the
        // remainder; of the 15 mean coordinates, 3 in the chunk, 14 in the
        // remainder.
        for (k, bad) in [
            (3, f32::NAN),
            (224, f32::INFINITY),
            (100, f32::NEG_INFINITY),
        ] {
            let mut b = m.clone();
            b.sh_rest[k] = bad;
            let e = b.validate().expect_err("non-finite SH value accepted");
            assert!(e.to_string().contains("NaN or infinite"), "{e}");
        }
        for k in [3, 14] {
            let mut b = m.clone();
            b.means.as_flattened_mut()[k] = f32::NAN;
            assert!(b.validate().is_err(), "NaN mean {k} accepted");
        }
        let mut b = m.clone();
        b.opacity_logits[4] = f32::INFINITY;
        assert!(b.validate().is_err());
    }
}
