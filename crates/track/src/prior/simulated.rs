//! A simulated pair prior for synthetic sequences, made from their ground
//! truth with DUSt3R-like errors (`docs/ARCHITECTURE.md`, "Pair priors", reference
//! profile).

use std::collections::BTreeMap;

use gsgtrack_lie::rng::Rng;
use gsgtrack_lie::{Action, LieGroup, SE3, SO3};
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

pub use gsgtrack_prune::PairKind;

use super::{PairPrediction, PairPrior};
use crate::TrackError;
use crate::frame::View;

/// The simulated prior's error model. [`SimulatedProfile::reference`] is the
/// reference profile of `docs/ARCHITECTURE.md` (benchmark figures use it);
/// [`SimulatedProfile::perfect`] is an error-free prior for tests of the
/// pipeline's mechanics.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimulatedProfile {
    /// The named profile these values start from (`reference`, `dust3r`,
    /// `hard` or `perfect`, see [`SimulatedProfile::named`]). In a
    /// configuration, `prior.simulated.profile = "dust3r"` takes every
    /// value from that profile except the ones given beside it; a
    /// configuration is written back as the name and the values that
    /// differ from it.
    pub profile: String,
    /// Global scale per pair, log-uniform in `[lo, hi]`.
    pub scale_range: [f64; 2],
    /// Relative-rotation noise (1 sigma): this many degrees...
    pub rotation_noise_deg: f64,
    /// ...plus this fraction of the pair's rotation angle. Applied about
    /// the object's centre, where a network that matches the overlapping
    /// content makes its error.
    pub rotation_noise_fraction: f64,
    /// Relative-translation noise, fraction of the object distance.
    pub translation_noise_fraction: f64,
    /// Smooth multiplicative depth error (1 sigma).
    pub depth_field_sigma: f64,
    /// Its correlation length: the original frame is split into this many
    /// cells per side (8: 1/8 of the image; a crop covers fewer cells).
    pub depth_field_cells: usize,
    /// White multiplicative depth noise (1 sigma).
    pub depth_white_sigma: f64,
    /// Width of the mask-boundary band with flying pixels, crop pixels.
    pub boundary_band_px: f64,
    /// Grey-level gradient (per pixel) below which a pixel is low-texture.
    pub low_texture_gradient: f64,
    /// Depth-noise factor on low-texture pixels.
    pub low_texture_noise_factor: f64,
    /// Typical confidence of a good object pixel (`1 + exp(c)`).
    pub confidence_good: f64,
    /// Fraction of pairs with garbage geometry for `v` (a random smooth
    /// surface) at moderate confidence.
    pub garbage_rate: f64,
    /// Fraction of pairs whose `v` points are turned 180 degrees about the
    /// object's main axis, at high confidence.
    pub flip_rate: f64,
    /// Background points sit at this multiple of the object's median depth.
    pub background_depth_factor: f64,
    /// Per-pair error of the focal length the network implicitly assumes
    /// (1 sigma, fraction; the same for both views of a pair): the points
    /// are the true geometry seen through the wrong focal length, so PnP
    /// and Procrustes on them are biased as on a real network's pointmaps.
    pub focal_error_sigma: f64,
    /// Smooth lateral 3D warp of the points (1 sigma, fraction of the
    /// depth, correlation as `depth_field_cells`): with the depth field, a
    /// smooth 3D deformation rather than an error along the rays.
    pub warp_sigma: f64,
    /// The second view's depth field, white noise and warp grow by this
    /// fraction per 10 degrees of rotation between the views (a network
    /// matches wider baselines worse).
    pub baseline_growth_per_10deg: f64,
    /// Garbage pairs as a network fails: `v`'s true geometry placed by a
    /// wrong relative pose (30-150 degrees off, about the object) and
    /// `u`'s depth bent by a coarse 10% field, at normal confidence. Off:
    /// `v`'s points a random smooth surface at moderate confidence.
    pub garbage_wrong_pose: bool,
    /// Weight of the true local error in the confidence (1: the confidence
    /// follows the error, as in the reference profile; below 1 it is mixed
    /// with an independent smooth field of the same size, so confidence and
    /// error are only partly correlated, as a network's are: at 0.3 (the
    /// `dust3r` profile) the rank correlation of confidence and absolute
    /// depth error is about -0.55 on the test sequence, at 1 about -0.77).
    pub confidence_error_coupling: f64,
}

impl SimulatedProfile {
    /// The reference profile of `docs/ARCHITECTURE.md`, modelled on DUSt3R's reported
    /// behaviour.
    pub fn reference() -> Self {
        Self {
            profile: "reference".into(),
            scale_range: [0.5, 2.0],
            rotation_noise_deg: 2.0,
            rotation_noise_fraction: 0.05,
            translation_noise_fraction: 0.03,
            depth_field_sigma: 0.04,
            depth_field_cells: 8,
            depth_white_sigma: 0.01,
            boundary_band_px: 3.0,
            low_texture_gradient: 0.01,
            low_texture_noise_factor: 3.0,
            confidence_good: 10.0,
            garbage_rate: 0.10,
            flip_rate: 0.05,
            background_depth_factor: 1.6,
            focal_error_sigma: 0.0,
            warp_sigma: 0.0,
            baseline_growth_per_10deg: 0.0,
            garbage_wrong_pose: false,
            confidence_error_coupling: 1.0,
        }
    }

    /// A pointmap error structure like a real network's (the default for
    /// new benchmarks; README "Pair priors"): a per-pair focal error, a
    /// smooth 3D warp that grows with the baseline, confidence only partly
    /// tied to the error, garbage pairs with a wrong relative pose on both
    /// sides at normal confidence, and a small rigid error on top. Its
    /// relative poses are calibrated with `gsgtrack bench prior` against
    /// DUSt3R's published accuracy on CO3Dv2 (RRA@15 96.2, RTA@15 86.8,
    /// mAA@30 76.7; this profile 96.7, 88.2, 76.2 on the tracker's pairs of
    /// the four 100-frame benchmark sequences). A real network's failure
    /// rate is about DUSt3R's RRA@15 miss rate: 2% garbage, 1.5% flips.
    pub fn dust3r() -> Self {
        Self {
            profile: "dust3r".into(),
            rotation_noise_deg: 0.5,
            rotation_noise_fraction: 0.02,
            translation_noise_fraction: 0.005,
            depth_field_sigma: 0.03,
            focal_error_sigma: 0.01,
            warp_sigma: 0.002,
            baseline_growth_per_10deg: 0.15,
            garbage_rate: 0.02,
            flip_rate: 0.015,
            garbage_wrong_pose: true,
            confidence_error_coupling: 0.3,
            ..Self::reference()
        }
    }

    /// [`SimulatedProfile::dust3r`] with twice its failure rates and noise.
    pub fn hard() -> Self {
        let d = Self::dust3r();
        Self {
            profile: "hard".into(),
            rotation_noise_deg: 2.0 * d.rotation_noise_deg,
            rotation_noise_fraction: 2.0 * d.rotation_noise_fraction,
            translation_noise_fraction: 2.0 * d.translation_noise_fraction,
            depth_field_sigma: 2.0 * d.depth_field_sigma,
            depth_white_sigma: 2.0 * d.depth_white_sigma,
            focal_error_sigma: 2.0 * d.focal_error_sigma,
            warp_sigma: 2.0 * d.warp_sigma,
            garbage_rate: 2.0 * d.garbage_rate,
            flip_rate: 2.0 * d.flip_rate,
            ..d
        }
    }

    /// The profile called `name`: `reference`, `dust3r`, `hard` or
    /// `perfect`.
    pub fn named(name: &str) -> Option<Self> {
        match name {
            "reference" => Some(Self::reference()),
            "dust3r" => Some(Self::dust3r()),
            "hard" => Some(Self::hard()),
            "perfect" => Some(Self::perfect()),
            _ => None,
        }
    }

    /// The names [`SimulatedProfile::named`] knows.
    pub const NAMES: [&'static str; 4] = ["reference", "dust3r", "hard", "perfect"];

    /// No errors and no failures (scale still random): for tests of the
    /// pipeline's mechanics, never for headline figures.
    pub fn perfect() -> Self {
        Self {
            rotation_noise_deg: 0.0,
            rotation_noise_fraction: 0.0,
            translation_noise_fraction: 0.0,
            depth_field_sigma: 0.0,
            depth_white_sigma: 0.0,
            boundary_band_px: 0.0,
            low_texture_noise_factor: 1.0,
            garbage_rate: 0.0,
            flip_rate: 0.0,
            profile: "perfect".into(),
            ..Self::reference()
        }
    }

    /// Checks the numbers, naming the first bad field.
    pub fn validate(&self) -> Result<(), String> {
        let [lo, hi] = self.scale_range;
        if !(lo > 0.0 && hi >= lo && hi.is_finite()) {
            return Err(format!(
                "scale_range must satisfy 0 < lo <= hi, got {:?}",
                self.scale_range
            ));
        }
        for (name, v) in [
            ("rotation_noise_deg", self.rotation_noise_deg),
            ("rotation_noise_fraction", self.rotation_noise_fraction),
            (
                "translation_noise_fraction",
                self.translation_noise_fraction,
            ),
            ("depth_field_sigma", self.depth_field_sigma),
            ("depth_white_sigma", self.depth_white_sigma),
            ("boundary_band_px", self.boundary_band_px),
            ("low_texture_gradient", self.low_texture_gradient),
            ("focal_error_sigma", self.focal_error_sigma),
            ("warp_sigma", self.warp_sigma),
            ("baseline_growth_per_10deg", self.baseline_growth_per_10deg),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(format!("{name} must be >= 0, got {v}"));
            }
        }
        if !(self.low_texture_noise_factor >= 1.0)
            || !(self.confidence_good > 1.0)
            || !(self.background_depth_factor > 1.0)
        {
            return Err("low_texture_noise_factor must be >= 1, confidence_good and background_depth_factor > 1".into());
        }
        if Self::named(&self.profile).is_none() {
            return Err(format!(
                "profile must be one of {}, got '{}'",
                Self::NAMES.join(", "),
                self.profile
            ));
        }
        if !(0.0..=1.0).contains(&self.confidence_error_coupling) {
            return Err(format!(
                "confidence_error_coupling must lie in [0, 1], got {}",
                self.confidence_error_coupling
            ));
        }
        if !(self.focal_error_sigma < 0.5) {
            return Err(format!(
                "focal_error_sigma must be below 0.5, got {}",
                self.focal_error_sigma
            ));
        }
        if self.depth_field_cells == 0 {
            return Err("depth_field_cells must be positive".into());
        }
        if !(self.garbage_rate >= 0.0
            && self.flip_rate >= 0.0
            && self.garbage_rate + self.flip_rate <= 1.0)
        {
            return Err(format!(
                "garbage_rate + flip_rate must lie in [0, 1], got {} + {}",
                self.garbage_rate, self.flip_rate
            ));
        }
        Ok(())
    }
}

/// `prior.simulated` as a configuration holds it: the profile's name and
/// the values that differ from that profile (see
/// [`SimulatedProfile::profile`]). Used as `#[serde(with = ...)]`.
pub mod profile_serde {
    use super::SimulatedProfile;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    /// The name and the values that differ from the named profile.
    pub fn serialize<S: Serializer>(p: &SimulatedProfile, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::Error;
        let base = SimulatedProfile::named(&p.profile).unwrap_or_default();
        let full = toml::Table::try_from(p).map_err(S::Error::custom)?;
        let base = toml::Table::try_from(&base).map_err(S::Error::custom)?;
        let diff: toml::Table = full
            .into_iter()
            .filter(|(k, v)| k == "profile" || base.get(k) != Some(v))
            .collect();
        diff.serialize(s)
    }

    /// The named profile (`reference` without a name) with the given
    /// values over it; unknown keys are refused by name.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<SimulatedProfile, D::Error> {
        use serde::de::Error;
        let given = toml::Table::deserialize(d)?;
        SimulatedProfile::from_table(given).map_err(D::Error::custom)
    }
}

impl SimulatedProfile {
    /// The profile `table` names (its `profile` key; `reference` without
    /// one) with the table's other values over it.
    pub fn from_table(given: toml::Table) -> Result<Self, String> {
        let name = match given.get("profile") {
            None => "reference".to_string(),
            Some(toml::Value::String(s)) => s.clone(),
            Some(v) => return Err(format!("`profile` must be a string, got {v}")),
        };
        let base = Self::named(&name).ok_or_else(|| {
            format!(
                "`profile` must be one of {}, got '{name}'",
                Self::NAMES.join(", ")
            )
        })?;
        let mut full = toml::Table::try_from(&base).map_err(|e| e.to_string())?;
        full.extend(given);
        toml::Value::Table(full)
            .try_into()
            .map_err(|e: toml::de::Error| e.to_string().trim().to_string())
    }
}

impl Default for SimulatedProfile {
    fn default() -> Self {
        Self::reference()
    }
}

/// One ground-truth frame.
#[derive(Clone, Debug)]
pub struct GroundTruthFrame {
    /// True pose.
    pub cam_from_obj: SE3<f64>,
    /// True depth of the object (metres, 0 = none), full resolution.
    pub depth: Vec<f32>,
    /// Width.
    pub width: usize,
    /// Height.
    pub height: usize,
}

/// Where the simulated prior reads the ground truth (the CLI reads the
/// sequence folder; tests may hold frames in memory).
pub type GroundTruthSource = Box<dyn FnMut(usize) -> Result<GroundTruthFrame, TrackError> + Send>;

/// The simulated prior (see the module doc and [`SimulatedProfile`]).
pub struct SimulatedPrior {
    source: GroundTruthSource,
    profile: SimulatedProfile,
    seed: u64,
    cache: BTreeMap<usize, GroundTruthFrame>,
    /// Pairs predicted so far and what was injected, for reports.
    pub log: Vec<(usize, usize, PairKind)>,
}

fn mix(seed: u64, u: usize, v: usize) -> u64 {
    let mut r = Rng::new(
        seed ^ (u as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
            ^ (v as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F),
    );
    r.next_u64()
}

fn randn3(rng: &mut Rng) -> Vector3<f64> {
    Vector3::new(rng.normal(), rng.normal(), rng.normal())
}

/// A smooth random field of standard deviation `sigma` over a `w x h`
/// image: normal values on a `(cells + 1)^2` grid, bilinearly interpolated
/// and rescaled to the wanted deviation.
fn smooth_field(rng: &mut Rng, w: usize, h: usize, cells: usize, sigma: f64) -> Vec<f64> {
    let g = cells + 1;
    let grid: Vec<f64> = (0..g * g).map(|_| rng.normal()).collect();
    let mut f: Vec<f64> = (0..w * h)
        .map(|i| {
            let (x, y) = (
                ((i % w) as f64 + 0.5) / w as f64 * cells as f64,
                ((i / w) as f64 + 0.5) / h as f64 * cells as f64,
            );
            let (x0, y0) = (
                (x.floor() as usize).min(cells - 1),
                (y.floor() as usize).min(cells - 1),
            );
            let (ax, ay) = (x - x0 as f64, y - y0 as f64);
            let at = |cx: usize, cy: usize| grid[cy * g + cx];
            (at(x0, y0) * (1.0 - ax) + at(x0 + 1, y0) * ax) * (1.0 - ay)
                + (at(x0, y0 + 1) * (1.0 - ax) + at(x0 + 1, y0 + 1) * ax) * ay
        })
        .collect();
    let n = f.len().max(1) as f64;
    let mean = f.iter().sum::<f64>() / n;
    let sd = (f.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n)
        .sqrt()
        .max(1e-12);
    for v in &mut f {
        *v = (*v - mean) / sd * sigma;
    }
    f
}

/// Distance (crop pixels, 4-neighbour steps) from each mask pixel to the
/// nearest non-mask pixel, capped at `cap`.
fn boundary_distance(mask: &[bool], w: usize, h: usize, cap: usize) -> Vec<usize> {
    let mut d: Vec<usize> = mask.iter().map(|&m| if m { cap } else { 0 }).collect();
    for _ in 0..cap {
        let prev = d.clone();
        for i in 0..w * h {
            if prev[i] == 0 {
                continue;
            }
            let (x, y) = (i % w, i / w);
            let mut m = prev[i];
            if x == 0 || y == 0 || x + 1 == w || y + 1 == h {
                m = m.min(1);
            }
            for j in [i.wrapping_sub(1), i + 1, i.wrapping_sub(w), i + w] {
                if j < w * h && (j % w).abs_diff(x) <= 1 {
                    m = m.min(prev[j] + 1);
                }
            }
            d[i] = m;
        }
    }
    d
}

impl SimulatedPrior {
    /// A prior reading ground truth from `source`; `seed` makes every pair's
    /// draw reproducible (it depends only on the seed and the frame pair).
    pub fn new(
        source: GroundTruthSource,
        profile: SimulatedProfile,
        seed: u64,
    ) -> Result<Self, TrackError> {
        profile
            .validate()
            .map_err(|m| TrackError::Config(format!("prior.simulated.{m}")))?;
        Ok(Self {
            source,
            profile,
            seed,
            cache: BTreeMap::new(),
            log: Vec::new(),
        })
    }

    fn truth(&mut self, frame: usize) -> Result<GroundTruthFrame, TrackError> {
        if let Some(f) = self.cache.get(&frame) {
            return Ok(f.clone());
        }
        let f = (self.source)(frame)?;
        if f.depth.len() != f.width * f.height {
            return Err(TrackError::Prior(format!(
                "ground truth of frame {frame}: depth has {} pixels for {}x{}",
                f.depth.len(),
                f.width,
                f.height
            )));
        }
        if self.cache.len() >= 16
            && let Some(&k) = self.cache.keys().next()
        {
            self.cache.remove(&k);
        }
        self.cache.insert(frame, f.clone());
        Ok(f)
    }
}

/// Per-pixel true depth (crop pixels) of a view.
fn view_depth(view: &View, gt: &GroundTruthFrame) -> Vec<f64> {
    view.crop
        .resample_nearest(&gt.depth, gt.width, gt.height, 0.0)
        .iter()
        .map(|&d| f64::from(d))
        .collect()
}

impl PairPrior for SimulatedPrior {
    fn name(&self) -> String {
        "simulated".into()
    }

    fn injected(&self, u: usize, v: usize) -> Option<PairKind> {
        self.log
            .iter()
            .rev()
            .find(|(a, b, _)| (*a, *b) == (u, v))
            .map(|t| t.2)
    }

    fn infer(&mut self, u: &View, v: &View) -> Result<PairPrediction, TrackError> {
        let p = self.profile.clone();
        let (gu, gv) = (self.truth(u.frame)?, self.truth(v.frame)?);
        let mut rng = Rng::new(mix(self.seed, u.frame, v.frame));
        let scale = (p.scale_range[0].ln()
            + rng.uniform() * (p.scale_range[1].ln() - p.scale_range[0].ln()))
        .exp();
        let kind = if u.frame == v.frame {
            PairKind::Good
        } else {
            let r = rng.uniform();
            if r < p.garbage_rate {
                PairKind::Garbage
            } else if r < p.garbage_rate + p.flip_rate {
                PairKind::Flip
            } else {
                PairKind::Good
            }
        };
        let (du, dv) = (view_depth(u, &gu), view_depth(v, &gv));
        // The object's centre and main axis (object frame), from v's points.
        let obj_pts: Vec<Vector3<f64>> = (0..v.pixels())
            .filter(|&i| v.mask[i] && dv[i] > 0.0)
            .map(|i| {
                let (x, y) = ((i % v.width()) as f64 + 0.5, (i / v.width()) as f64 + 0.5);
                gv.cam_from_obj
                    .inverse()
                    .act(&v.intrinsics.unproject(x, y, dv[i]))
            })
            .collect();
        let centre =
            obj_pts.iter().fold(Vector3::zeros(), |a, p| a + p) / obj_pts.len().max(1) as f64;
        let mut cov = Matrix3::zeros();
        for q in &obj_pts {
            cov += (q - centre) * (q - centre).transpose();
        }
        let axis = cov.symmetric_eigen();
        let main = axis
            .eigenvectors
            .column(axis.eigenvalues.imax())
            .into_owned();
        // Relative pose cam_u_from_cam_v with noise about the object centre.
        let t_uv = gu.cam_from_obj * gv.cam_from_obj.inverse();
        let angle = t_uv.rotation().log().norm();
        let rot_sigma = p.rotation_noise_deg.to_radians() + p.rotation_noise_fraction * angle;
        let dist = gu.cam_from_obj.translation().norm();
        let noise_rot = SO3::exp(&(randn3(&mut rng) * rot_sigma));
        let noise_t = randn3(&mut rng) * (p.translation_noise_fraction * dist);
        // The network's focal error, shared by both views (drawn only when
        // the profile has one, so that the reference profile's draws stay
        // as they were).
        let focal = if p.focal_error_sigma > 0.0 {
            1.0 + p.focal_error_sigma * rng.normal()
        } else {
            1.0
        };
        // A garbage pair as a network fails: a wrong relative pose.
        let wrong_pose = p.garbage_wrong_pose && kind == PairKind::Garbage;
        let noise_rot = if wrong_pose {
            let axis = randn3(&mut rng).normalize();
            let deg = 30.0 + 120.0 * rng.uniform();
            SO3::exp(&(axis * deg.to_radians())) * noise_rot
        } else {
            noise_rot
        };
        // The second view's errors grow with the baseline.
        let growth_v = 1.0 + p.baseline_growth_per_10deg * angle.to_degrees() / 10.0;
        let c_u = gu.cam_from_obj.act(&centre);
        // p_u' = R_n (p_u - c_u) + c_u + t_n.
        let perturb =
            |q: Vector3<f64>| -> Vector3<f64> { noise_rot.act(&(q - c_u)) + c_u + noise_t };
        let flip = SO3::exp(&(main * std::f64::consts::PI));
        let predict = |view: &View,
                       depth: &[f64],
                       gt: &GroundTruthFrame,
                       is_v: bool,
                       rng: &mut Rng|
         -> (Vec<[f32; 3]>, Vec<f32>) {
            let (w, h) = (view.width(), view.height());
            // The correlation length is 1/cells of the original frame's
            // width: the crop spans crop_width / scale original pixels.
            let span = w as f64 / view.crop.scale / gt.width.max(1) as f64;
            let cells = ((p.depth_field_cells as f64 * span).round() as usize).max(1);
            let field = smooth_field(rng, w, h, cells, p.depth_field_sigma);
            let garbage = smooth_field(rng, w, h, 3, 0.25);
            let warp = (p.warp_sigma > 0.0).then(|| {
                let wx = smooth_field(rng, w, h, cells, p.warp_sigma);
                (wx, smooth_field(rng, w, h, cells, p.warp_sigma))
            });
            // The part of the confidence that does not follow the error.
            let decoy = (p.confidence_error_coupling < 1.0)
                .then(|| smooth_field(rng, w, h, cells, p.depth_field_sigma));
            let growth = if is_v { growth_v } else { 1.0 };
            let grey = view.grey();
            // Distances are capped one past the band, so interior pixels
            // never count as boundary.
            let band = boundary_distance(&view.mask, w, h, p.boundary_band_px.ceil() as usize + 1);
            let object: Vec<usize> = (0..w * h)
                .filter(|&i| view.mask[i] && depth[i] > 0.0)
                .collect();
            let mut zs: Vec<f64> = object.iter().map(|&i| depth[i]).collect();
            zs.sort_by(f64::total_cmp);
            let z_med = zs.get(zs.len() / 2).copied().unwrap_or(0.5);
            let z_bg = p.background_depth_factor * z_med;
            let mut pts = Vec::with_capacity(w * h);
            let mut conf = Vec::with_capacity(w * h);
            for i in 0..w * h {
                let (x, y) = ((i % w) as f64 + 0.5, (i / w) as f64 + 0.5);
                let on = view.mask[i] && depth[i] > 0.0;
                let (z, mut c) = if on {
                    let gx = grey[(i / w) * w + (i % w + 1).min(w - 1)]
                        - grey[(i / w) * w + (i % w).saturating_sub(1)];
                    let gy = grey[((i / w + 1).min(h - 1)) * w + i % w]
                        - grey[((i / w).saturating_sub(1)) * w + i % w];
                    let low = f64::from(0.5 * (gx * gx + gy * gy).sqrt()) < p.low_texture_gradient;
                    let factor = if low { p.low_texture_noise_factor } else { 1.0 };
                    let factor = factor * growth;
                    let rel = factor * (field[i] + p.depth_white_sigma * rng.normal());
                    let mut z = depth[i] * (1.0 + rel);
                    let expected = factor * (p.depth_field_sigma + p.depth_white_sigma).max(1e-3);
                    let seen = match &decoy {
                        Some(d) => {
                            let k = p.confidence_error_coupling;
                            k * rel.abs() + (1.0 - k) * (factor * d[i]).abs()
                        }
                        None => rel.abs(),
                    };
                    let mut c = p.confidence_good.ln() - 0.8 * seen / expected + 0.3 * rng.normal()
                        - if low { 1.0 } else { 0.0 };
                    let d = band[i] as f64;
                    if d <= p.boundary_band_px {
                        // Flying pixels: blended towards the background.
                        let wgt = 0.5 * (1.0 - (d - 1.0) / p.boundary_band_px).clamp(0.0, 1.0);
                        z = (1.0 - wgt) * z + wgt * z_bg;
                        c = -0.5 + 0.3 * rng.normal();
                    }
                    if kind == PairKind::Garbage && !wrong_pose && is_v {
                        z = z_med * (1.0 + garbage[i]);
                        c = 3f64.ln() + 0.3 * rng.normal();
                    } else if wrong_pose && !is_v {
                        // The reference side bent as well, confidently.
                        z *= 1.0 + 0.4 * garbage[i];
                    }
                    (z, c)
                } else {
                    (
                        z_bg * (1.0 + 0.05 * rng.normal()),
                        -1.5 + 0.3 * rng.normal(),
                    )
                };
                let mut cam = view.intrinsics.unproject(x, y, z.max(1e-3));
                if focal != 1.0 {
                    // Seen through the focal length `focal` times the true.
                    cam.x /= focal;
                    cam.y /= focal;
                }
                if let Some((wx, wy)) = &warp {
                    cam.x += wx[i] * growth * cam.z;
                    cam.y += wy[i] * growth * cam.z;
                }
                let q = if is_v {
                    let mut o = gt.cam_from_obj.inverse().act(&cam);
                    if on && kind == PairKind::Flip {
                        o = flip.act(&(o - centre)) + centre;
                        c = c.max(p.confidence_good.ln());
                    }
                    perturb(gu.cam_from_obj.act(&o))
                } else {
                    cam
                };

                let q = q * scale;
                pts.push([q.x as f32, q.y as f32, q.z as f32]);
                conf.push((1.0 + c.clamp(-4.0, 3.5).exp()) as f32);
            }
            (pts, conf)
        };
        let (points_u, confidence_u) = predict(u, &du, &gu, false, &mut rng);
        let (points_v, confidence_v) = if u.frame == v.frame && u == v {
            (points_u.clone(), confidence_u.clone())
        } else {
            predict(v, &dv, &gv, true, &mut rng)
        };
        self.log.push((u.frame, v.frame, kind));
        let out = PairPrediction {
            points_u,
            points_v,
            confidence_u,
            confidence_v,
        };
        Ok(out)
    }
}
