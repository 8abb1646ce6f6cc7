//! The pipeline's error: what failed, with the file, frame or pair it
//! concerns as context.

use std::fmt::Display;

/// Why a run, an evaluation or a sweep stopped.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// The tracker refused its input or configuration.
    #[error(transparent)]
    Track(#[from] gsgtrack_track::TrackError),
    /// Reading, writing or evaluating a sequence failed.
    #[error(transparent)]
    Eval(#[from] gsgtrack_eval::EvalError),
    /// The renderer failed.
    #[error(transparent)]
    Splat(#[from] gsgtrack_splat::SplatError),
    /// A file-system operation failed.
    #[error(transparent)]
    Io(#[from] std::io::Error),
    /// JSON (checkpoints, results) could not be read or written.
    #[error(transparent)]
    Json(#[from] serde_json::Error),
    /// A TOML file could not be parsed.
    #[error(transparent)]
    TomlRead(#[from] toml::de::Error),
    /// A configuration could not be written as TOML.
    #[error(transparent)]
    TomlWrite(#[from] toml::ser::Error),
    /// Bad input, said in words (the file or field is named).
    #[error("{0}")]
    Invalid(String),
    /// The run was asked to stop ([`crate::RunOptions::interrupt`]) before
    /// frame `frame`; the checkpoint to resume from is kept.
    #[error("interrupted before frame {frame}; {} is kept, resume to go on", checkpoint.display())]
    Interrupted {
        /// The first frame not tracked.
        frame: usize,
        /// The checkpoint written.
        checkpoint: std::path::PathBuf,
    },
    /// An error with what was being done when it happened.
    #[error("{context}: {inner}")]
    Context {
        /// What was being done.
        context: String,
        /// The error.
        inner: Box<PipelineError>,
    },
}

/// The pipeline's result.
pub type Result<T, E = PipelineError> = std::result::Result<T, E>;

/// Adds what was being done to an error (as `anyhow::Context` does).
pub trait Context<T> {
    /// Wraps the error with `context`.
    fn context<C: Display>(self, context: C) -> Result<T>;
    /// Wraps the error with the context `f` makes (only on error).
    fn with_context<C: Display, F: FnOnce() -> C>(self, f: F) -> Result<T>;
}

impl<T, E: Into<PipelineError>> Context<T> for std::result::Result<T, E> {
    fn context<C: Display>(self, context: C) -> Result<T> {
        self.map_err(|e| PipelineError::Context {
            context: context.to_string(),
            inner: Box::new(e.into()),
        })
    }

    fn with_context<C: Display, F: FnOnce() -> C>(self, f: F) -> Result<T> {
        self.map_err(|e| PipelineError::Context {
            context: f().to_string(),
            inner: Box::new(e.into()),
        })
    }
}

impl<T> Context<T> for Option<T> {
    fn context<C: Display>(self, context: C) -> Result<T> {
        self.ok_or_else(|| PipelineError::Invalid(context.to_string()))
    }

    fn with_context<C: Display, F: FnOnce() -> C>(self, f: F) -> Result<T> {
        self.ok_or_else(|| PipelineError::Invalid(f().to_string()))
    }
}

/// Returns early with [`PipelineError::Invalid`] of a formatted message.
macro_rules! bail {
    ($($arg:tt)*) => {
        return Err($crate::error::PipelineError::Invalid(format!($($arg)*)))
    };
}
pub(crate) use bail;
