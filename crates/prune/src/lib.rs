//! Pluggable pruners that judge the edges of the structure graph
//! (step 7 of `docs/ARCHITECTURE.md`): pose consistency by PnP-RANSAC, geometry
//! similarity by Chamfer distance, and pair-prior confidence; and ours,
//! pointwise geometry agreement ([`PointwisePruner`], not in the tracker's
//! default chain).
//!
//! A [`Pruner`] returns a [`Verdict`] (keep or drop, a score, the threshold
//! it was compared with, a reason). A [`PrunerChain`], built from
//! configuration ([`ChainConfig`], TOML-friendly), runs its pruners in
//! order on every edge of the current frame, removes the edges one of them
//! drops, and records every verdict so a run can report what was pruned and
//! why.
//!
//! ```
//! use gsgtrack_prune::{ChainConfig, PrunerChain};
//! // The default chain: cheapest first.
//! let chain = PrunerChain::from_config(&ChainConfig::default());
//! assert_eq!(chain.names(), ["confidence", "chamfer", "pose_consistency"]);
//! ```

#![deny(missing_docs)]

mod pruners;
mod score;

use gsgtrack_structure::{StructureError, StructureGraph};
use serde::{Deserialize, Serialize};

pub use pruners::{
    ChamferPruner, ConfidencePruner, PointwisePruner, PoseConsistencyPruner, chamfer_distance,
    edge_confidence, median_pixel_distance,
};
pub use score::{CHAIN, PairKind, PrunerScore, merge_scores, score_pruners};

/// Why pruning failed (bad input; a pruner that cannot decide drops the
/// edge with a reason instead).
#[derive(Debug, thiserror::Error)]
pub enum PruneError {
    /// Inputs that do not fit together or are not finite.
    #[error("{0}")]
    Invalid(String),
    /// A geometric computation (PnP) refused its input.
    #[error(transparent)]
    Geom(#[from] gsgtrack_geom::GeomError),
    /// The structure graph refused an operation.
    #[error(transparent)]
    Structure(#[from] StructureError),
}

/// What a pruner is asked about: the edge `u -> v` of `graph`, judged for
/// the frame `current` (whose pose is the tracked estimate under test), with
/// the object's size for relative thresholds.
#[derive(Clone, Copy)]
pub struct EdgeContext<'a> {
    /// The graph.
    pub graph: &'a StructureGraph,
    /// Source frame of the edge.
    pub u: usize,
    /// Target frame of the edge.
    pub v: usize,
    /// The frame being tracked.
    pub current: usize,
    /// Object diameter, metres.
    pub object_diameter: f64,
}

impl EdgeContext<'_> {
    /// The endpoint under test (the current frame if the edge touches it,
    /// otherwise `v`) and the reference endpoint.
    pub fn target_and_reference(&self) -> (usize, usize) {
        if self.u == self.current {
            (self.u, self.v)
        } else {
            (self.v, self.u)
        }
    }
}

/// A pruner's decision on one edge.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Verdict {
    /// The pruner's name.
    pub pruner: String,
    /// Keep the edge?
    pub keep: bool,
    /// The measured score (its meaning is in `reason`).
    pub score: f64,
    /// The threshold the score was compared with.
    pub threshold: f64,
    /// Human-readable explanation.
    pub reason: String,
}

/// A pluggable edge test.
pub trait Pruner: Send + Sync {
    /// Short name (used in configuration and reports).
    fn name(&self) -> &'static str;
    /// Judges one edge.
    fn judge(&self, ctx: &EdgeContext<'_>) -> Result<Verdict, PruneError>;
}

/// One pruner's configuration (`kind` selects it).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum PrunerConfig {
    /// [`ConfidencePruner`].
    Confidence(ConfidencePruner),
    /// [`ChamferPruner`].
    Chamfer(ChamferPruner),
    /// [`PoseConsistencyPruner`].
    PoseConsistency(PoseConsistencyPruner),
    /// [`PointwisePruner`].
    Pointwise(PointwisePruner),
}

/// A chain's configuration: the pruners in order (cheap ones first).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ChainConfig {
    /// The pruners, run in this order.
    pub pruners: Vec<PrunerConfig>,
    /// Stop judging an edge at the first drop (later pruners are skipped).
    pub short_circuit: bool,
}

impl Default for ChainConfig {
    fn default() -> Self {
        Self {
            pruners: vec![
                PrunerConfig::Confidence(ConfidencePruner::default()),
                PrunerConfig::Chamfer(ChamferPruner::default()),
                PrunerConfig::PoseConsistency(PoseConsistencyPruner::default()),
            ],
            short_circuit: true,
        }
    }
}

/// Every verdict on one edge.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EdgeRecord {
    /// The frame being tracked when the edge was judged.
    pub current: usize,
    /// Source frame.
    pub u: usize,
    /// Target frame.
    pub v: usize,
    /// Kept or dropped.
    pub keep: bool,
    /// The verdicts, in chain order.
    pub verdicts: Vec<Verdict>,
    /// What the pair prior injected into this pair, when it knows
    /// (simulated priors; `None` for a real network): the label that
    /// [`score_pruners`] scores the verdicts against. The chain leaves it
    /// `None`; the tracker fills it in.
    #[serde(default)]
    pub injected: Option<PairKind>,
    /// The depth factor that fitted the edge's current-view pointmap onto
    /// the tracker's model where it covers the view (the model's depth
    /// over the edge's, at the image centre), when the tracker fitted one
    /// (`graph.fit_depth_to_model`); `None` (`null`) otherwise. Always
    /// written: the checkpoints' binary format has no optional fields.
    #[serde(default)]
    pub depth_fit: Option<f64>,
}

/// Pruners run in order, with a log of every decision.
pub struct PrunerChain {
    pruners: Vec<Box<dyn Pruner>>,
    short_circuit: bool,
    log: Vec<EdgeRecord>,
}

impl PrunerChain {
    /// A chain of the given pruners.
    pub fn new(pruners: Vec<Box<dyn Pruner>>, short_circuit: bool) -> Self {
        Self {
            pruners,
            short_circuit,
            log: Vec::new(),
        }
    }

    /// The chain a configuration describes.
    pub fn from_config(cfg: &ChainConfig) -> Self {
        let pruners = cfg
            .pruners
            .iter()
            .map(|p| -> Box<dyn Pruner> {
                match p {
                    PrunerConfig::Confidence(c) => Box::new(c.clone()),
                    PrunerConfig::Chamfer(c) => Box::new(c.clone()),
                    PrunerConfig::PoseConsistency(c) => Box::new(c.clone()),
                    PrunerConfig::Pointwise(c) => Box::new(c.clone()),
                }
            })
            .collect();
        Self::new(pruners, cfg.short_circuit)
    }

    /// Names of the pruners, in order.
    pub fn names(&self) -> Vec<&'static str> {
        self.pruners.iter().map(|p| p.name()).collect()
    }

    /// Judges one edge (recording the result).
    pub fn judge(&mut self, ctx: &EdgeContext<'_>) -> Result<EdgeRecord, PruneError> {
        let mut verdicts = Vec::new();
        let mut keep = true;
        for p in &self.pruners {
            let v = p.judge(ctx)?;
            keep &= v.keep;
            verdicts.push(v);
            if !keep && self.short_circuit {
                break;
            }
        }
        let rec = EdgeRecord {
            current: ctx.current,
            u: ctx.u,
            v: ctx.v,
            keep,
            verdicts,
            injected: None,
            depth_fit: None,
        };
        self.log.push(rec.clone());
        Ok(rec)
    }

    /// Judges every edge touching `current` and removes those dropped;
    /// returns this call's records.
    pub fn prune(
        &mut self,
        graph: &mut StructureGraph,
        current: usize,
        object_diameter: f64,
    ) -> Result<Vec<EdgeRecord>, PruneError> {
        if !(object_diameter > 0.0) {
            return Err(PruneError::Invalid(format!(
                "object diameter must be positive, got {object_diameter}"
            )));
        }
        let mut out = Vec::new();
        for (u, v) in graph.edges_of(current) {
            let ctx = EdgeContext {
                graph,
                u,
                v,
                current,
                object_diameter,
            };
            out.push(self.judge(&ctx)?);
        }
        for r in out.iter().filter(|r| !r.keep) {
            graph.remove_edge(r.u, r.v)?;
        }
        Ok(out)
    }

    /// Every record so far.
    pub fn log(&self) -> &[EdgeRecord] {
        &self.log
    }
}
