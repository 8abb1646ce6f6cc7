//! The ablation framework behind `gsgtrack ablate`: a TOML suite of (configuration, sequence) pairs run,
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

mod pairs;
mod suite;
mod table;

use std::path::Path;

use gsgtrack_eval::io::text::write_atomic;

use crate::error::{Context, Result, bail};
use pairs::{finished, job_args, run_children, run_pair, sh_quote, threads};
use suite::{Suite, ensure_sequence, load_suite, read_sweep};
use table::{num, tabulate};

/// Tabulates the results already in the sweep folder `dir` (no runs).
pub fn merge(dir: &Path) -> Result<()> {
    tabulate(dir, &read_sweep(dir)?, 0)
}

/// Runs the pair `only` (`CONFIG/SEQUENCE`) of the sweep in `out`, in this
/// process, unless it is finished (or `force`). It reads the suite as
/// resolved when the sweep started (`out/suite.json`).
pub fn run_only(out: &Path, only: &str, force: bool) -> Result<()> {
    let suite = read_sweep(out)?;
    let (cn, sn) = only
        .split_once('/')
        .with_context(|| format!("--only takes CONFIG/SEQUENCE, got '{only}'"))?;
    let c = named(&suite.configs, cn, "config", |c| &c.name)?;
    let s = named(&suite.sequences, sn, "sequence", |s| &s.name)?;
    if !force && let Some(r) = finished(out, c, s) {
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
    Ok(())
}

/// The item of `items` called `name`, or an error listing the names there
/// are (`kind` says what they are).
fn named<'a, T>(
    items: &'a [T],
    name: &str,
    kind: &str,
    name_of: impl Fn(&T) -> &String,
) -> Result<&'a T> {
    items.iter().find(|x| name_of(x) == name).with_context(|| {
        let all: Vec<&str> = items.iter().map(|x| name_of(x).as_str()).collect();
        format!(
            "no {kind} '{name}' in the suite (it has {})",
            all.join(", ")
        )
    })
}

/// A sweep started: the resolved suite (written to `OUT/suite.json`) and
/// the pairs still to run.
pub struct Sweep {
    suite: Suite,
    todo: Vec<(String, String)>,
    done: usize,
}

impl Sweep {
    /// Resolves the suite file at `suite_path` for the sweep folder `out`,
    /// with `overrides` (`--set KEY=VALUE`) applied to every configuration,
    /// writes `out/suite.json` and finds the unfinished pairs.
    pub fn start(suite_path: &Path, out: &Path, overrides: &[String]) -> Result<Self> {
        let suite = load_suite(suite_path, out, overrides)?;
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
        Ok(Self { suite, todo, done })
    }

    /// The unfinished pairs, `(config, sequence)`.
    pub fn todo(&self) -> &[(String, String)] {
        &self.todo
    }

    /// Pairs already finished.
    pub fn done(&self) -> usize {
        self.done
    }

    /// Prints one shell command per unfinished pair (`exe ablate --out OUT
    /// --only CONFIG/SEQUENCE`), for GNU parallel or a job array.
    pub fn emit_jobs(&self, exe: &Path, out: &Path) {
        for (c, s) in &self.todo {
            let mut line = sh_quote(&exe.display().to_string());
            for arg in job_args(out, c, s) {
                line.push(' ');
                line.push_str(&sh_quote(&arg));
            }
            println!("{line}");
        }
        eprintln!(
            "{} job(s) ({} pair(s) already finished); afterwards: gsgtrack ablate --merge {}",
            self.todo.len(),
            self.done,
            sh_quote(&out.display().to_string())
        );
    }

    /// Synthesises the sequences, runs the unfinished pairs as child
    /// processes of `exe` (`jobs` at a time, the worker threads shared
    /// among them) and tabulates the sweep. Failed pairs do not stop the
    /// others; they are named in the error at the end.
    pub fn run(&self, exe: &Path, out: &Path, jobs: usize) -> Result<()> {
        if jobs == 0 {
            bail!("--jobs must be at least 1");
        }
        // Sequences first, once each, so parallel jobs never race to make them.
        for s in &self.suite.sequences {
            if s.spec.preset.is_some() && !s.dir.is_dir() {
                eprintln!("ablate: synthesising sequence '{}' ...", s.name);
            }
            ensure_sequence(s).with_context(|| format!("sequence '{}'", s.name))?;
        }
        let total = self.todo.len() + self.done;
        eprintln!(
            "ablate: {} pair(s), {} already finished, {} to run, {} at a time",
            total,
            self.done,
            self.todo.len(),
            jobs
        );
        let per_job = (threads() / jobs).max(1);
        let failures = run_children(exe, out, &self.todo, jobs, per_job, self.done, total)?;
        tabulate(out, &self.suite, jobs)?;
        if !failures.is_empty() {
            bail!(
                "{} pair(s) failed: {} (see their log.txt; run again to retry them)",
                failures.len(),
                failures.join(", ")
            );
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::pairs::sh_quote;
    use super::suite::deep_merge;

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
