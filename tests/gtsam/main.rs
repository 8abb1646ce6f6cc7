//! The GTSAM cross-check suite: `cargo test -p gsgtrack-tests --test gtsam`.
//!
//! Every check compares with the Python `gtsam` package at
//! `$GSGTRACK_PYTHON` (`scripts/test.sh` installs and sets it). Without it
//! the live checks are skipped, except under `CI=true`, where skipping is
//! an error; the frozen reference values (`tests/fixtures/gtsam/`) are
//! checked always. Random cases are drawn from `$GSGTRACK_CROSSCHECK_SEED`,
//! or from the clock, and a failure prints the seed that reproduces it.
//!
//! - `lie`: Rot3 / Pose3 / Similarity3 / Pose2 exp, log, Jacobians,
//!   adjoints, actions (frozen and fresh cases);
//! - `factors`: every factor type against GTSAM's `linearize`;
//! - `graphs`: random graphs: error, linearised system, one Gauss-Newton
//!   step, Gauss-Newton and Levenberg-Marquardt to convergence;
//! - `g2o`: the g2o sets of `crates/graph/tests/fixtures` (frozen and live);
//! - `harness`: the checks fail on a deliberately wrong factor.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

mod factors;
mod g2o;
mod graphs;
mod harness;
mod lie;
mod lie_cases;
