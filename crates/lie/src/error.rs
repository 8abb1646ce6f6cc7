//! Errors for building group elements from untrusted numbers.

/// Why numbers could not be read as a group element.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LieError {
    /// A NaN or infinity where a finite number was expected.
    #[error("{what} contains a non-finite value (NaN or infinity)")]
    NonFinite {
        /// What was being read.
        what: &'static str,
    },
    /// A quaternion or (cos, sin) pair of (near) zero norm.
    #[error("{what} has zero norm and gives no rotation")]
    ZeroNorm {
        /// What was being read.
        what: &'static str,
    },
    /// A matrix that is not a proper rotation.
    #[error(
        "matrix is not a rotation: |R^T R - I| = {orthogonality_error:.3e} \
         (tolerance {tolerance:.1e}), det R = {determinant:.6} (expected 1)"
    )]
    NotARotation {
        /// Frobenius norm of `R^T R - I`.
        orthogonality_error: f64,
        /// The tolerance it was checked against.
        tolerance: f64,
        /// Determinant of the matrix.
        determinant: f64,
    },
    /// A homogeneous matrix whose last row is not `[0 ... 0 1]` (or
    /// `[0 0 0 1/s]` for GTSAM's Sim(3) layout).
    #[error("last row of the homogeneous matrix is {row:?}, expected {expected}")]
    NotHomogeneous {
        /// The last row as read.
        row: Vec<f64>,
        /// What it should be.
        expected: &'static str,
    },
    /// A similarity scale that is not positive and finite.
    #[error("similarity scale must be positive and finite, got {0}")]
    InvalidScale(f64),
}
