//! Errors of the evaluation crate.

/// Why reading, writing or evaluating failed; messages name the file and,
/// for text formats, the line.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// A file could not be read or written.
    #[error("{path}: {message}")]
    Io {
        /// The file or folder.
        path: String,
        /// What went wrong.
        message: String,
    },
    /// A text file has a malformed line.
    #[error("{path}:{line}: {message}")]
    Parse {
        /// The file.
        path: String,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// Inputs that do not fit together (sizes, counts).
    #[error("{0}")]
    Invalid(String),
}

impl EvalError {
    /// An I/O error for `path`.
    pub fn io(path: &std::path::Path, e: impl std::fmt::Display) -> Self {
        EvalError::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        }
    }
}
