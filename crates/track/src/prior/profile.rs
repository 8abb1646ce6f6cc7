//! The simulated prior's error model: named profiles (`reference`,
//! `dust3r`, `hard`, `perfect`) and how a configuration writes them.

use serde::{Deserialize, Serialize};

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
