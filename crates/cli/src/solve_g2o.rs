//! `gsgtrack solve-g2o`.

use std::path::PathBuf;

use anyhow::Result;
use clap::ValueEnum;
use gsgtrack_graph::g2o::G2oReadOptions;
use gsgtrack_graph::g2o_solve::{G2oInit, G2oOptimizer, G2oSolveOptions, solve_g2o_file};

/// Optimiser choice.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum OptimizerKind {
    /// Levenberg-Marquardt (GTSAM's defaults).
    Lm,
    /// Gauss-Newton (GTSAM's defaults).
    Gn,
}

/// Initial values.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum InitKind {
    /// The vertex poses in the file (as GTSAM's examples).
    File,
    /// Chordal relaxation: rotations first, then translations, from the
    /// edges only; avoids the poor local minima of odometry starts.
    Chordal,
}

/// Optimise a g2o pose graph.
///
/// Reads VERTEX_SE2 / EDGE_SE2 / VERTEX_SE3:QUAT / EDGE_SE3:QUAT / FIX
/// lines, adds the prior GTSAM's g2o examples use (on the smallest vertex
/// id, at its initial value; variances 1e-4 translation and 1e-6 rotation
/// in 3D, [1e-6, 1e-6, 1e-8] in 2D) and optimises. The error reported is
/// GTSAM's graph.error: 0.5 * sum of squared whitened residuals.
///
/// As GTSAM's readG2o, vertices may stand anywhere in the file, and a
/// vertex without a VERTEX line (edge-only files) starts where the edges
/// chain it: an edge's missing source at the identity, its missing target
/// at source * measurement, in file order.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The g2o file.
    file: PathBuf,
    /// Optimiser.
    #[arg(long, value_enum, default_value_t = OptimizerKind::Lm)]
    optimizer: OptimizerKind,
    /// Initial values.
    #[arg(long, value_enum, default_value_t = InitKind::File)]
    init: InitKind,
    /// Write the optimised graph here (g2o, written atomically).
    #[arg(long, value_name = "OUT.g2o")]
    out: Option<PathBuf>,
    /// Print one JSON object (initial_error, final_error, iterations,
    /// solve_seconds, ...) instead of text.
    #[arg(long)]
    json: bool,
    /// Maximum iterations.
    #[arg(long, default_value_t = 100)]
    max_iterations: usize,
    /// Do not add the GTSAM-style prior (then fix a vertex with FIX, or the
    /// problem has a free gauge).
    #[arg(long)]
    no_prior: bool,
    /// Accept information matrices that are not positive definite, each
    /// replaced by the nearest positive-definite matrix (eigenvalues raised
    /// to 1e-9 of the largest); without it such a file is refused, naming
    /// the line.
    #[arg(long)]
    nearest_pd_information: bool,
}

pub fn run(args: Args) -> Result<()> {
    let opts = G2oSolveOptions {
        optimizer: match args.optimizer {
            OptimizerKind::Lm => G2oOptimizer::Lm,
            OptimizerKind::Gn => G2oOptimizer::Gn,
        },
        init: match args.init {
            InitKind::File => G2oInit::File,
            InitKind::Chordal => G2oInit::Chordal,
        },
        max_iterations: args.max_iterations,
        gtsam_prior: !args.no_prior,
        // Linearisation and factorisation use the global pool (--threads).
        threads: rayon::current_num_threads(),
        out: args.out.clone(),
        read: G2oReadOptions {
            nearest_positive_definite: args.nearest_pd_information,
        },
    };
    let s = solve_g2o_file(&args.file, &opts)?;
    if args.json {
        println!("{}", serde_json::to_string(&s)?);
        return Ok(());
    }
    println!("{s}");
    if let Some(out) = &args.out {
        println!("wrote          {}", out.display());
    }
    Ok(())
}
