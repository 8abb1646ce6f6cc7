//! `gsgtrack ablate`: a TOML suite of (configuration, sequence) pairs run,
//! resumed, farmed out and tabulated like the paper's tables.
//!
//! A suite file (e.g. `configs/ablation/paper_table3.toml`) lists
//! `[[sequence]]`s, synthesised from a preset, object and seed or read from
//! an existing folder, and `[[config]]`s, each a base TOML plus overrides.
//! Each pair is one job: `gsgtrack ablate --out O --only CONFIG/SEQUENCE`
//! (which reads the suite as resolved when the sweep started) tracks the sequence, evaluates it exactly as
//! `gsgtrack eval` does and writes `O/runs/CONFIG/SEQUENCE/result.json`
//! last, so a pair with a result is finished and a sweep started again
//! skips it. The runner starts up to `--jobs` such jobs as child processes
//! (a crash or a bad pair does not stop the others; an interrupted pair
//! resumes from its checkpoint); `--emit-jobs` prints the same commands for
//! a cluster scheduler, and `--merge O` tabulates whatever results exist.
//!
//! Layout of `O`: `suite.json` (the resolved suite: names, labels, the
//! configurations' full TOML), `sequences/NAME/` (synthesised sequences),
//! `runs/CONFIG/SEQUENCE/{track,eval,log.txt,result.json}`, and the tables
//! `table.md`, `index.html` with `adds_recall.png` and `add_recall.png`.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use gsgtrack_eval::io::Sequence;
use gsgtrack_eval::io::text::write_atomic;
use gsgtrack_eval::report::plot::{Chart, Series, line_chart};
use gsgtrack_eval::report::{
    EvalOptions, GroundTruthModel, Prediction, evaluate, model_from_mesh, summary_json,
    write_report,
};
use gsgtrack_eval::synth::mesh::Mesh;
use gsgtrack_eval::synth::{Preset, SynthParams, Synthesizer, read_model_points};
use gsgtrack_track::TrackerConfig;
use serde::{Deserialize, Serialize};

/// Arguments of `ablate`.
#[derive(clap::Args, Debug)]
#[command(after_help = "\
Examples:
  gsgtrack ablate --suite configs/ablation/paper_table3.toml --out table3 --jobs 2
  gsgtrack ablate --suite configs/ablation/paper_table3.toml --out table3 --emit-jobs > jobs.txt
  parallel < jobs.txt        # or a Slurm array: sed -n \"${SLURM_ARRAY_TASK_ID}p\" jobs.txt | sh
  gsgtrack ablate --merge table3")]
pub struct Args {
    /// Suite file (TOML): [[sequence]] and [[config]] tables (see
    /// configs/ablation/paper_table3.toml).
    #[arg(long, required_unless_present_any = ["merge", "only"])]
    suite: Option<PathBuf>,
    /// Output folder of the sweep (created).
    #[arg(long, required_unless_present = "merge")]
    out: Option<PathBuf>,
    /// Pairs run at once, each in its own process with cores / jobs
    /// threads.
    #[arg(long, default_value_t = 1)]
    jobs: usize,
    /// Print one shell command per unfinished pair instead of running them
    /// (for GNU parallel or a Slurm job array); merge with --merge.
    #[arg(long, conflicts_with = "only")]
    emit_jobs: bool,
    /// Tabulate the results already in this sweep folder (no runs).
    #[arg(long, conflicts_with_all = ["suite", "emit_jobs", "only"])]
    merge: Option<PathBuf>,
    /// Run one pair, CONFIG/SEQUENCE, of the sweep in --out, in this
    /// process (what the runner and the emitted jobs call). It reads the
    /// suite as resolved when the sweep started (OUT/suite.json), so
    /// editing the suite or its configuration files does not change a
    /// sweep under way.
    #[arg(long, value_name = "CONFIG/SEQUENCE", conflicts_with = "suite")]
    only: Option<String>,
    /// Run the pair even if it has a result (with --only).
    #[arg(long, requires = "only")]
    force: bool,
    /// Overrides applied to every configuration of the suite, after its
    /// own `set` table (recorded in OUT/suite.json).
    #[command(flatten)]
    set: crate::run::SetArg,
}

/// The suite file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SuiteFile {
    /// Heads the tables.
    #[serde(default)]
    title: Option<String>,
    /// A paragraph under the title.
    #[serde(default)]
    description: Option<String>,
    #[serde(default)]
    sequence: Vec<SequenceSpec>,
    #[serde(default)]
    config: Vec<ConfigSpec>,
}

fn default_frames() -> usize {
    60
}
fn default_width() -> usize {
    320
}
fn default_height() -> usize {
    240
}
fn default_prior() -> String {
    "simulated".into()
}

/// A `[[sequence]]`: synthesised (`preset` + `object`) or an existing
/// folder (`path`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SequenceSpec {
    name: String,
    /// `ho3d` or `onepose` (synthesised).
    #[serde(default)]
    preset: Option<String>,
    /// Object mesh: a shipped glTF name (assets/ycb) or a path relative to
    /// the suite file.
    #[serde(default)]
    object: Option<String>,
    #[serde(default)]
    seed: u64,
    #[serde(default = "default_frames")]
    frames: usize,
    #[serde(default = "default_width")]
    width: usize,
    #[serde(default = "default_height")]
    height: usize,
    /// Pixels (default: 614 scaled with the width).
    #[serde(default)]
    focal: Option<f32>,
    /// Pixel noise (the preset's default if absent).
    #[serde(default)]
    noise: Option<f32>,
    /// An existing sequence folder (BundleSDF layout, annotated poses).
    #[serde(default)]
    path: Option<PathBuf>,
    /// Ground-truth mesh for an existing folder (default: its
    /// model_points.txt).
    #[serde(default)]
    model: Option<PathBuf>,
    /// Pair prior: `simulated` or `file:DIR`.
    #[serde(default = "default_prior")]
    prior: String,
}

/// A `[[config]]`: a base file and overrides.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ConfigSpec {
    name: String,
    /// Row label (default: the name).
    #[serde(default)]
    label: Option<String>,
    /// Base TOML, relative to the suite file (default: the built-in
    /// defaults, which equal configs/gsgtrack.toml).
    #[serde(default)]
    base: Option<PathBuf>,
    /// Overrides merged into the base, e.g. `set.graph.enabled = false`.
    #[serde(default)]
    set: Option<toml::Table>,
}

/// A configuration resolved to its full value.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct ResolvedConfig {
    name: String,
    label: String,
    /// The full configuration as TOML (what the pair ran with).
    toml: String,
}

/// A sequence resolved: where it lives and what it is.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct ResolvedSequence {
    name: String,
    spec: SequenceSpec,
    /// Mesh for synthesis and evaluation (absolute), if any.
    mesh: Option<PathBuf>,
    /// The folder the tracker reads.
    dir: PathBuf,
}

/// `OUT/suite.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct Suite {
    title: String,
    description: Option<String>,
    configs: Vec<ResolvedConfig>,
    sequences: Vec<ResolvedSequence>,
}

/// `OUT/runs/CONFIG/SEQUENCE/result.json`: a finished pair.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct PairResult {
    config: String,
    sequence: String,
    /// The configuration it ran with (a changed configuration reruns).
    config_toml: String,
    /// `gsgtrack eval --json`'s object for the pair's outputs.
    summary: serde_json::Value,
    /// Tracking frames per second (of the last, possibly resumed, segment).
    fps: f64,
    frames: usize,
    keyframes: usize,
    /// Threads the tracker had.
    threads: usize,
    /// Wall time of the pair (tracking and evaluation), seconds.
    seconds: f64,
}

fn check_name(kind: &str, name: &str) -> Result<()> {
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
fn deep_merge(base: &mut toml::Table, over: &toml::Table) {
    for (k, v) in over {
        match (base.get_mut(k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => deep_merge(b, o),
            _ => {
                base.insert(k.clone(), v.clone());
            }
        }
    }
}

fn resolve_config(
    spec: &ConfigSpec,
    suite_dir: &Path,
    origin: &str,
    set: &crate::run::SetArg,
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
    let cfg = set.apply(TrackerConfig::from_toml(&text, &format!("{where_}: set"))?)?;
    Ok(ResolvedConfig {
        name: spec.name.clone(),
        label: spec.label.clone().unwrap_or_else(|| spec.name.clone()),
        toml: toml::to_string(&cfg)?,
    })
}

fn resolve_sequence(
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
                    "{where_}: {} has no model_points.txt; give 'model' (a glTF mesh)",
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
                crate::demo::asset(obj)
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

fn load_suite(path: &Path, out: &Path, set: &crate::run::SetArg) -> Result<Suite> {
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
        .map(|c| resolve_config(c, dir, &origin, set))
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

fn synth_params(s: &SequenceSpec) -> Result<SynthParams> {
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
fn ensure_sequence(s: &ResolvedSequence) -> Result<()> {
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
    let mesh = Mesh::read_gltf(mesh_path)
        .with_context(|| format!("cannot read {}", mesh_path.display()))?;
    let name = mesh_path
        .file_stem()
        .map(|x| x.to_string_lossy().into_owned())
        .unwrap_or_default();
    Synthesizer::new(&mesh, params.clone())?.write(&tmp, &name, |_, _| {})?;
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

fn pair_dir(out: &Path, config: &str, sequence: &str) -> PathBuf {
    out.join("runs").join(config).join(sequence)
}

fn read_result(path: &Path) -> Option<PairResult> {
    serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()
}

/// The pair's result if it is finished with this configuration.
fn finished(out: &Path, c: &ResolvedConfig, s: &ResolvedSequence) -> Option<PairResult> {
    read_result(&pair_dir(out, &c.name, &s.name).join("result.json"))
        .filter(|r| r.config_toml == c.toml)
}

fn ground_truth_model(s: &ResolvedSequence) -> Result<GroundTruthModel> {
    Ok(match &s.mesh {
        Some(m) => model_from_mesh(
            &Mesh::read_gltf(m).with_context(|| format!("cannot read {}", m.display()))?,
            50_000,
        ),
        None => GroundTruthModel {
            points: read_model_points(&s.dir.join("model_points.txt"))?,
            surface: Vec::new(),
        },
    })
}

/// Worker threads of this process (--threads, RAYON_NUM_THREADS or one
/// per core).
fn threads() -> usize {
    rayon::current_num_threads()
}

/// Tracks and evaluates one pair, writing its result last.
fn run_pair(out: &Path, c: &ResolvedConfig, s: &ResolvedSequence) -> Result<PairResult> {
    let t0 = Instant::now();
    ensure_sequence(s)?;
    let cfg = TrackerConfig::from_toml(&c.toml, &format!("config '{}'", c.name))?;
    let dir = pair_dir(out, &c.name, &s.name);
    let track = dir.join("track");
    // Continue an interrupted run; a checkpoint of another configuration (the
    // suite was edited) is set aside and the pair starts over.
    let resume = crate::run::resumable(&cfg, &s.dir, &track, &s.spec.prior);
    if !resume && track.exists() {
        std::fs::remove_dir_all(&track)
            .with_context(|| format!("cannot clear {}", track.display()))?;
    }
    let run = crate::run::track_sequence(&cfg, &s.dir, &track, &s.spec.prior, resume, None, false)?;
    // Exactly `gsgtrack eval --pred track --gt SEQ [--model MESH] --out eval`.
    let gt = Sequence::open(&s.dir)?;
    let e = evaluate(
        &gt,
        &Prediction::open(&track, &gt.frames)?,
        &ground_truth_model(s)?,
        &EvalOptions::default(),
    )?;
    write_report(&dir.join("eval"), &format!("{} / {}", c.label, s.name), &e)?;
    let r = PairResult {
        config: c.name.clone(),
        sequence: s.name.clone(),
        config_toml: c.toml.clone(),
        summary: summary_json(&e),
        fps: run.fps,
        frames: run.frames,
        keyframes: run.keyframes,
        threads: threads(),
        seconds: t0.elapsed().as_secs_f64(),
    };
    write_atomic(&dir.join("result.json"), &serde_json::to_string_pretty(&r)?)?;
    Ok(r)
}

/// Single-quoted for a POSIX shell.
fn sh_quote(s: &str) -> String {
    if !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "/._-+=:,@".contains(c))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

fn job_args(out: &Path, c: &str, s: &str) -> Vec<String> {
    let out = std::path::absolute(out).unwrap_or_else(|_| out.to_path_buf());
    vec![
        "ablate".into(),
        "--out".into(),
        out.display().to_string(),
        "--only".into(),
        format!("{c}/{s}"),
    ]
}

/// The suite a sweep folder was started with.
fn read_sweep(dir: &Path) -> Result<Suite> {
    let path = dir.join("suite.json");
    let text = std::fs::read_to_string(&path).with_context(|| {
        format!(
            "{} has no suite.json: not a sweep folder (start it with --suite, or --emit-jobs)",
            dir.display()
        )
    })?;
    serde_json::from_str(&text).with_context(|| format!("{}", path.display()))
}

pub fn run(a: Args) -> Result<()> {
    if let Some(dir) = &a.merge {
        return tabulate(dir, &read_sweep(dir)?, 0);
    }
    if a.jobs == 0 {
        bail!("--jobs must be at least 1");
    }
    let Some(out) = &a.out else {
        bail!("give --out");
    };
    if let Some(only) = &a.only {
        let suite = read_sweep(out)?;
        let (cn, sn) = only
            .split_once('/')
            .with_context(|| format!("--only takes CONFIG/SEQUENCE, got '{only}'"))?;
        let names = |v: Vec<&String>| v.iter().map(|s| s.as_str()).collect::<Vec<_>>().join(", ");
        let c = suite
            .configs
            .iter()
            .find(|c| c.name == cn)
            .with_context(|| {
                format!(
                    "no config '{cn}' in the suite (it has {})",
                    names(suite.configs.iter().map(|c| &c.name).collect())
                )
            })?;
        let s = suite
            .sequences
            .iter()
            .find(|s| s.name == sn)
            .with_context(|| {
                format!(
                    "no sequence '{sn}' in the suite (it has {})",
                    names(suite.sequences.iter().map(|s| &s.name).collect())
                )
            })?;
        if !a.force
            && let Some(r) = finished(out, c, s)
        {
            eprintln!(
                "{only}: already finished (ADD-S AUC {})",
                num(&r.summary, "adds_auc", 2)
            );
            return Ok(());
        }
        let r = run_pair(out, c, s).with_context(|| format!("pair {only}"))?;
        eprintln!(
            "{only}: ADD-S AUC {}, ADD AUC {}, {:.2} fps",
            num(&r.summary, "adds_auc", 2),
            num(&r.summary, "add_auc", 2),
            r.fps
        );
        return Ok(());
    }
    let Some(suite_path) = &a.suite else {
        bail!("give --suite (or --merge DIR, or --only with --out)");
    };
    let suite = load_suite(suite_path, out, &a.set)?;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    write_atomic(
        &out.join("suite.json"),
        &serde_json::to_string_pretty(&suite)?,
    )?;
    let mut todo = Vec::new();
    let mut done = 0;
    for c in &suite.configs {
        for s in &suite.sequences {
            if finished(out, c, s).is_some() {
                done += 1;
            } else {
                todo.push((c.name.clone(), s.name.clone()));
            }
        }
    }
    let exe = std::env::current_exe().context("cannot find the gsgtrack executable")?;
    if a.emit_jobs {
        for (c, s) in &todo {
            let mut line = sh_quote(&exe.display().to_string());
            for arg in job_args(out, c, s) {
                line.push(' ');
                line.push_str(&sh_quote(&arg));
            }
            println!("{line}");
        }
        eprintln!(
            "{} job(s) ({} pair(s) already finished); afterwards: gsgtrack ablate --merge {}",
            todo.len(),
            done,
            sh_quote(&out.display().to_string())
        );
        return Ok(());
    }
    // Sequences first, once each, so parallel jobs never race to make them.
    for s in &suite.sequences {
        if s.spec.preset.is_some() && !s.dir.is_dir() {
            eprintln!("ablate: synthesising sequence '{}' ...", s.name);
        }
        ensure_sequence(s).with_context(|| format!("sequence '{}'", s.name))?;
    }
    let total = todo.len() + done;
    eprintln!(
        "ablate: {} pair(s), {} already finished, {} to run, {} at a time",
        total,
        done,
        todo.len(),
        a.jobs
    );
    let per_job = (threads() / a.jobs).max(1);
    let failures = run_children(&exe, out, &todo, a.jobs, per_job, done, total)?;
    tabulate(out, &suite, a.jobs)?;
    if !failures.is_empty() {
        bail!(
            "{} pair(s) failed: {} (see their log.txt; run again to retry them)",
            failures.len(),
            failures.join(", ")
        );
    }
    Ok(())
}

/// Runs the pairs as child processes, `jobs` at a time; returns the
/// failed pairs.
#[allow(clippy::too_many_arguments)]
fn run_children(
    exe: &Path,
    out: &Path,
    todo: &[(String, String)],
    jobs: usize,
    threads_each: usize,
    mut done: usize,
    total: usize,
) -> Result<Vec<String>> {
    let mut queue = todo.iter();
    let mut running: Vec<(String, Child, Instant)> = Vec::new();
    let mut failures = Vec::new();
    let t0 = Instant::now();
    loop {
        while running.len() < jobs {
            let Some((c, s)) = queue.next() else { break };
            let dir = pair_dir(out, c, s);
            std::fs::create_dir_all(&dir)
                .with_context(|| format!("cannot create {}", dir.display()))?;
            let log = std::fs::File::create(dir.join("log.txt"))
                .with_context(|| format!("cannot create {}/log.txt", dir.display()))?;
            let child = Command::new(exe)
                .args(job_args(out, c, s))
                .env("RAYON_NUM_THREADS", threads_each.to_string())
                .stdin(Stdio::null())
                .stdout(log.try_clone()?)
                .stderr(log)
                .spawn()
                .with_context(|| format!("cannot start {}", exe.display()))?;
            eprintln!("ablate: started {c}/{s}");
            running.push((format!("{c}/{s}"), child, Instant::now()));
        }
        if running.is_empty() {
            break;
        }
        std::thread::sleep(Duration::from_millis(200));
        let mut i = 0;
        while i < running.len() {
            let status = running[i].1.try_wait()?;
            let Some(status) = status else {
                i += 1;
                continue;
            };
            let (name, _, started) = running.swap_remove(i);
            done += 1;
            let secs = started.elapsed().as_secs_f64();
            let (c, s) = name.split_once('/').unwrap_or((&name, ""));
            let result = read_result(&pair_dir(out, c, s).join("result.json"));
            match (status.success(), result) {
                (true, Some(r)) => eprintln!(
                    "ablate: [{done}/{total}] {name}: ADD-S {} ADD {} PSNR {} ({secs:.0} s; {:.0} s elapsed)",
                    num(&r.summary, "adds_auc", 2),
                    num(&r.summary, "add_auc", 2),
                    num(&r.summary, "psnr", 2),
                    t0.elapsed().as_secs_f64()
                ),
                _ => {
                    eprintln!(
                        "ablate: [{done}/{total}] {name} FAILED ({status}); see {}",
                        pair_dir(out, c, s).join("log.txt").display()
                    );
                    failures.push(name);
                }
            }
        }
    }
    Ok(failures)
}

/// A summary number formatted, or "-".
fn num(summary: &serde_json::Value, key: &str, digits: usize) -> String {
    summary
        .get(key)
        .and_then(serde_json::Value::as_f64)
        .map_or("-".into(), |x| format!("{x:.digits$}"))
}

/// The table's columns: summary key, heading, digits.
const COLUMNS: [(&str, &str, usize); 8] = [
    ("adds_auc", "ADD-S AUC", 2),
    ("add_auc", "ADD AUC", 2),
    ("psnr", "PSNR dB", 2),
    ("ssim", "SSIM", 3),
    ("chamfer_cm", "Chamfer cm", 2),
    ("ape_cm", "APE cm", 2),
    ("rpe_cm", "RPE cm", 2),
    ("fps", "fps", 2),
];

/// One table row: per-column means over the sequences with a result.
struct Row<'a> {
    config: &'a ResolvedConfig,
    results: Vec<Option<PairResult>>,
}

impl Row<'_> {
    fn value(r: &PairResult, key: &str) -> Option<f64> {
        if key == "fps" {
            Some(r.fps)
        } else {
            r.summary.get(key).and_then(serde_json::Value::as_f64)
        }
    }

    /// The mean of `key` over the finished sequences that have it.
    fn mean(&self, key: &str) -> Option<f64> {
        let v: Vec<f64> = self
            .results
            .iter()
            .flatten()
            .filter_map(|r| Self::value(r, key))
            .collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    }

    fn finished(&self) -> usize {
        self.results.iter().flatten().count()
    }
}

fn fmt(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |x| format!("{x:.digits$}"))
}

/// Writes `table.md`, `index.html` and the recall plots from the results
/// in `out`.
fn tabulate(out: &Path, suite: &Suite, jobs: usize) -> Result<()> {
    let rows: Vec<Row> = suite
        .configs
        .iter()
        .map(|c| Row {
            config: c,
            results: suite
                .sequences
                .iter()
                .map(|s| finished(out, c, s))
                .collect(),
        })
        .collect();
    let n_seq = suite.sequences.len();
    let mut md = format!("# {}\n\n", suite.title);
    if let Some(d) = &suite.description {
        md.push_str(&format!("{}\n\n", d.trim()));
    }
    let threads: Vec<usize> = rows
        .iter()
        .flat_map(|r| r.results.iter().flatten().map(|p| p.threads))
        .collect();
    md.push_str(&format!(
        "Means over {n_seq} sequence(s); AUCs in percent on [0, 0.3] m (VOCap), PSNR/SSIM in the mask at the true views, poses aligned by the first frame (as `gsgtrack eval`). fps: tracking only, {}{}.\n\n",
        match (threads.iter().min(), threads.iter().max()) {
            (Some(a), Some(b)) if a == b => format!("{a} thread(s) per run"),
            (Some(a), Some(b)) => format!("{a}-{b} threads per run"),
            _ => "no runs yet".into(),
        },
        if jobs > 1 {
            format!(", {jobs} runs at a time")
        } else {
            String::new()
        }
    ));
    let mut head = vec!["configuration".to_string(), "runs".to_string()];
    head.extend(COLUMNS.iter().map(|c| c.1.to_string()));
    head.extend(
        suite
            .sequences
            .iter()
            .map(|s| format!("{} ADD-S / ADD", s.name)),
    );
    let mut table: Vec<Vec<String>> = Vec::new();
    for r in &rows {
        let mut cells = vec![
            r.config.label.clone(),
            format!("{}/{}", r.finished(), n_seq),
        ];
        cells.extend(COLUMNS.iter().map(|(k, _, d)| fmt(r.mean(k), *d)));
        cells.extend(r.results.iter().map(|p| match p {
            Some(p) => format!(
                "{} / {}",
                num(&p.summary, "adds_auc", 2),
                num(&p.summary, "add_auc", 2)
            ),
            None => "-".into(),
        }));
        table.push(cells);
    }
    md.push_str(&format!("| {} |\n", head.join(" | ")));
    md.push_str(&format!("|{}\n", "---|".repeat(head.len())));
    for cells in &table {
        md.push_str(&format!("| {} |\n", cells.join(" | ")));
    }
    md.push_str(
        "\nPer pair: runs/CONFIG/SEQUENCE/eval/index.html (the `gsgtrack eval` report) and track/run.json.\n",
    );
    write_atomic(&out.join("table.md"), &md)?;
    let plots = recall_plots(out, suite, &rows)?;
    let esc = |s: &str| {
        s.replace('&', "&amp;")
            .replace('<', "&lt;")
            .replace('>', "&gt;")
    };
    let mut html = format!(
        "<!doctype html><html><head><meta charset=\"utf-8\"><title>{t}</title><style>body{{font-family:sans-serif;margin:2em}}table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:4px 8px;text-align:right}}td:first-child,th:first-child{{text-align:left}}</style></head><body><h1>{t}</h1>",
        t = esc(&suite.title)
    );
    if let Some(d) = &suite.description {
        html.push_str(&format!("<p>{}</p>", esc(d.trim())));
    }
    html.push_str("<table><tr>");
    for h in &head {
        html.push_str(&format!("<th>{}</th>", esc(h)));
    }
    html.push_str("</tr>");
    for (r, cells) in rows.iter().zip(&table) {
        html.push_str("<tr>");
        for (i, cell) in cells.iter().enumerate() {
            let link = i >= 2 + COLUMNS.len();
            let seq = i
                .checked_sub(2 + COLUMNS.len())
                .map(|j| &suite.sequences[j]);
            match seq {
                Some(s) if link && cell != "-" => html.push_str(&format!(
                    "<td><a href=\"runs/{}/{}/eval/index.html\">{}</a></td>",
                    r.config.name,
                    s.name,
                    esc(cell)
                )),
                _ => html.push_str(&format!("<td>{}</td>", esc(cell))),
            }
        }
        html.push_str("</tr>");
    }
    html.push_str("</table>");
    for p in plots {
        html.push_str(&format!("<p><img src=\"{p}\"></p>"));
    }
    html.push_str("</body></html>\n");
    write_atomic(&out.join("index.html"), &html)?;
    println!("{md}");
    eprintln!(
        "tables: {} and {}",
        out.join("table.md").display(),
        out.join("index.html").display()
    );
    Ok(())
}

/// ADD-S and ADD recall against the threshold, one curve per
/// configuration over all its sequences' frames (from each pair's
/// eval/metrics.json).
fn recall_plots(out: &Path, suite: &Suite, rows: &[Row]) -> Result<Vec<&'static str>> {
    const COLORS: [(u8, u8, u8); 8] = [
        (214, 39, 40),
        (31, 119, 180),
        (44, 160, 44),
        (255, 127, 14),
        (148, 103, 189),
        (140, 86, 75),
        (227, 119, 194),
        (23, 190, 207),
    ];
    let mut written = Vec::new();
    for (key, file, title) in [
        ("adds_m", "adds_recall.png", "ADD-S recall"),
        ("add_m", "add_recall.png", "ADD recall"),
    ] {
        let mut series = Vec::new();
        for (k, r) in rows.iter().enumerate() {
            let mut errs: Vec<f64> = Vec::new();
            for (s, p) in suite.sequences.iter().zip(&r.results) {
                if p.is_none() {
                    continue;
                }
                let metrics = pair_dir(out, &r.config.name, &s.name).join("eval/metrics.json");
                let Some(v) = std::fs::read_to_string(&metrics)
                    .ok()
                    .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
                else {
                    continue;
                };
                let frames = v["per_frame"].as_array().cloned().unwrap_or_default();
                // An untracked frame (null) never counts as recalled.
                errs.extend(
                    frames
                        .iter()
                        .map(|f| f[key].as_f64().unwrap_or(f64::INFINITY)),
                );
            }
            if errs.is_empty() {
                continue;
            }
            let points = (0..=300)
                .map(|i| {
                    let t = f64::from(i) * 0.001;
                    let n = errs.iter().filter(|&&e| e < t).count();
                    (t * 100.0, 100.0 * n as f64 / errs.len() as f64)
                })
                .collect();
            let (cr, cg, cb) = COLORS[k % COLORS.len()];
            series.push(Series {
                name: r.config.label.clone(),
                color: plotters::style::RGBColor(cr, cg, cb),
                points,
            });
        }
        if series.is_empty() {
            continue;
        }
        line_chart(
            &out.join(file),
            &Chart {
                title,
                x_label: "threshold (cm)",
                y_label: "frames below (%)",
                x_range: Some((0.0, 30.0)),
                y_range: Some((0.0, 100.0)),
                equal_aspect: false,
                integer_x: false,
            },
            &series,
            (720, 480),
        )?;
        written.push(file);
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overrides_merge_into_the_base_table_by_table() {
        let mut base: toml::Table =
            toml::from_str("a = 1\n[g]\nx = 1\ny = 2\n").unwrap_or_default();
        let over: toml::Table = toml::from_str("[g]\ny = 3\nz = 4\n").unwrap_or_default();
        deep_merge(&mut base, &over);
        let want: toml::Table =
            toml::from_str("a = 1\n[g]\nx = 1\ny = 3\nz = 4\n").unwrap_or_default();
        assert_eq!(base, want);
    }

    #[test]
    fn shell_quoting_survives_spaces_and_quotes() {
        assert_eq!(sh_quote("/a/b-c.toml"), "/a/b-c.toml");
        assert_eq!(sh_quote("a b"), "'a b'");
        assert_eq!(sh_quote("it's"), r"'it'\''s'");
        assert_eq!(sh_quote(""), "''");
    }
}
