//! Linear solvers for the normal equations `H x = b` of a Gauss-Newton or
//! Levenberg-Marquardt step, behind one trait.
//!
//! * [`SparseCholesky`]: supernodal/simplicial Cholesky from faer with an
//!   AMD fill-reducing ordering; the symbolic factorisation is computed
//!   once per problem structure and reused for every iteration.
//! * [`DenseCholesky`]: nalgebra's dense Cholesky, for small problems.
//! * [`SchurComplement`]: eliminates a chosen group of mutually
//!   independent variables (per-pixel depths, bundle-adjustment points)
//!   first and solves the reduced system with an inner solver.

mod dense;
mod matrix;
mod ordering;
mod schur;
mod sparse_cholesky;

pub use dense::DenseCholesky;
pub use matrix::{BlockSparseMatrix, BlockStructure};
pub use schur::SchurComplement;
pub use sparse_cholesky::SparseCholesky;

use crate::GraphError;

/// A solver for symmetric positive definite block-sparse systems.
pub trait LinearSolver: Send {
    /// Short name for reports.
    fn name(&self) -> &'static str;

    /// Called once per problem, before the matrix is built, with its block
    /// pattern in variable order (`rows[j]`: the sorted blocks `i >= j`
    /// coupled to block `j`). A solver that wants the blocks assembled in
    /// another order (a fill-reducing one, so that it need not permute the
    /// matrix at every factorisation) returns it as `perm[new] = old`.
    fn block_ordering(&mut self, rows: &[Vec<usize>]) -> Result<Option<Vec<usize>>, GraphError> {
        let _ = rows;
        Ok(None)
    }

    /// Prepares for matrices with `a`'s pattern (ordering, symbolic
    /// factorisation). Called once per problem structure.
    fn analyze(&mut self, a: &BlockSparseMatrix) -> Result<(), GraphError>;

    /// Solves `A x = b`; `A` has the analysed pattern. A matrix that is not
    /// positive definite is an error (the optimiser then raises damping or
    /// stops).
    fn solve(&mut self, a: &BlockSparseMatrix, b: &[f64]) -> Result<Vec<f64>, GraphError>;
}
