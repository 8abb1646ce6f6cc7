//! Errors of the splatting crate.

/// Why a render, a loss or a file operation failed.
#[derive(Debug, thiserror::Error)]
pub enum SplatError {
    /// Inputs of inconsistent sizes.
    #[error("size mismatch: {0}")]
    Size(String),
    /// A camera with impossible parameters.
    #[error("invalid camera: {0}")]
    Camera(String),
    /// A model with non-finite or impossible parameters.
    #[error("invalid Gaussian model: {0}")]
    Model(String),
    /// `backward` without a matching `render`.
    #[error("backward called without a matching render: {0}")]
    NoForward(String),
    /// The GPU backend could not start or run.
    #[error("wgpu: {0}")]
    Gpu(String),
    /// A PLY file could not be read or written.
    #[error("{path}: {message}")]
    Ply {
        /// The file.
        path: String,
        /// What went wrong.
        message: String,
    },
}
