//! The GSGTrack tracker (steps 1-9 of `docs/ARCHITECTURE.md`, one module
//! each): crop, pair prior, first-frame
//! 3DGS initialisation by entropy-guided insertion, pose tracking against
//! the model (photometric + distance-transform silhouette loss), keyframes
//! by rotation geodesic distance, the structure graph with its pruner chain
//! and confidence-aware geometric optimisation, joint model + pose
//! refinement with mask-based pruning, and relocalisation by the pair
//! prior and PnP-RANSAC.
//!
//! ```no_run
//! use gsgtrack_track::{Tracker, TrackerConfig, Frame};
//! # fn frames() -> Vec<Frame> { Vec::new() }
//! # fn prior() -> Box<dyn gsgtrack_track::prior::PairPrior> { unimplemented!() }
//! let mut tracker = Tracker::new(TrackerConfig::default(), prior(), gsgtrack_splat::CpuRenderer::new())?;
//! for f in frames() {
//!     let r = tracker.step(&f)?;
//!     println!("frame {}: {:?}", r.frame, r.status);
//! }
//! // The closing refinement over every keyframe (`mapping.final_iterations`);
//! // by default it refines the keyframes' poses too, and the results
//! // that `finish` returns carry every frame along (`online_cam_from_obj`
//! // keeps the pose `step` returned).
//! tracker.refine_final()?;
//! let reconstruction = tracker.finish();
//! # Ok::<(), gsgtrack_track::TrackError>(())
//! ```

#![deny(missing_docs)]

pub mod config;
pub mod crop;
mod error;
pub mod frame;
pub mod fuse;
pub mod init;
pub mod insert;
pub mod keyframes;
pub mod map;
pub mod mapping;
pub mod masks;
pub mod occlusion;
pub mod prior;
pub mod reloc;
mod result;
pub mod structure;
mod tracker;
pub mod tracking;

pub use config::TrackerConfig;
pub use error::TrackError;
pub use frame::{Frame, Surround, View};
pub use keyframes::{Keyframe, KeyframeStore};
pub use map::GaussianMap;
pub use result::{
    FrameResult, FrameStatus, Reconstruction, Timings, TrackerState, carry_back_correction,
    carry_keyframe_poses,
};
pub use structure::GeometricSummary;
pub use tracker::{Tracker, TrackerBuilder};
