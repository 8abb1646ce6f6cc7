//! Pair priors (step 2 of `docs/ARCHITECTURE.md`): a generalized stereo network's dense
//! pointmaps for an image pair, behind the [`PairPrior`] trait.
//!
//! DUSt3R's official weights cannot be downloaded here, so three priors are
//! provided: [`SimulatedPrior`] (for synthetic sequences, from their ground
//! truth, with DUSt3R-like noise and failures), [`FilePrior`] (pairs
//! computed offline by `scripts/dust3r_pairs.py` with the real model) and
//! [`WorkerPrior`] (a subprocess asked online, e.g.
//! `scripts/dust3r_worker.py`).

mod file;
mod profile;
mod simulated;
mod worker;

pub use file::{FilePrior, NPZ_MEMBER_MAX_BYTES, NpyArray, parse_npz, read_npz};
pub use profile::{SimulatedProfile, profile_serde};
pub use simulated::{GroundTruthFrame, GroundTruthSource, PairKind, SimulatedPrior};
pub use worker::{WORKER_PROTOCOL, WorkerPrior, decode_reply, encode_reply, npy_bytes, serve};

use crate::TrackError;
use crate::frame::View;

/// A pair prediction: one point per pixel of each view, both in the frame
/// of view `u`'s camera up to an unknown scale, with confidences (>= 1).
/// The same type as a structure-graph edge's pointmaps, so a prediction
/// becomes an edge without copying.
pub type PairPrediction = gsgtrack_structure::Pointmaps;

/// A prediction checked against its views: sizes, and every value finite.
pub trait CheckedPrediction {
    /// Checks the sizes against the views and that everything is finite.
    fn validate(&self, u: &View, v: &View) -> Result<(), TrackError>;
}

impl CheckedPrediction for PairPrediction {
    fn validate(&self, u: &View, v: &View) -> Result<(), TrackError> {
        let (nu, nv) = (u.pixels(), v.pixels());
        if self.points_u.len() != nu
            || self.confidence_u.len() != nu
            || self.points_v.len() != nv
            || self.confidence_v.len() != nv
        {
            return Err(TrackError::Prior(format!(
                "pair ({}, {}): prediction sizes {} / {} / {} / {} do not match the views' {nu} and {nv} pixels",
                u.frame,
                v.frame,
                self.points_u.len(),
                self.confidence_u.len(),
                self.points_v.len(),
                self.confidence_v.len()
            )));
        }
        let finite = self
            .points_u
            .iter()
            .chain(&self.points_v)
            .flatten()
            .all(|x| x.is_finite())
            && self
                .confidence_u
                .iter()
                .chain(&self.confidence_v)
                .all(|c| c.is_finite());
        if !finite {
            return Err(TrackError::Prior(format!(
                "pair ({}, {}): the prediction holds NaN or infinite values",
                u.frame, v.frame
            )));
        }
        Ok(())
    }
}

/// Runs `prior` on `(u, v)`, validates the prediction and adds the time it
/// took to `seconds`.
pub fn infer_timed(
    prior: &mut dyn PairPrior,
    u: &View,
    v: &View,
    seconds: &mut f64,
) -> Result<PairPrediction, TrackError> {
    let t = std::time::Instant::now();
    let p = prior.infer(u, v)?;
    p.validate(u, v)?;
    *seconds += t.elapsed().as_secs_f64();
    Ok(p)
}

/// A generalized stereo network: pointmaps of both views in `u`'s camera
/// frame (up to scale) with confidences. `u == v` is the single-image use
/// (DUSt3R on the pair `(F0, F0)`).
pub trait PairPrior: Send {
    /// A name for logs and `run.json`.
    fn name(&self) -> String;
    /// Predicts the pair. Must depend only on the two views (not on call
    /// order), so that a resumed run repeats an uninterrupted one. The
    /// tracker checks every prediction with [`PairPrediction::validate`]
    /// (sizes, finite values), so implementations need not.
    fn infer(&mut self, u: &View, v: &View) -> Result<PairPrediction, TrackError>;
    /// What the prior injected into the pair of frames `(u, v)` it last
    /// predicted, when it knows: a simulated prior's label, which the
    /// tracker writes into the edge's pruning record so that pruner
    /// precision and recall can be measured
    /// ([`gsgtrack_prune::score_pruners`]). `None` (the default) for a real
    /// network.
    fn injected(&self, _u: usize, _v: usize) -> Option<PairKind> {
        None
    }
}
