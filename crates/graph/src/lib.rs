//! Factor graphs and their sparse nonlinear least-squares solver.
//!
//! * [`Variable`]s (SE(2), SE(3), Sim(3), SO(3), scalars, vectors, or your
//!   own) in [`Values`], keyed by [`Key`].
//! * [`Factor`](factor::Factor)s with analytic Jacobians, [`NoiseModel`]s
//!   (unit, isotropic, diagonal, full information) and robust losses
//!   ([`Huber`](robust::Huber), [`Cauchy`](robust::Cauchy),
//!   [`Tukey`](robust::Tukey)), applied as GTSAM does. Built-in factors:
//!   prior and between for any Lie group, point-to-point,
//!   point-to-transformed-point, linear.
//! * [`FactorGraph::error`] is GTSAM's `graph.error`:
//!   `sum_f rho_f(|R_f r_f|)` with `rho(e) = e^2 / 2` without a robust loss.
//! * Optimisers [`GaussNewton`](optimizer::GaussNewton) and
//!   [`LevenbergMarquardt`](optimizer::LevenbergMarquardt) with GTSAM's
//!   default parameters, over a [`LinearSolver`](linear::LinearSolver):
//!   sparse Cholesky (faer, AMD ordering, symbolic factorisation reused),
//!   dense Cholesky, or Schur-complement elimination of a variable group.
//! * [`g2o`] reading and writing; [`init::chordal_initialization`].
//!
//! **Perturbation convention**: every update and Jacobian is with respect
//! to the right retraction `x <- x * exp(d)` (as GTSAM).
//!
//! ```
//! use gsgtrack_graph::{FactorGraph, Key, NoiseModel, Values};
//! use gsgtrack_graph::factor::{BetweenFactor, PriorFactor};
//! use gsgtrack_graph::optimizer::{LevenbergMarquardt, Optimizer};
//! use gsgtrack_lie::SE2;
//!
//! let mut graph = FactorGraph::new();
//! let noise = NoiseModel::diagonal_sigmas(&[0.1, 0.1, 0.05]).unwrap();
//! graph.add(PriorFactor::<SE2<f64>, 3>::new(Key(0), SE2::new(0.0, 0.0, 0.0), noise.clone()).unwrap());
//! graph.add(BetweenFactor::<SE2<f64>, 3>::new(Key(0), Key(1), SE2::new(1.0, 0.0, 0.5), noise).unwrap());
//! let mut values = Values::new();
//! values.insert(Key(0), SE2::new(0.1, -0.1, 0.1));
//! values.insert(Key(1), SE2::new(0.8, 0.3, 0.2));
//! let (result, report) = LevenbergMarquardt::new().optimize(&graph, values).unwrap();
//! assert!(report.final_error < 1e-10);
//! assert!((result.get::<SE2<f64>>(Key(1)).unwrap().angle() - 0.5).abs() < 1e-6);
//! ```

#![deny(missing_docs)]

mod error;
pub mod factor;
pub mod g2o;
pub mod g2o_solve;
mod graph;
pub mod init;
mod key;
pub mod linear;
mod noise;
pub mod optimizer;
pub mod robust;
pub mod testing;
mod values;
mod variable;

pub use error::GraphError;
pub use graph::FactorGraph;
pub use key::Key;
pub use noise::{NoiseModel, SqrtInformation};
pub use values::Values;
pub use variable::{DynVariable, Variable, VariableSlot};
