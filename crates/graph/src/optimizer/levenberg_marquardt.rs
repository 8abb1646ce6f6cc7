//! Levenberg-Marquardt with GTSAM's damping schedule.

use std::ops::ControlFlow;
use std::time::Instant;

use super::problem::Problem;
use super::{
    Callback, IterationInfo, NonlinearParams, Optimizer, Report, Termination, Timings,
    check_convergence, norm,
};
use crate::linear::{LinearSolver, SparseCholesky};
use crate::{FactorGraph, GraphError, Values};

/// Parameters of [`LevenbergMarquardt`]; the defaults are GTSAM 4.3's
/// `LevenbergMarquardtParams`.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LevenbergMarquardtParams {
    /// Stopping rules.
    pub base: NonlinearParams,
    /// Initial damping (1e-5).
    pub lambda_initial: f64,
    /// Factor by which damping grows after a rejected step and shrinks
    /// after an accepted one (10).
    pub lambda_factor: f64,
    /// Give up the iteration when damping reaches this (1e5).
    pub lambda_upper_bound: f64,
    /// Damping never falls below this (0).
    pub lambda_lower_bound: f64,
    /// Accept a step when actual / predicted decrease exceeds this (1e-3).
    pub min_model_fidelity: f64,
    /// Damp with `lambda * clamp(diag(H))` instead of `lambda * I` (false).
    pub diagonal_damping: bool,
    /// Lower clamp of `diag(H)` for diagonal damping (1e-6).
    pub min_diagonal: f64,
    /// Upper clamp of `diag(H)` for diagonal damping (1e32).
    pub max_diagonal: f64,
    /// Multiply/divide damping by the fixed `lambda_factor` (true);
    /// otherwise use Nielsen's schedule as GTSAM does.
    pub use_fixed_lambda_factor: bool,
}

impl Default for LevenbergMarquardtParams {
    fn default() -> Self {
        Self {
            base: NonlinearParams::default(),
            lambda_initial: 1e-5,
            lambda_factor: 10.0,
            lambda_upper_bound: 1e5,
            lambda_lower_bound: 0.0,
            min_model_fidelity: 1e-3,
            diagonal_damping: false,
            min_diagonal: 1e-6,
            max_diagonal: 1e32,
            use_fixed_lambda_factor: true,
        }
    }
}

/// Levenberg-Marquardt following GTSAM's `LevenbergMarquardtOptimizer`:
/// solve `(H + lambda D) d = -g`, accept the step when the ratio of actual
/// to linearly predicted error decrease exceeds `min_model_fidelity`
/// (then divide `lambda`), otherwise multiply `lambda` and retry, up to
/// `lambda_upper_bound`. A failed factorisation counts as a rejected step.
pub struct LevenbergMarquardt<S: LinearSolver = SparseCholesky> {
    /// Parameters.
    pub params: LevenbergMarquardtParams,
    solver: S,
    callback: Option<Callback>,
}

impl LevenbergMarquardt<SparseCholesky> {
    /// With GTSAM's default parameters and a single-threaded sparse Cholesky.
    pub fn new() -> Self {
        Self::with_solver(LevenbergMarquardtParams::default(), SparseCholesky::new())
    }
}

impl Default for LevenbergMarquardt<SparseCholesky> {
    fn default() -> Self {
        Self::new()
    }
}

impl<S: LinearSolver> LevenbergMarquardt<S> {
    /// With explicit parameters and linear solver.
    pub fn with_solver(params: LevenbergMarquardtParams, solver: S) -> Self {
        Self {
            params,
            solver,
            callback: None,
        }
    }

    /// Calls `f` after every accepted step.
    pub fn with_callback(
        mut self,
        f: impl FnMut(&IterationInfo) -> ControlFlow<()> + Send + 'static,
    ) -> Self {
        self.callback = Some(Box::new(f));
        self
    }
}

impl<S: LinearSolver> Optimizer for LevenbergMarquardt<S> {
    fn optimize(
        &mut self,
        graph: &FactorGraph,
        initial: Values,
    ) -> Result<(Values, Report), GraphError> {
        let p = self.params.clone();
        let start = Instant::now();
        let mut t = Timings::default();
        let mut problem = Problem::new(graph, &initial, &mut self.solver)?;
        self.solver.analyze(&problem.h)?;
        let mut damped = problem.h.clone();
        let positions = problem.positions();
        t.setup = start.elapsed();
        let t0 = Instant::now();
        let initial_error: f64 = graph.factor_errors_at(&initial, &positions)?.iter().sum();
        t.error += t0.elapsed();

        let mut values = initial;
        let mut error = initial_error;
        let mut lambda = p.lambda_initial;
        let mut current_factor = p.lambda_factor;
        let mut history: Vec<IterationInfo> = Vec::new();
        let mut termination = Termination::MaxIterations;
        if error <= p.base.error_tol {
            termination = Termination::ErrorTolerance;
        }
        let mut stop_requested = false;
        while termination == Termination::MaxIterations && history.len() < p.base.max_iterations {
            let current = error;
            let iterations_before = history.len();
            let t0 = Instant::now();
            let lin0 = problem.linearize(graph, &values)?;
            t.linearize += t0.elapsed();
            let rhs: Vec<f64> = problem.g.iter().map(|v| -v).collect();
            let diag = problem.h.diagonal();
            let mut solves = 0;
            // Inner loop: try damping values until a step is accepted or
            // there is no point in trying larger ones.
            loop {
                solves += 1;
                let t0 = Instant::now();
                damped.values_mut().copy_from_slice(problem.h.values());
                let d: Vec<f64> = if p.diagonal_damping {
                    diag.iter()
                        .map(|&h| lambda * h.clamp(p.min_diagonal, p.max_diagonal))
                        .collect()
                } else {
                    vec![lambda; diag.len()]
                };
                damped.add_diagonal(&d);
                let solved = self.solver.solve(&damped, &rhs);
                t.solve += t0.elapsed();
                let mut accepted = None;
                let mut stop_searching = false;
                if let Ok(delta) = solved {
                    // Predicted decrease of the linearised (for robust
                    // factors: reweighted) system, GTSAM's
                    // `linear.error(0) - linear.error(delta)`:
                    // -(g.d + d.H.d / 2), where (H + D) d = -g gives
                    // d.H.d = -g.d - d.D.d, hence (d.D.d - g.d) / 2.
                    let gd: f64 = problem.g.iter().zip(&delta).map(|(a, b)| a * b).sum();
                    let ddd: f64 = d.iter().zip(&delta).map(|(a, b)| a * b * b).sum();
                    let lin_change = 0.5 * (ddd - gd);
                    if lin_change >= 0.0 {
                        let t0 = Instant::now();
                        let trial = problem.retract(&values, &delta);
                        t.retract += t0.elapsed();
                        let t0 = Instant::now();
                        let trial_error: f64 =
                            graph.factor_errors_at(&trial, &positions)?.iter().sum();
                        t.error += t0.elapsed();
                        let cost_change = current - trial_error;
                        let (success, fidelity) = if lin_change > f64::EPSILON * lin0 {
                            let fidelity = cost_change / lin_change;
                            (fidelity > p.min_model_fidelity, fidelity)
                        } else {
                            (true, 1.0)
                        };
                        if cost_change.abs() < p.base.relative_error_tol * current {
                            stop_searching = true;
                        }
                        if success && trial_error.is_finite() {
                            accepted = Some((trial, trial_error, norm(&delta), fidelity));
                        }
                    }
                }
                if let Some((trial, trial_error, step_norm, fidelity)) = accepted {
                    let info = IterationInfo {
                        iteration: history.len() + 1,
                        error_before: current,
                        error: trial_error,
                        lambda: Some(lambda),
                        solves,
                        step_norm,
                    };
                    values = trial;
                    error = trial_error;
                    // GTSAM's decreaseLambda.
                    if p.use_fixed_lambda_factor {
                        lambda /= p.lambda_factor;
                    } else {
                        lambda *= (1.0f64 / 3.0).max(1.0 - (2.0 * fidelity - 1.0).powi(3));
                        current_factor = p.lambda_factor;
                    }
                    lambda = lambda.max(p.lambda_lower_bound);
                    stop_requested = self
                        .callback
                        .as_mut()
                        .is_some_and(|cb| cb(&info).is_break());
                    history.push(info);
                    break;
                } else if !stop_searching {
                    // GTSAM's increaseLambda.
                    if p.use_fixed_lambda_factor {
                        lambda *= p.lambda_factor;
                    } else {
                        lambda *= current_factor;
                        current_factor *= 2.0;
                    }
                    if lambda >= p.lambda_upper_bound {
                        break;
                    }
                } else {
                    break;
                }
            }
            let improved = history.len() > iterations_before;
            if !current.is_finite() || !error.is_finite() {
                termination = Termination::NonFinite;
            } else if let Some(c) = check_convergence(&p.base, current, error) {
                termination = c;
            } else if stop_requested {
                termination = Termination::Callback;
            } else if !improved {
                termination = Termination::NoImprovement;
            }
        }
        t.total = start.elapsed();
        let report = Report {
            optimizer: "levenberg-marquardt",
            linear_solver: self.solver.name(),
            initial_error,
            final_error: error,
            iterations: history.len(),
            termination,
            unknowns: problem.n(),
            timings: t,
            history,
        };
        Ok((values, report))
    }
}
