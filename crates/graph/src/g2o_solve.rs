//! A g2o file solved end to end, as `gsgtrack solve-g2o` and the GTSAM
//! cross-check do it: read, add GTSAM's prior, choose the initial values,
//! optimise, optionally write the result, and report the errors and the
//! time of each phase.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::GraphError;
use crate::g2o::{G2oError, G2oGraph, G2oReadOptions};
use crate::init::chordal_initialization;
use crate::linear::SparseCholesky;
use crate::optimizer::{
    GaussNewton, LevenbergMarquardt, LevenbergMarquardtParams, NonlinearParams, Optimizer,
    Termination,
};

/// The optimiser of [`solve_g2o_file`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum G2oOptimizer {
    /// Levenberg-Marquardt (GTSAM's defaults).
    #[default]
    Lm,
    /// Gauss-Newton (GTSAM's defaults).
    Gn,
}

/// The initial values of [`solve_g2o_file`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum G2oInit {
    /// The vertex poses in the file (as GTSAM's examples).
    #[default]
    File,
    /// Chordal relaxation from the edges only: rotations first, then
    /// translations (avoids the poor local minima of odometry starts).
    Chordal,
}

/// Options of [`solve_g2o_file`].
#[derive(Clone, Debug, PartialEq)]
pub struct G2oSolveOptions {
    /// Optimiser.
    pub optimizer: G2oOptimizer,
    /// Initial values.
    pub init: G2oInit,
    /// Iteration limit.
    pub max_iterations: usize,
    /// Add the prior GTSAM's g2o examples use (on the smallest vertex id,
    /// at its initial value); without it, a `FIX` line or nothing fixes
    /// the gauge.
    pub gtsam_prior: bool,
    /// Threads of the sparse Cholesky factorisation.
    pub threads: usize,
    /// Write the optimised graph here (g2o, atomically).
    pub out: Option<PathBuf>,
    /// How the file is read (information that is not positive definite).
    pub read: G2oReadOptions,
}

impl Default for G2oSolveOptions {
    fn default() -> Self {
        Self {
            optimizer: G2oOptimizer::Lm,
            init: G2oInit::File,
            max_iterations: 100,
            gtsam_prior: true,
            threads: rayon::current_num_threads(),
            out: None,
            read: G2oReadOptions::default(),
        }
    }
}

/// Seconds spent in each phase of a solve.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct G2oPhaseSeconds {
    /// Initial values (0 for the file's).
    pub init: f64,
    /// The optimiser's setup (ordering, symbolic factorisation).
    pub setup: f64,
    /// Linearisation.
    pub linearize: f64,
    /// Linear solves.
    pub solve: f64,
    /// Error evaluations.
    pub error: f64,
    /// Retractions.
    pub retract: f64,
}

/// What [`solve_g2o_file`] reports (`gsgtrack solve-g2o --json`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct G2oSolveSummary {
    /// The file solved.
    pub file: String,
    /// Optimiser name.
    pub optimizer: &'static str,
    /// Linear solver name.
    pub linear_solver: &'static str,
    /// Initial values used.
    pub init: G2oInit,
    /// Threads of the factorisation.
    pub threads: usize,
    /// Vertices.
    pub poses: usize,
    /// Vertices without a `VERTEX` line, initialised by chaining the edges
    /// (GTSAM's rule for edge-only files).
    pub chained_vertices: usize,
    /// Lines whose information matrix was replaced by the nearest
    /// positive-definite one.
    pub adjusted_information: Vec<usize>,
    /// Factors (edges plus the prior).
    pub factors: usize,
    /// Scalar unknowns.
    pub unknowns: usize,
    /// GTSAM's error at the file's poses.
    pub file_error: f64,
    /// Error at the initial values.
    pub initial_error: f64,
    /// Error at the result.
    pub final_error: f64,
    /// Iterations (LM: accepted steps).
    pub iterations: usize,
    /// Why it stopped.
    pub termination: Termination,
    /// Initial values plus optimisation, seconds (parsing excluded).
    pub solve_seconds: f64,
    /// Reading and building the graph, seconds.
    pub parse_seconds: f64,
    /// The solve's phases.
    pub phase_seconds: G2oPhaseSeconds,
}

/// The report `gsgtrack solve-g2o` prints: sizes, optimiser, the errors
/// (initial and final, GTSAM's definition), iterations and times.
impl std::fmt::Display for G2oSolveSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let s = self;
        writeln!(
            f,
            "{}: {} poses, {} factors, {} unknowns",
            s.file, s.poses, s.factors, s.unknowns
        )?;
        writeln!(
            f,
            "optimizer      {} ({}, {} threads)",
            s.optimizer, s.linear_solver, s.threads
        )?;
        if s.init != G2oInit::File {
            writeln!(f, "file error     {:.9}", s.file_error)?;
        }
        if s.chained_vertices > 0 {
            writeln!(
                f,
                "chained        {} vertices without a VERTEX line (initial values from the edges)",
                s.chained_vertices
            )?;
        }
        if !s.adjusted_information.is_empty() {
            let lines: Vec<String> = s
                .adjusted_information
                .iter()
                .map(|l| l.to_string())
                .collect();
            writeln!(
                f,
                "information    nearest positive-definite matrix on line(s) {}",
                lines.join(", ")
            )?;
        }
        writeln!(f, "initial error  {:.9}", s.initial_error)?;
        writeln!(f, "final error    {:.9}", s.final_error)?;
        writeln!(f, "iterations     {} ({:?})", s.iterations, s.termination)?;
        write!(
            f,
            "solve time     {:.4} s (parsing {:.4} s excluded)",
            s.solve_seconds, s.parse_seconds
        )
    }
}

/// Why [`solve_g2o_file`] failed.
#[derive(Debug, thiserror::Error)]
pub enum G2oSolveError {
    /// The file could not be read, parsed or written.
    #[error(transparent)]
    File(#[from] G2oError),
    /// The optimisation failed.
    #[error(transparent)]
    Solve(#[from] GraphError),
    /// The chordal initialisation failed.
    #[error("chordal initialisation failed: {0}")]
    Chordal(GraphError),
    /// There is no vertex to anchor the chordal initialisation.
    #[error("{0}: the graph has no vertices")]
    NoVertices(String),
}

/// Reads the g2o file at `path` and optimises it under `opts`; the error
/// is GTSAM's `graph.error` (0.5 x the sum of squared whitened residuals).
pub fn solve_g2o_file(
    path: &Path,
    opts: &G2oSolveOptions,
) -> Result<G2oSolveSummary, G2oSolveError> {
    let t_parse = Instant::now();
    let g2o = G2oGraph::read_with(path, &opts.read)?;
    let (mut graph, file_values) = g2o.to_factor_graph()?;
    let parse_seconds = t_parse.elapsed().as_secs_f64();
    let anchor = if opts.gtsam_prior {
        Some(g2o.add_gtsam_prior(&mut graph, &file_values)?)
    } else {
        None
    };
    let file_error = graph.error(&file_values)?;
    let t_solve = Instant::now();
    let initial = match opts.init {
        G2oInit::File => file_values,
        G2oInit::Chordal => {
            let anchor = anchor
                .map(|k| k.0)
                .or_else(|| g2o.fixed.first().copied())
                .or_else(|| g2o.vertices.iter().map(|v| v.0).min())
                .ok_or_else(|| G2oSolveError::NoVertices(path.display().to_string()))?;
            chordal_initialization(&g2o, anchor).map_err(G2oSolveError::Chordal)?
        }
    };
    let init_seconds = t_solve.elapsed().as_secs_f64();
    let base = NonlinearParams {
        max_iterations: opts.max_iterations,
        ..Default::default()
    };
    let solver = SparseCholesky::with_threads(opts.threads);
    let (values, report) = match opts.optimizer {
        G2oOptimizer::Lm => {
            let params = LevenbergMarquardtParams {
                base,
                ..Default::default()
            };
            LevenbergMarquardt::with_solver(params, solver).optimize(&graph, initial)?
        }
        G2oOptimizer::Gn => GaussNewton::with_solver(base, solver).optimize(&graph, initial)?,
    };
    let solve_seconds = t_solve.elapsed().as_secs_f64();
    if let Some(out) = &opts.out {
        g2o.with_values(&values)?.write(out)?;
    }
    let t = &report.timings;
    Ok(G2oSolveSummary {
        file: path.display().to_string(),
        optimizer: report.optimizer,
        linear_solver: report.linear_solver,
        init: opts.init,
        threads: opts.threads,
        poses: g2o.vertices.len(),
        chained_vertices: g2o.chained.len(),
        adjusted_information: g2o.adjusted.clone(),
        factors: graph.len(),
        unknowns: report.unknowns,
        file_error,
        initial_error: report.initial_error,
        final_error: report.final_error,
        iterations: report.iterations,
        termination: report.termination,
        solve_seconds,
        parse_seconds,
        phase_seconds: G2oPhaseSeconds {
            init: init_seconds,
            setup: t.setup.as_secs_f64(),
            linearize: t.linearize.as_secs_f64(),
            solve: t.solve.as_secs_f64(),
            error: t.error.as_secs_f64(),
            retract: t.retract.as_secs_f64(),
        },
    })
}
