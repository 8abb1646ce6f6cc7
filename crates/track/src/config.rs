//! The tracker's configuration: every hyper-parameter, with the paper's
//! value where the paper gives one. Read from TOML
//! (`configs/gsgtrack.toml`); unknown keys are errors naming the key, and
//! [`TrackerConfig::validate`] rejects impossible values naming the field.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::TrackError;
use crate::prior::SimulatedProfile;

pub use crate::crop::CropConfig;
pub use crate::init::{InitConfig, ScaleConfig};
pub use crate::keyframes::KeyframeConfig;
pub use crate::mapping::MappingConfig;
pub use crate::occlusion::OcclusionConfig;
pub use crate::reloc::RelocConfig;
pub use crate::structure::{GraphConfig, tracker_chain};
pub use crate::tracking::{TrackingConfig, TrackingMethod};

/// The pair prior's settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PriorConfig {
    /// The simulated prior's profile (the reference profile of
    /// `docs/ARCHITECTURE.md` by default): a named profile
    /// (`profile = "dust3r"`) and the values that differ from it.
    #[serde(with = "crate::prior::profile_serde")]
    pub simulated: SimulatedProfile,
    /// Seconds a `worker:` prior may take for its greeting or one pair
    /// before the run stops with an error naming the pair.
    pub worker_timeout_s: f64,
}

impl Default for PriorConfig {
    fn default() -> Self {
        Self {
            simulated: SimulatedProfile::default(),
            worker_timeout_s: 600.0,
        }
    }
}

/// Everything.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrackerConfig {
    /// Seed of every random choice.
    pub seed: u64,
    /// Cropping.
    pub crop: CropConfig,
    /// First frame.
    pub init: InitConfig,
    /// Tracking.
    pub tracking: TrackingConfig,
    /// Keyframes.
    pub keyframe: KeyframeConfig,
    /// Structure graph.
    pub graph: GraphConfig,
    /// Mapping.
    pub mapping: MappingConfig,
    /// Scale source.
    pub scale: ScaleConfig,
    /// Pair prior.
    pub prior: PriorConfig,
    /// Relocalisation.
    pub reloc: RelocConfig,
    /// The occlusion rule of every loss (object / background / unknown).
    pub occlusion: OcclusionConfig,
    /// Write a checkpoint every this many frames (0: never).
    pub checkpoint_every: usize,
    /// Rasterizer: `cpu`, `wgpu` or `auto` (a hardware GPU when wgpu finds
    /// one, else the CPU). Read by the CLI, which builds the tracker; a
    /// library user passes its own renderer to `Tracker::new`.
    pub renderer: gsgtrack_splat::Backend,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            crop: CropConfig::default(),
            init: InitConfig::default(),
            tracking: TrackingConfig::default(),
            keyframe: KeyframeConfig::default(),
            graph: GraphConfig::default(),
            mapping: MappingConfig::default(),
            scale: ScaleConfig::FirstFrameDepth,
            prior: PriorConfig::default(),
            occlusion: OcclusionConfig::default(),
            reloc: RelocConfig::default(),
            checkpoint_every: 10,
            renderer: gsgtrack_splat::Backend::Auto,
        }
    }
}

impl TrackerConfig {
    /// Parses TOML text (`origin` names it in errors) and validates it.
    pub fn from_toml(text: &str, origin: &str) -> Result<Self, TrackError> {
        let cfg: TrackerConfig =
            toml::from_str(text).map_err(|e| TrackError::Config(format!("{origin}: {e}")))?;
        cfg.validate()
            .map_err(|m| TrackError::Config(format!("{origin}: {m}")))?;
        Ok(cfg)
    }

    /// Reads and validates a TOML file.
    pub fn load(path: &Path) -> Result<Self, TrackError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| TrackError::Config(format!("{}: {e}", path.display())))?;
        Self::from_toml(&text, &path.display().to_string())
    }

    /// This configuration with `key=value` overrides applied in order
    /// (`--set` on the command line): `key` is a dotted path into the TOML
    /// schema (`tracking.iterations`, `graph.pruners.short_circuit`),
    /// `value` a TOML value (`50`, `false`, `[96, 96]`, `"cpu"`; a bare word
    /// that is not a TOML value is taken as a string, so `renderer=cpu`
    /// works). Unknown keys and ill-typed values are errors naming the
    /// override; the result is validated.
    pub fn with_overrides<S: AsRef<str>>(&self, overrides: &[S]) -> Result<Self, TrackError> {
        if overrides.is_empty() {
            return Ok(self.clone());
        }
        let bad = |s: &str, m: String| TrackError::Config(format!("--set {s}: {m}"));
        let mut table = toml::Table::try_from(self)
            .map_err(|e| TrackError::Config(format!("cannot serialise the configuration: {e}")))?;
        let mut keys = Vec::new();
        for s in overrides {
            let s = s.as_ref();
            let (key, value) = parse_override(s).map_err(|m| bad(s, m))?;
            set_dotted(&mut table, &key, value).map_err(|m| bad(s, m))?;
            keys.push((s, key));
        }
        // Checked together (`scale.source` and `scale.diameter` only make
        // sense together); the error names the override whose key it
        // mentions, else all of them.
        let cfg: TrackerConfig = toml::Value::Table(table).try_into().map_err(|e| {
            let msg = e.to_string().replace('\n', " ").trim().to_string();
            let named = keys.iter().rev().find(|(_, k)| {
                k.split('.')
                    .any(|seg| msg.contains(&format!("`{}`", seg.trim())))
            });
            match named {
                Some((s, _)) => bad(s, msg),
                None => {
                    let all: Vec<&str> = keys.iter().map(|(s, _)| *s).collect();
                    bad(&all.join(" --set "), msg)
                }
            }
        })?;
        cfg.validate()
            .map_err(|m| TrackError::Config(format!("after --set: {m}")))?;
        Ok(cfg)
    }

    /// Checks every value, naming the first bad field.
    pub fn validate(&self) -> Result<(), String> {
        let pos = |name: &str, v: f64| {
            if v > 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(format!("{name} must be positive, got {v}"))
            }
        };
        let nonneg = |name: &str, v: f64| {
            if v >= 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(format!("{name} must be >= 0, got {v}"))
            }
        };
        let unit = |name: &str, v: f64| {
            if (0.0..=1.0).contains(&v) {
                Ok(())
            } else {
                Err(format!("{name} must be in [0, 1], got {v}"))
            }
        };
        if self.crop.size[0] < 16 || self.crop.size[1] < 16 {
            return Err(format!(
                "crop.size must be at least 16 x 16, got {:?}",
                self.crop.size
            ));
        }
        nonneg("crop.margin", self.crop.margin)?;
        pos("prior.worker_timeout_s", self.prior.worker_timeout_s)?;
        if self.init.grid < 2 {
            return Err(format!(
                "init.grid must be at least 2, got {}",
                self.init.grid
            ));
        }
        if self.init.gaussians == 0 {
            return Err("init.gaussians must be positive".into());
        }
        nonneg("init.depth_weight", self.init.depth_weight)?;
        pos("tracking.lr_translation", self.tracking.lr_translation)?;
        nonneg("tracking.lr_rotation", self.tracking.lr_rotation)?;
        nonneg("tracking.stop_update_norm", self.tracking.stop_update_norm)?;
        nonneg(
            "tracking.silhouette_truncate_px",
            f64::from(self.tracking.silhouette_truncate_px),
        )?;
        if self.tracking.velocity_span == 0 {
            return Err("tracking.velocity_span must be at least 1".into());
        }
        nonneg(
            "tracking.silhouette_weight",
            self.tracking.silhouette_weight,
        )?;
        pos(
            "keyframe.rotation_threshold_deg",
            self.keyframe.rotation_threshold_deg,
        )?;
        if self.mapping.densify_every == 0 {
            return Err("mapping.densify_every must be positive".into());
        }
        pos("mapping.lr_means", f64::from(self.mapping.lr_means))?;
        nonneg("mapping.depth_weight", self.mapping.depth_weight)?;
        unit("graph.distance_share", self.graph.distance_share)?;
        let f = self.mapping.prune_surround;
        if !(0.0..=100.0).contains(&f) {
            return Err(format!(
                "mapping.prune_surround must be in [0, 100] (0 or 1: off), got {f}"
            ));
        }
        unit("mapping.ssim_weight", self.mapping.ssim_weight)?;
        let f = self.mapping.final_lr_means_fraction;
        if !(f > 0.0 && f <= 1.0) {
            return Err(format!(
                "mapping.final_lr_means_fraction must be in (0, 1], got {f}"
            ));
        }
        for (key, d) in [
            ("mapping.sh_degree", self.mapping.sh_degree),
            ("mapping.final_sh_degree", self.mapping.final_sh_degree),
        ] {
            if d > 3 {
                return Err(format!("{key} must be 0 to 3, got {d}"));
            }
        }
        if self.mapping.sh_raise_every == 0 {
            return Err("mapping.sh_raise_every must be positive".into());
        }
        nonneg("mapping.lr_sh", f64::from(self.mapping.lr_sh))?;
        if let ScaleConfig::ObjectDiameter { diameter } = self.scale {
            pos("scale.diameter", diameter)?;
        }
        self.prior
            .simulated
            .validate()
            .map_err(|m| format!("prior.simulated.{m}"))?;
        Ok(())
    }
}

/// Splits `key=value` and parses the value as TOML (a bare word that is not
/// TOML is a string).
pub fn parse_override(s: &str) -> Result<(String, toml::Value), String> {
    let (key, value) = s
        .split_once('=')
        .ok_or_else(|| "expected key=value (e.g. tracking.iterations=30)".to_string())?;
    let key = key.trim();
    if key.is_empty() || key.split('.').any(|k| k.trim().is_empty()) {
        return Err(format!("'{key}' is not a dotted key"));
    }
    let value = value.trim();
    let parsed = toml::from_str::<toml::Table>(&format!("v = {value}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(value.to_string()));
    Ok((key.to_string(), parsed))
}

/// Sets `key` (dotted) in `table` to `value`, creating the tables on the way
/// (the schema check is the deserialisation that follows).
pub fn set_dotted(table: &mut toml::Table, key: &str, value: toml::Value) -> Result<(), String> {
    let parts: Vec<&str> = key.split('.').map(str::trim).collect();
    let (last, path) = parts
        .split_last()
        .ok_or_else(|| format!("'{key}' is not a dotted key"))?;
    let mut here = table;
    for (i, p) in path.iter().enumerate() {
        let entry = here
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        here = match entry {
            toml::Value::Table(t) => t,
            _ => {
                return Err(format!(
                    "'{}' is a value, not a section",
                    parts[..=i].join(".")
                ));
            }
        };
    }
    here.insert(last.to_string(), value);
    Ok(())
}
