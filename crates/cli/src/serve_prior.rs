//! `gsgtrack serve-prior`.

use std::path::PathBuf;

use anyhow::Result;
use gsgtrack_eval::io::Sequence;
use gsgtrack_pipeline::PriorChoice;

use crate::run::{SetArg, load_config};

/// Arguments of the subcommand (its help text is on `Command` in main.rs).
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The sequence whose ground truth (depth/, annotated_poses/) the
    /// simulated prior is made from; its frames are numbered as the
    /// tracker's (e.g. the frames of a video made from it).
    #[arg(long)]
    seq: PathBuf,
    /// Tracker configuration (its prior.simulated profile and seed).
    #[arg(long)]
    config: Option<PathBuf>,
    #[command(flatten)]
    set: SetArg,
}

pub fn run(a: Args) -> Result<()> {
    let cfg = load_config(a.config.as_deref(), &a.set)?;
    let seq = Sequence::open(&a.seq)?;
    let mut prior = PriorChoice::Simulated.build(&seq, &cfg)?;
    let name = format!("simulated prior of {}", a.seq.display());
    let n = gsgtrack_track::prior::serve(
        prior.as_mut(),
        &name,
        std::io::stdin().lock(),
        std::io::stdout().lock(),
    )?;
    eprintln!("serve-prior: {n} pairs served");
    Ok(())
}
