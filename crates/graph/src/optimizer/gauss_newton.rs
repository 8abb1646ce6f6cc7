//! Gauss-Newton.

use std::ops::ControlFlow;
use std::time::Instant;

use super::problem::Problem;
use super::{
    Callback, IterationInfo, NonlinearParams, Optimizer, Report, Termination, Timings,
    check_convergence, norm,
};
use crate::linear::{LinearSolver, SparseCholesky};
use crate::{FactorGraph, GraphError, Values};

/// Gauss-Newton: `x <- x * exp(d)` with `H d = -g`, as GTSAM's
/// `GaussNewtonOptimizer`. A singular system is an error.
pub struct GaussNewton<S: LinearSolver = SparseCholesky> {
    /// Stopping rules.
    pub params: NonlinearParams,
    solver: S,
    callback: Option<Callback>,
}

impl GaussNewton<SparseCholesky> {
    /// With GTSAM's default parameters and a single-threaded sparse Cholesky.
    pub fn new() -> Self {
        Self::with_solver(NonlinearParams::default(), SparseCholesky::new())
    }
}

impl Default for GaussNewton<SparseCholesky> {
    fn default() -> Self {
        Self::new()
    }
}

impl<S: LinearSolver> GaussNewton<S> {
    /// With explicit parameters and linear solver.
    pub fn with_solver(params: NonlinearParams, solver: S) -> Self {
        Self {
            params,
            solver,
            callback: None,
        }
    }

    /// Calls `f` after every iteration.
    pub fn with_callback(
        mut self,
        f: impl FnMut(&IterationInfo) -> ControlFlow<()> + Send + 'static,
    ) -> Self {
        self.callback = Some(Box::new(f));
        self
    }
}

impl<S: LinearSolver> Optimizer for GaussNewton<S> {
    fn optimize(
        &mut self,
        graph: &FactorGraph,
        initial: Values,
    ) -> Result<(Values, Report), GraphError> {
        let start = Instant::now();
        let mut t = Timings::default();
        let mut problem = Problem::new(graph, &initial, &mut self.solver)?;
        self.solver.analyze(&problem.h)?;
        let positions = problem.positions();
        t.setup = start.elapsed();
        let t0 = Instant::now();
        let initial_error: f64 = graph.factor_errors_at(&initial, &positions)?.iter().sum();
        t.error += t0.elapsed();
        let mut values = initial;
        let mut error = initial_error;
        let mut history = Vec::new();
        let mut termination = Termination::MaxIterations;
        if error <= self.params.error_tol {
            termination = Termination::ErrorTolerance;
        }
        while termination == Termination::MaxIterations
            && history.len() < self.params.max_iterations
        {
            let current = error;
            let t0 = Instant::now();
            problem.linearize(graph, &values)?;
            t.linearize += t0.elapsed();
            let t0 = Instant::now();
            let rhs: Vec<f64> = problem.g.iter().map(|v| -v).collect();
            let delta = self.solver.solve(&problem.h, &rhs)?;
            t.solve += t0.elapsed();
            let t0 = Instant::now();
            values = problem.retract(&values, &delta);
            t.retract += t0.elapsed();
            let t0 = Instant::now();
            error = graph.factor_errors_at(&values, &positions)?.iter().sum();
            t.error += t0.elapsed();
            let info = IterationInfo {
                iteration: history.len() + 1,
                error_before: current,
                error,
                lambda: None,
                solves: 1,
                step_norm: norm(&delta),
            };
            let stop = self
                .callback
                .as_mut()
                .is_some_and(|cb| cb(&info).is_break());
            history.push(info);
            if !current.is_finite() || !error.is_finite() {
                termination = Termination::NonFinite;
            } else if let Some(c) = check_convergence(&self.params, current, error) {
                termination = c;
            } else if stop {
                termination = Termination::Callback;
            }
        }
        t.total = start.elapsed();
        let report = Report {
            optimizer: "gauss-newton",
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
