//! Pairs: one (configuration, sequence) tracked and evaluated, its
//! result, and the child processes that run pairs in parallel.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use gsgtrack_eval::io::Sequence;
use gsgtrack_eval::io::text::write_atomic;
use gsgtrack_eval::report::{
    EvalOptions, GroundTruthModel, Prediction, evaluate, model_from_mesh, summary_json,
    write_report,
};
use gsgtrack_eval::synth::mesh::Mesh;
use gsgtrack_eval::synth::read_model_points;
use gsgtrack_track::TrackerConfig;

use super::suite::{PairResult, ResolvedConfig, ResolvedSequence, ensure_sequence};
use super::table::num;
use crate::checkpoint::resumable;
use crate::error::{Context, Result};
use crate::prior::PriorChoice;
use crate::runner::{RunOptions, track_sequence};

pub(crate) fn pair_dir(out: &Path, config: &str, sequence: &str) -> PathBuf {
    out.join("runs").join(config).join(sequence)
}

pub(crate) fn read_result(path: &Path) -> Option<PairResult> {
    serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()
}

/// The pair's result if it is finished with this configuration.
pub(crate) fn finished(out: &Path, c: &ResolvedConfig, s: &ResolvedSequence) -> Option<PairResult> {
    read_result(&pair_dir(out, &c.name, &s.name).join("result.json"))
        .filter(|r| r.config_toml == c.toml)
}

pub(crate) fn ground_truth_model(s: &ResolvedSequence) -> Result<GroundTruthModel> {
    Ok(match &s.mesh {
        Some(m) => model_from_mesh(
            &Mesh::read(m).with_context(|| format!("cannot read {}", m.display()))?,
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
pub(crate) fn threads() -> usize {
    rayon::current_num_threads()
}

/// Tracks and evaluates one pair, writing its result last.
pub(crate) fn run_pair(out: &Path, c: &ResolvedConfig, s: &ResolvedSequence) -> Result<PairResult> {
    let t0 = Instant::now();
    ensure_sequence(s)?;
    let cfg = TrackerConfig::from_toml(&c.toml, &format!("config '{}'", c.name))?;
    let dir = pair_dir(out, &c.name, &s.name);
    let track = dir.join("track");
    // Continue an interrupted run; a checkpoint of another configuration (the
    // suite was edited) is set aside and the pair starts over.
    let prior: PriorChoice = s.spec.prior.parse()?;
    let resume = resumable(&cfg, &s.dir, &track, &prior);
    if !resume && track.exists() {
        std::fs::remove_dir_all(&track)
            .with_context(|| format!("cannot clear {}", track.display()))?;
    }
    let opts = RunOptions {
        prior,
        resume,
        ..RunOptions::default()
    };
    let run = track_sequence(&cfg, &s.dir, &track, &opts)?;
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
        pruner_scores: run.pruner_scores.clone(),
    };
    write_atomic(&dir.join("result.json"), &serde_json::to_string_pretty(&r)?)?;
    Ok(r)
}

/// Single-quoted for a POSIX shell.
pub(crate) fn sh_quote(s: &str) -> String {
    if !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "/._-+=:,@".contains(c))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

pub(crate) fn job_args(out: &Path, c: &str, s: &str) -> Vec<String> {
    let out = std::path::absolute(out).unwrap_or_else(|_| out.to_path_buf());
    vec![
        "ablate".into(),
        "--out".into(),
        out.display().to_string(),
        "--only".into(),
        format!("{c}/{s}"),
    ]
}

/// Runs the pairs as child processes, `jobs` at a time; returns the
/// failed pairs.
#[allow(clippy::too_many_arguments)]
pub(crate) fn run_children(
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
