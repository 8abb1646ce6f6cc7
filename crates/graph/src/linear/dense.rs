//! Dense Cholesky for small problems.

use super::{BlockSparseMatrix, LinearSolver};
use crate::GraphError;

/// Dense Cholesky (nalgebra); `O(n^3)`, for systems of a few hundred
/// unknowns and as a reference in tests.
#[derive(Clone, Debug, Default)]
pub struct DenseCholesky;

impl LinearSolver for DenseCholesky {
    fn name(&self) -> &'static str {
        "dense-cholesky"
    }

    fn analyze(&mut self, _a: &BlockSparseMatrix) -> Result<(), GraphError> {
        Ok(())
    }

    fn solve(&mut self, a: &BlockSparseMatrix, b: &[f64]) -> Result<Vec<f64>, GraphError> {
        let chol = nalgebra::Cholesky::new(a.to_dense())
            .ok_or_else(|| GraphError::LinearSolver("matrix is not positive definite".into()))?;
        let x = chol.solve(&nalgebra::DVector::from_column_slice(b));
        Ok(x.as_slice().to_vec())
    }
}
