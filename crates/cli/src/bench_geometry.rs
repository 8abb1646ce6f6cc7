//! `gsgtrack bench structure` and `gsgtrack bench pnp`: the structure
//! graph's geometric optimisation (Schur complement against a plain sparse
//! Cholesky of the same problem) and PnP-RANSAC (against OpenCV through
//! Python when a peer is available), each as ratios measured in one run.

use std::path::PathBuf;

use anyhow::{Result, bail};
use gsgtrack_structure::testing::geometric_bench_table;

use crate::bench::parse_size;

/// Options of `bench structure`.
#[derive(clap::Args, Debug)]
pub struct StructureArgs {
    /// Edge counts (each edge joins the current node to one reference).
    #[arg(long, value_delimiter = ',', default_value = "1,3,5")]
    edges: Vec<usize>,
    /// Depth-variable resolutions as WIDTHxHEIGHT (the node crops are
    /// twice as large, sampled with stride 2).
    #[arg(long, value_delimiter = ',', default_value = "64x48,128x96")]
    resolutions: Vec<String>,
    /// Timed repetitions (the median is reported).
    #[arg(long, default_value_t = 3)]
    repeat: usize,
    /// Gauss-Newton iterations per optimisation (fixed, so that both
    /// solvers do the same work).
    #[arg(long, default_value_t = 10)]
    iterations: usize,
}

/// Options of `bench pnp`.
#[derive(clap::Args, Debug)]
pub struct PnpArgs {
    /// A PnP case in the oracle format (points_obj, pixels, K).
    #[arg(long, default_value = "tests/fixtures/geometry/pnp_case3.json")]
    case: PathBuf,
    /// Timed repetitions (the median is reported).
    #[arg(long, default_value_t = 11)]
    repeat: usize,
    /// Python with `cv2` for the OpenCV peer (default: $GSGTRACK_PYTHON,
    /// then python3); the peer is skipped, with a note, if it cannot run.
    #[arg(long)]
    python: Option<String>,
}

pub fn structure(a: StructureArgs) -> Result<()> {
    println!(
        "Geometric optimisation, {} Gauss-Newton iterations, median of {} runs, {} threads.",
        a.iterations,
        a.repeat,
        rayon::current_num_threads()
    );
    println!();
    if a.edges.contains(&0) {
        bail!("--edges must be at least 1");
    }
    let resolutions = a
        .resolutions
        .iter()
        .map(|r| parse_size(r))
        .collect::<Result<Vec<_>>>()?;
    print!(
        "{}",
        geometric_bench_table(&a.edges, &resolutions, a.iterations, a.repeat)?
    );
    Ok(())
}

pub fn pnp(a: PnpArgs) -> Result<()> {
    let python = a
        .python
        .or_else(|| std::env::var("GSGTRACK_PYTHON").ok())
        .unwrap_or_else(|| "python3".into());
    let b = gsgtrack_pipeline::bench_pnp::bench_pnp(&a.case, a.repeat, &python)?;
    println!(
        "PnP-RANSAC on {} matches ({}), 8 px, confidence 0.999, median of {} runs.",
        b.matches,
        a.case.display(),
        b.repeat
    );
    println!();
    print!("{}", gsgtrack_pipeline::bench_pnp::pnp_bench_table(&b));
    if let Some(note) = &b.peer_note {
        eprintln!("note: {note}");
    }
    Ok(())
}
