//! GSGTrack runs as a library: what `gsgtrack run`, `demo`, `bench track`
//! and `ablate` do, callable by an embedder.
//!
//! - [`runner::track_sequence`]: a sequence folder (BundleSDF layout) in,
//!   the outputs of [`outputs`] out, inputs checked first
//!   ([`sequence::validate_sequence`]), checkpoints and resume
//!   ([`checkpoint`]), the pair prior chosen by [`PriorChoice`];
//! - [`flow`]: synthesise a sequence, track it, evaluate it beside the
//!   do-nothing peer;
//! - [`bench`]: `gsgtrack bench track`'s sweep over objects and seeds;
//! - [`bench_prior`]: `gsgtrack bench prior`, the simulated prior's
//!   relative-pose accuracy (RRA, RTA, mAA) on the tracker's pairs;
//! - [`ablate`]: suites of (configuration, sequence) pairs run in parallel,
//!   resumable, tabulated;
//! - [`convert`]: dataset layouts (BOP, HO3D, OnePose, YCBInEOAT) to the
//!   sequence layout, and their detection for `run --seq`;
//! - [`video`]: a video decoded (ffmpeg) into a sequence folder.
//!
//! ```no_run
//! use gsgtrack_pipeline::{PriorChoice, RunOptions, track_sequence};
//! use gsgtrack_track::TrackerConfig;
//! use std::path::Path;
//! let cfg = TrackerConfig::default().with_overrides(&["tracking.iterations=30"])?;
//! let opts = RunOptions { prior: PriorChoice::Simulated, ..RunOptions::default() };
//! let s = track_sequence(&cfg, Path::new("seq"), Path::new("out"), &opts)?;
//! println!("{} frames at {:.2} fps", s.frames, s.fps);
//! # Ok::<(), gsgtrack_pipeline::PipelineError>(())
//! ```

pub mod ablate;
pub mod bench;
pub mod bench_pnp;
pub mod bench_prior;
pub mod checkpoint;
pub mod convert;
pub mod error;
pub mod flow;
pub mod outputs;
pub mod prior;
pub mod runner;
pub mod sequence;
pub mod video;

pub use error::{Context, PipelineError, Result};
pub use prior::PriorChoice;
pub use runner::{Interrupt, MaskPropagator, MaskSource, RunOptions, RunSummary, track_sequence};
