//! Suites: the TOML file of `[[sequence]]`s and `[[config]]`s, resolved to
//! full configurations and sequence folders (`OUT/suite.json`), and the
//! synthesis of the sequences.

use std::path::{Path, PathBuf};

use gsgtrack_eval::io::text::write_atomic;
use gsgtrack_eval::synth::{Preset, SynthParams};
use gsgtrack_track::TrackerConfig;
use serde::{Deserialize, Serialize};

use crate::error::{Context, Result, bail};

/// The suite file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct SuiteFile {
    /// Heads the tables.
    #[serde(default)]
    pub(crate) title: Option<String>,
    /// A paragraph under the title.
    #[serde(default)]
    pub(crate) description: Option<String>,
    #[serde(default)]
    pub(crate) sequence: Vec<SequenceSpec>,
    #[serde(default)]
    pub(crate) config: Vec<ConfigSpec>,
}

pub(crate) fn default_frames() -> usize {
    60
}
pub(crate) fn default_width() -> usize {
    320
}
pub(crate) fn default_height() -> usize {
    240
}
pub(crate) fn default_prior() -> String {
    "simulated".into()
}

/// A `[[sequence]]`: synthesised (`preset` + `object`) or an existing
/// folder (`path`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct SequenceSpec {
    pub(crate) name: String,
    /// `ho3d` or `onepose` (synthesised).
    #[serde(default)]
    pub(crate) preset: Option<String>,
    /// Object mesh: a shipped glTF name (assets/ycb) or a path relative to
    /// the suite file.
    #[serde(default)]
    pub(crate) object: Option<String>,
    #[serde(default)]
    pub(crate) seed: u64,
    #[serde(default = "default_frames")]
    pub(crate) frames: usize,
    #[serde(default = "default_width")]
    pub(crate) width: usize,
    #[serde(default = "default_height")]
    pub(crate) height: usize,
    /// Pixels (default: 614 scaled with the width).
    #[serde(default)]
    pub(crate) focal: Option<f32>,
    /// Pixel noise (the preset's default if absent).
    #[serde(default)]
    pub(crate) noise: Option<f32>,
    /// An existing sequence folder (BundleSDF layout, annotated poses).
    #[serde(default)]
    pub(crate) path: Option<PathBuf>,
    /// Ground-truth mesh for an existing folder (default: its
    /// model_points.txt).
    #[serde(default)]
    pub(crate) model: Option<PathBuf>,
    /// Pair prior: `simulated`, `file:DIR` or `worker:COMMAND`.
    #[serde(default = "default_prior")]
    pub(crate) prior: String,
}

/// A `[[config]]`: a base file and overrides.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct ConfigSpec {
    pub(crate) name: String,
    /// Row label (default: the name).
    #[serde(default)]
    pub(crate) label: Option<String>,
    /// Base TOML, relative to the suite file (default: the built-in
    /// defaults, which equal configs/gsgtrack.toml).
    #[serde(default)]
    pub(crate) base: Option<PathBuf>,
    /// Overrides merged into the base, e.g. `set.graph.enabled = false`.
    #[serde(default)]
    pub(crate) set: Option<toml::Table>,
}

/// A configuration resolved to its full value.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct ResolvedConfig {
    pub(crate) name: String,
    pub(crate) label: String,
    /// The full configuration as TOML (what the pair ran with).
    pub(crate) toml: String,
}

/// A sequence resolved: where it lives and what it is.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct ResolvedSequence {
    pub(crate) name: String,
    pub(crate) spec: SequenceSpec,
    /// Mesh for synthesis and evaluation (absolute), if any.
    pub(crate) mesh: Option<PathBuf>,
    /// The folder the tracker reads.
    pub(crate) dir: PathBuf,
}

/// `OUT/suite.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct Suite {
    pub(crate) title: String,
    pub(crate) description: Option<String>,
    pub(crate) configs: Vec<ResolvedConfig>,
    pub(crate) sequences: Vec<ResolvedSequence>,
}

/// `OUT/runs/CONFIG/SEQUENCE/result.json`: a finished pair.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct PairResult {
    pub(crate) config: String,
    pub(crate) sequence: String,
    /// The configuration it ran with (a changed configuration reruns).
    pub(crate) config_toml: String,
    /// `gsgtrack eval --json`'s object for the pair's outputs.
    pub(crate) summary: serde_json::Value,
    /// Tracking frames per second (of the last, possibly resumed, segment).
    pub(crate) fps: f64,
    pub(crate) frames: usize,
    pub(crate) keyframes: usize,
    /// Threads the tracker had.
    pub(crate) threads: usize,
    /// Wall time of the pair (tracking and evaluation), seconds.
    pub(crate) seconds: f64,
    /// The run's pruner precision and recall (`run.json`'s
    /// `pruner_scores`; empty with a real prior or without pruning).
    #[serde(default)]
    pub(crate) pruner_scores: Vec<gsgtrack_prune::PrunerScore>,
}

pub(crate) fn check_name(kind: &str, name: &str) -> Result<()> {
    if name.is_empty()
        || !name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-' || c == '.')
        || name.starts_with('.')
    {
        bail!("{kind} name '{name}' must be letters, digits, '_', '-' or '.' (it names a folder)");
    }
    Ok(())
}

/// Merges `over` into `base`, table by table (a key in `over` replaces the
/// base's value, tables merge recursively).
pub(crate) fn deep_merge(base: &mut toml::Table, over: &toml::Table) {
    for (k, v) in over {
        match (base.get_mut(k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => deep_merge(b, o),
            _ => {
                base.insert(k.clone(), v.clone());
            }
        }
    }
}

pub(crate) fn resolve_config(
    spec: &ConfigSpec,
    suite_dir: &Path,
    origin: &str,
    overrides: &[String],
) -> Result<ResolvedConfig> {
    check_name("config", &spec.name)?;
    let where_ = format!("{origin}: config '{}'", spec.name);
    let mut table: toml::Table = match &spec.base {
        Some(b) => {
            let p = suite_dir.join(b);
            // Through TrackerConfig, so the base's own errors name its file.
            let cfg = TrackerConfig::load(&p).with_context(|| format!("{where_}: base"))?;
            toml::Table::try_from(&cfg)?
        }
        None => toml::Table::try_from(TrackerConfig::default())?,
    };
    if let Some(set) = &spec.set {
        deep_merge(&mut table, set);
    }
    let text = toml::to_string(&table)?;
    let cfg =
        TrackerConfig::from_toml(&text, &format!("{where_}: set"))?.with_overrides(overrides)?;
    Ok(ResolvedConfig {
        name: spec.name.clone(),
        label: spec.label.clone().unwrap_or_else(|| spec.name.clone()),
        toml: toml::to_string(&cfg)?,
    })
}

pub(crate) fn resolve_sequence(
    spec: &SequenceSpec,
    suite_dir: &Path,
    out: &Path,
    origin: &str,
) -> Result<ResolvedSequence> {
    check_name("sequence", &spec.name)?;
    let where_ = format!("{origin}: sequence '{}'", spec.name);
    let local = |p: &Path| {
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            suite_dir.join(p)
        }
    };
    let abs = |p: PathBuf| std::path::absolute(&p).unwrap_or(p);
    match (&spec.path, &spec.preset) {
        (Some(path), None) => {
            if spec.object.is_some() {
                bail!("{where_}: 'object' is for synthesised sequences; use 'model' with 'path'");
            }
            let dir = abs(local(path));
            if !dir.is_dir() {
                bail!("{where_}: {} is not a folder", dir.display());
            }
            let mesh = spec.model.as_deref().map(|m| abs(local(m)));
            if let Some(m) = &mesh
                && !m.is_file()
            {
                bail!("{where_}: model {} does not exist", m.display());
            }
            if mesh.is_none() && !dir.join("model_points.txt").is_file() {
                bail!(
                    "{where_}: {} has no model_points.txt; give 'model' (a .gltf, .glb, .obj or .ply mesh)",
                    dir.display()
                );
            }
            Ok(ResolvedSequence {
                name: spec.name.clone(),
                spec: spec.clone(),
                mesh,
                dir,
            })
        }
        (None, Some(preset)) => {
            preset.parse::<Preset>().with_context(|| where_.clone())?;
            let obj = spec
                .object
                .as_deref()
                .with_context(|| format!("{where_}: a synthesised sequence needs 'object'"))?;
            let p = local(Path::new(obj));
            let mesh = abs(if p.is_file() {
                p
            } else {
                crate::flow::asset(obj)
            });
            if !mesh.is_file() {
                bail!(
                    "{where_}: object '{obj}' is neither a file (relative to the suite) nor a shipped asset in assets/ycb"
                );
            }
            if spec.frames < 2 || spec.width < 32 || spec.height < 32 {
                bail!("{where_}: needs frames >= 2 and width, height >= 32");
            }
            Ok(ResolvedSequence {
                name: spec.name.clone(),
                spec: spec.clone(),
                mesh: Some(mesh),
                dir: abs(out.join("sequences").join(&spec.name)),
            })
        }
        _ => {
            bail!("{where_}: give either 'preset' and 'object' (synthesised) or 'path' (a folder)")
        }
    }
}

pub(crate) fn load_suite(path: &Path, out: &Path, overrides: &[String]) -> Result<Suite> {
    let origin = path.display().to_string();
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {origin}"))?;
    let file: SuiteFile = toml::from_str(&text).with_context(|| origin.clone())?;
    if file.sequence.is_empty() || file.config.is_empty() {
        bail!("{origin}: a suite needs at least one [[sequence]] and one [[config]]");
    }
    let dir = path.parent().unwrap_or(Path::new("."));
    let configs = file
        .config
        .iter()
        .map(|c| resolve_config(c, dir, &origin, overrides))
        .collect::<Result<Vec<_>>>()?;
    let sequences = file
        .sequence
        .iter()
        .map(|s| resolve_sequence(s, dir, out, &origin))
        .collect::<Result<Vec<_>>>()?;
    for (kind, names) in [
        (
            "config",
            configs.iter().map(|c| &c.name).collect::<Vec<_>>(),
        ),
        (
            "sequence",
            sequences.iter().map(|s| &s.name).collect::<Vec<_>>(),
        ),
    ] {
        for (i, n) in names.iter().enumerate() {
            if names[..i].contains(n) {
                bail!("{origin}: {kind} name '{n}' is used twice");
            }
        }
    }
    Ok(Suite {
        title: file.title.unwrap_or_else(|| {
            path.file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default()
        }),
        description: file.description,
        configs,
        sequences,
    })
}

pub(crate) fn synth_params(s: &SequenceSpec) -> Result<SynthParams> {
    let preset: Preset = s.preset.as_deref().unwrap_or("ho3d").parse()?;
    let mut p = SynthParams::new(preset, s.frames, s.seed);
    p.width = s.width;
    p.height = s.height;
    p.focal = s.focal.unwrap_or(614.0 * s.width as f32 / 640.0);
    if let Some(n) = s.noise {
        p.noise = n;
    }
    Ok(p)
}

/// Synthesises the sequence unless it exists; written into a temporary
/// folder and renamed, so a folder that exists is complete (two jobs racing
/// on it both succeed).
pub(crate) fn ensure_sequence(s: &ResolvedSequence) -> Result<()> {
    let (Some(mesh_path), Some(_)) = (&s.mesh, &s.spec.preset) else {
        return Ok(());
    };
    let params = synth_params(&s.spec)?;
    let stamp = s.dir.join("suite_sequence.json");
    if s.dir.is_dir() {
        let same = std::fs::read_to_string(&stamp)
            .ok()
            .and_then(|t| serde_json::from_str::<SynthParams>(&t).ok())
            .is_some_and(|p| p == params);
        if !same {
            bail!(
                "{} was synthesised with other parameters than sequence '{}' asks for; remove it",
                s.dir.display(),
                s.name
            );
        }
        return Ok(());
    }
    let parent = s.dir.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent)
        .with_context(|| format!("cannot create {}", parent.display()))?;
    let tmp = parent.join(format!(".{}.tmp-{}", s.name, std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    crate::flow::synthesise(mesh_path, params.clone(), &tmp)?;
    write_atomic(
        &tmp.join("suite_sequence.json"),
        &serde_json::to_string_pretty(&params)?,
    )?;
    if std::fs::rename(&tmp, &s.dir).is_err() {
        // Another job finished it first.
        let _ = std::fs::remove_dir_all(&tmp);
        if !s.dir.is_dir() {
            bail!("cannot move {} to {}", tmp.display(), s.dir.display());
        }
    }
    Ok(())
}

/// The suite a sweep folder was started with.
pub(crate) fn read_sweep(dir: &Path) -> Result<Suite> {
    let path = dir.join("suite.json");
    let text = std::fs::read_to_string(&path).with_context(|| {
        format!(
            "{} has no suite.json: not a sweep folder (start it with --suite, or --emit-jobs)",
            dir.display()
        )
    })?;
    serde_json::from_str(&text).with_context(|| format!("{}", path.display()))
}
