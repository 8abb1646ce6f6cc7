//! Nonlinear least-squares optimisers with GTSAM-compatible parameters.
//!
//! Both optimisers update variables by right retraction
//! (`x <- x * exp(d)`), minimise `FactorGraph::error` and stop with GTSAM's
//! rules: after an iteration whose error decrease is at most
//! `relative_error_tol` relative or `absolute_error_tol` absolute, when the
//! error is at most `error_tol`, or after `max_iterations`.

mod gauss_newton;
mod levenberg_marquardt;
pub(crate) mod problem;

use std::ops::ControlFlow;
use std::time::Duration;

pub use gauss_newton::GaussNewton;
pub use levenberg_marquardt::{LevenbergMarquardt, LevenbergMarquardtParams};

use crate::{FactorGraph, GraphError, Values};

/// Stopping rules shared by the optimisers (GTSAM's
/// `NonlinearOptimizerParams` defaults).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NonlinearParams {
    /// Maximum number of iterations (100).
    pub max_iterations: usize,
    /// Stop when `(old - new) / old <= relative_error_tol` (1e-5).
    pub relative_error_tol: f64,
    /// Stop when `old - new <= absolute_error_tol` (1e-5).
    pub absolute_error_tol: f64,
    /// Stop when the error is at most this (0).
    pub error_tol: f64,
}

impl Default for NonlinearParams {
    fn default() -> Self {
        Self {
            max_iterations: 100,
            relative_error_tol: 1e-5,
            absolute_error_tol: 1e-5,
            error_tol: 0.0,
        }
    }
}

/// Why an optimisation stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Termination {
    /// The error decrease fell below `relative_error_tol`.
    RelativeDecrease,
    /// The error decrease fell below `absolute_error_tol`.
    AbsoluteDecrease,
    /// The error reached `error_tol`.
    ErrorTolerance,
    /// `max_iterations` was reached.
    MaxIterations,
    /// The iteration callback asked to stop.
    Callback,
    /// The error became non-finite.
    NonFinite,
    /// LM found no acceptable step below `lambda_upper_bound` (only reached
    /// when the tolerances are zero; otherwise a stalled error stops by
    /// `AbsoluteDecrease` first, as in GTSAM).
    NoImprovement,
}

/// One iteration, as passed to the callback and kept in the report.
#[derive(Clone, Debug, serde::Serialize)]
pub struct IterationInfo {
    /// Iteration number, from 1.
    pub iteration: usize,
    /// Error before the iteration.
    pub error_before: f64,
    /// Error after it.
    pub error: f64,
    /// Damping used for the accepted step (LM only).
    pub lambda: Option<f64>,
    /// Linear solves in this iteration (LM retries included).
    pub solves: usize,
    /// Euclidean norm of the accepted step.
    pub step_norm: f64,
}

/// Wall time spent in each phase.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct Timings {
    /// Planning the structure and the symbolic factorisation.
    pub setup: Duration,
    /// Evaluating factors and assembling `H`, `g`.
    pub linearize: Duration,
    /// Numeric factorisation and triangular solves.
    pub solve: Duration,
    /// Evaluating the error at trial points.
    pub error: Duration,
    /// Retracting the variables.
    pub retract: Duration,
    /// Everything.
    pub total: Duration,
}

/// What an optimisation did.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Report {
    /// Optimiser name.
    pub optimizer: &'static str,
    /// Linear solver name.
    pub linear_solver: &'static str,
    /// Error at the initial values.
    pub initial_error: f64,
    /// Error at the returned values.
    pub final_error: f64,
    /// Iterations performed (LM: accepted steps).
    pub iterations: usize,
    /// Why it stopped.
    pub termination: Termination,
    /// Scalar unknowns.
    pub unknowns: usize,
    /// Time per phase.
    pub timings: Timings,
    /// Every iteration.
    pub history: Vec<IterationInfo>,
}

/// Iteration callback; `ControlFlow::Break(())` stops the optimisation.
pub type Callback = Box<dyn FnMut(&IterationInfo) -> ControlFlow<()> + Send>;

/// An optimiser of factor graphs.
pub trait Optimizer {
    /// Minimises `graph.error` starting from `initial`; returns the final
    /// values and a report.
    fn optimize(
        &mut self,
        graph: &FactorGraph,
        initial: Values,
    ) -> Result<(Values, Report), GraphError>;
}

/// GTSAM's `checkConvergence`.
pub(crate) fn check_convergence(
    p: &NonlinearParams,
    current: f64,
    new: f64,
) -> Option<Termination> {
    if new <= p.error_tol {
        return Some(Termination::ErrorTolerance);
    }
    let absolute = current - new;
    let relative = absolute / current;
    if p.relative_error_tol > 0.0 && relative <= p.relative_error_tol {
        Some(Termination::RelativeDecrease)
    } else if absolute <= p.absolute_error_tol {
        Some(Termination::AbsoluteDecrease)
    } else {
        None
    }
}

pub(crate) fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}
