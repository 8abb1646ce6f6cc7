//! `gsgtrack ablate`: the flags of the ablation framework
//! (`gsgtrack_pipeline::ablate`, whose module documentation describes
//! suites, pairs and the sweep folder's layout).

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use gsgtrack_pipeline::ablate;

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

pub fn run(a: Args) -> Result<()> {
    if let Some(dir) = &a.merge {
        return Ok(ablate::merge(dir)?);
    }
    if a.jobs == 0 {
        bail!("--jobs must be at least 1");
    }
    let Some(out) = &a.out else {
        bail!("give --out");
    };
    if let Some(only) = &a.only {
        return Ok(ablate::run_only(out, only, a.force)?);
    }
    let Some(suite_path) = &a.suite else {
        bail!("give --suite (or --merge DIR, or --only with --out)");
    };
    let sweep = ablate::Sweep::start(suite_path, out, &a.set.set)?;
    let exe = std::env::current_exe().context("cannot find the gsgtrack executable")?;
    if a.emit_jobs {
        sweep.emit_jobs(&exe, out);
        return Ok(());
    }
    Ok(sweep.run(&exe, out, a.jobs)?)
}
