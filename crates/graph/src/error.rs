//! Errors of the factor-graph crate.

use crate::Key;

/// Errors raised while building or optimising a factor graph.
#[derive(Debug, thiserror::Error)]
pub enum GraphError {
    /// A factor refers to a key that has no value.
    #[error("factor {factor} refers to variable {key}, which has no value")]
    MissingVariable {
        /// Index of the factor in the graph.
        factor: usize,
        /// The missing key.
        key: Key,
    },
    /// A variable has a different type than a factor expects.
    #[error("variable {key} is a {found}, but the factor expects a {expected}")]
    WrongType {
        /// The key.
        key: Key,
        /// The type the factor wanted.
        expected: &'static str,
        /// The type stored.
        found: &'static str,
    },
    /// A noise model was given impossible numbers.
    #[error("invalid noise model: {0}")]
    InvalidNoise(String),
    /// A factor's dimensions do not agree with its noise model or variables.
    #[error("factor {factor}: {message}")]
    InvalidFactor {
        /// Index of the factor in the graph.
        factor: usize,
        /// What is wrong.
        message: String,
    },
    /// The linear system could not be solved.
    #[error("linear solver failed: {0}")]
    LinearSolver(String),
    /// A residual or Jacobian was NaN or infinite.
    #[error("factor {factor} produced a non-finite residual or Jacobian")]
    NonFinite {
        /// Index of the factor in the graph.
        factor: usize,
    },
    /// A key fixed in the graph has no value.
    #[error("fixed variable {0} has no value")]
    MissingFixed(Key),
}
