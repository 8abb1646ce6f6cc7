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

/// The Gauss-Newton system of a graph at one linearisation point, dense:
/// what the optimisers assemble and solve, for inspection and for checks
/// against other solvers (GTSAM's `GaussianFactorGraph::hessian`).
///
/// With `J` the whitened Jacobian (right perturbations `x <- x exp(d)`,
/// each robust factor's rows scaled by `sqrt(w)`) and `r` the whitened
/// residual, `hessian = J^T J` and `gradient = J^T r`; the Gauss-Newton
/// step solves `hessian * d = -gradient`. GTSAM's `(H, eta)` is
/// `(hessian, -gradient)` in its own tangent order.
#[derive(Clone, Debug)]
pub struct LinearSystem {
    /// The free variables, in the order of the [`Values`] (fixed keys and
    /// variables no factor touches are left out).
    pub keys: Vec<crate::Key>,
    /// First row of each key's block, plus the total at the end.
    pub offsets: Vec<usize>,
    /// `J^T J`, symmetric.
    pub hessian: nalgebra::DMatrix<f64>,
    /// `J^T r`.
    pub gradient: nalgebra::DVector<f64>,
    /// The linear model's error at a zero step, `sum_f 0.5 w_f |r_f|^2`
    /// (equal to the graph's error without robust losses).
    pub linear_error: f64,
}

impl FactorGraph {
    /// Linearises the graph at `values` exactly as the optimisers do (the
    /// same parallel assembly), with the blocks in values order.
    pub fn linearize(&self, values: &Values) -> Result<LinearSystem, GraphError> {
        let mut solver = crate::linear::DenseCholesky;
        let mut problem = problem::Problem::new(self, values, &mut solver)?;
        let linear_error = problem.linearize(self, values)?;
        let st = problem.h.structure();
        Ok(LinearSystem {
            keys: st.keys.clone(),
            offsets: st.offsets.clone(),
            hessian: problem.h.to_dense(),
            gradient: nalgebra::DVector::from_column_slice(&problem.g),
            linear_error,
        })
    }
}
