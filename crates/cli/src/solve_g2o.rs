//! `gsgtrack solve-g2o`.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::ValueEnum;
use gsgtrack_graph::g2o::G2oGraph;
use gsgtrack_graph::init::chordal_initialization;
use gsgtrack_graph::linear::SparseCholesky;
use gsgtrack_graph::optimizer::{
    GaussNewton, LevenbergMarquardt, LevenbergMarquardtParams, NonlinearParams, Optimizer, Report,
};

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
}

pub fn run(args: Args) -> Result<()> {
    // Linearisation and factorisation use the global pool (--threads).
    solve(&args, rayon::current_num_threads())
}

fn solve(args: &Args, threads: usize) -> Result<()> {
    let t_parse = Instant::now();
    let g2o = G2oGraph::read(&args.file)?;
    let (mut graph, file_values) = g2o.to_factor_graph()?;
    let parse_seconds = t_parse.elapsed().as_secs_f64();
    let anchor = if args.no_prior {
        None
    } else {
        Some(g2o.add_gtsam_prior(&mut graph, &file_values)?)
    };
    let file_error = graph.error(&file_values)?;
    let t_solve = Instant::now();
    let initial = match args.init {
        InitKind::File => file_values,
        InitKind::Chordal => {
            let anchor = anchor
                .map(|k| k.0)
                .or_else(|| g2o.fixed.first().copied())
                .or_else(|| g2o.vertices.iter().map(|v| v.0).min());
            let Some(anchor) = anchor else {
                bail!("graph has no vertices")
            };
            chordal_initialization(&g2o, anchor).context("chordal initialisation failed")?
        }
    };
    let init_seconds = t_solve.elapsed().as_secs_f64();
    let base = NonlinearParams {
        max_iterations: args.max_iterations,
        ..Default::default()
    };
    let solver = SparseCholesky::with_threads(threads);
    let (values, report): (_, Report) = match args.optimizer {
        OptimizerKind::Lm => {
            let params = LevenbergMarquardtParams {
                base,
                ..Default::default()
            };
            LevenbergMarquardt::with_solver(params, solver).optimize(&graph, initial)?
        }
        OptimizerKind::Gn => GaussNewton::with_solver(base, solver).optimize(&graph, initial)?,
    };
    let solve_seconds = t_solve.elapsed().as_secs_f64();
    if let Some(out) = &args.out {
        g2o.with_values(&values)?.write(out)?;
    }
    if args.json {
        let t = &report.timings;
        let obj = serde_json::json!({
            "file": args.file.display().to_string(),
            "optimizer": report.optimizer,
            "linear_solver": report.linear_solver,
            "init": format!("{:?}", args.init).to_lowercase(),
            "threads": threads,
            "poses": g2o.vertices.len(),
            "factors": graph.len(),
            "unknowns": report.unknowns,
            "file_error": file_error,
            "initial_error": report.initial_error,
            "final_error": report.final_error,
            "iterations": report.iterations,
            "termination": report.termination,
            "solve_seconds": solve_seconds,
            "parse_seconds": parse_seconds,
            "phase_seconds": {
                "init": init_seconds,
                "setup": t.setup.as_secs_f64(),
                "linearize": t.linearize.as_secs_f64(),
                "solve": t.solve.as_secs_f64(),
                "error": t.error.as_secs_f64(),
                "retract": t.retract.as_secs_f64(),
            },
        });
        println!("{obj}");
    } else {
        println!(
            "{}: {} poses, {} factors, {} unknowns",
            args.file.display(),
            g2o.vertices.len(),
            graph.len(),
            report.unknowns
        );
        println!(
            "optimizer      {} ({}, {threads} threads)",
            report.optimizer, report.linear_solver
        );
        if !matches!(args.init, InitKind::File) {
            println!("file error     {file_error:.9}");
        }
        println!("initial error  {:.9}", report.initial_error);
        println!("final error    {:.9}", report.final_error);
        println!(
            "iterations     {} ({:?})",
            report.iterations, report.termination
        );
        println!("solve time     {solve_seconds:.4} s (parsing {parse_seconds:.4} s excluded)");
        if let Some(out) = &args.out {
            println!("wrote          {}", out.display());
        }
    }
    Ok(())
}
