//! Rust errors as Python exceptions.

use gsgtrack_eval::EvalError;
use gsgtrack_pipeline::PipelineError;
use gsgtrack_track::TrackError;
use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;

pyo3::create_exception!(
    gsgtrack,
    GsgtrackError,
    PyRuntimeError,
    "A failure inside gsgtrack that is not a bad argument (those raise ValueError)."
);
pyo3::create_exception!(
    gsgtrack,
    PriorError,
    PyRuntimeError,
    "The pair prior failed: a Python prior raised (the original exception is the __cause__) or returned arrays of the wrong shape or type, or a built-in prior could not read its data."
);

/// The Python exception class of a pipeline error: `ValueError` for bad
/// input and configuration, `OSError` (`FileNotFoundError`) for files,
/// `PriorError` for the pair prior, `GsgtrackError` otherwise. The message
/// is the whole chain (what was being done, then why).
pub fn pipeline_err(e: PipelineError) -> PyErr {
    let msg = e.to_string();
    let mut inner = &e;
    while let PipelineError::Context { inner: i, .. } = inner {
        inner = i;
    }
    match inner {
        PipelineError::Track(t) => track_kind(t, msg),
        PipelineError::Io(io) if io.kind() == std::io::ErrorKind::NotFound => {
            PyFileNotFoundError::new_err(msg)
        }
        PipelineError::Io(_) => PyOSError::new_err(msg),
        PipelineError::Invalid(_)
        | PipelineError::TomlRead(_)
        | PipelineError::Eval(EvalError::Invalid(_) | EvalError::Parse { .. }) => {
            PyValueError::new_err(msg)
        }
        PipelineError::Eval(e) => eval_kind(e, msg),
        _ => GsgtrackError::new_err(msg),
    }
}

/// An evaluation error as a Python exception (see [`pipeline_err`]).
pub fn eval_err(e: EvalError) -> PyErr {
    let msg = e.to_string();
    eval_kind(&e, msg)
}

fn eval_kind(e: &EvalError, msg: String) -> PyErr {
    match e {
        // The reader keeps the OS's words, not its error kind.
        EvalError::Io { message, .. } if message.contains("No such file") => {
            PyFileNotFoundError::new_err(msg)
        }
        EvalError::Io { .. } => PyOSError::new_err(msg),
        EvalError::Parse { .. } | EvalError::Invalid(_) => PyValueError::new_err(msg),
    }
}

/// A tracker error as a Python exception (see [`pipeline_err`]).
pub fn track_err(e: TrackError) -> PyErr {
    let msg = e.to_string();
    track_kind(&e, msg)
}

fn track_kind(e: &TrackError, msg: String) -> PyErr {
    match e {
        TrackError::Input(_) | TrackError::Config(_) => PyValueError::new_err(msg),
        TrackError::Prior(_) => PriorError::new_err(msg),
        _ => GsgtrackError::new_err(msg),
    }
}

/// Any other error, as `GsgtrackError`.
pub fn other_err(e: impl std::fmt::Display) -> PyErr {
    GsgtrackError::new_err(e.to_string())
}
