//! Evaluation of object pose tracking and reconstruction: metrics equal to
//! the community's tools, synthetic sequences with ground truth, dataset
//! readers and writers, and reports.

#![deny(missing_docs)]

mod error;
pub mod io;
pub mod metrics;
pub mod report;
pub mod synth;

pub use error::EvalError;
