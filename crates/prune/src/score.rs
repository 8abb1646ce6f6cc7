//! Pruner precision and recall against what a simulated prior injected.
//!
//! A simulated pair prior knows which pairs it corrupted
//! ([`PairKind`]); the tracker writes that label into each edge's
//! [`EdgeRecord::injected`]. [`score_pruners`] then counts, per pruner and
//! for the whole chain, the injected failures it dropped (caught) and the
//! good pairs it dropped (lost). A real network's pairs carry no label and
//! are left out.

use serde::{Deserialize, Serialize};

use crate::EdgeRecord;

/// What a pair prior did to a pair: the ground-truth label of an edge
/// (known only for simulated priors).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PairKind {
    /// Noise only: the edge should be kept.
    Good,
    /// Wrong geometry (a random surface, or a wrong relative pose): the
    /// edge should be dropped.
    Garbage,
    /// The object turned 180 degrees about its near-symmetry axis, with
    /// high confidence: the edge should be dropped.
    Flip,
}

impl PairKind {
    /// Whether an edge of this kind should be dropped.
    pub fn is_failure(self) -> bool {
        self != Self::Good
    }
}

/// One pruner's (or the chain's) figures on the labelled edges it judged.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PrunerScore {
    /// The pruner's name, or `chain` for the chain's final decisions.
    pub pruner: String,
    /// Labelled edges it judged (with `short_circuit`, a later pruner
    /// judges only what the earlier ones kept).
    pub judged: usize,
    /// Injected garbage pairs among them.
    pub garbage: usize,
    /// Of which it dropped.
    pub garbage_caught: usize,
    /// Injected symmetry flips among them.
    pub flip: usize,
    /// Of which it dropped.
    pub flip_caught: usize,
    /// Good pairs among them.
    pub good: usize,
    /// Of which it dropped.
    pub good_lost: usize,
}

impl PrunerScore {
    /// Injected failures it judged.
    pub fn failures(&self) -> usize {
        self.garbage + self.flip
    }

    /// Injected failures it dropped.
    pub fn caught(&self) -> usize {
        self.garbage_caught + self.flip_caught
    }

    /// Recall: failures dropped / failures judged (`None` without failures).
    pub fn recall(&self) -> Option<f64> {
        ratio(self.caught(), self.failures())
    }

    /// Good pairs dropped / good pairs judged (`None` without good pairs).
    pub fn good_lost_rate(&self) -> Option<f64> {
        ratio(self.good_lost, self.good)
    }

    /// Precision: failures among the pairs it dropped (`None` when it
    /// dropped none).
    pub fn precision(&self) -> Option<f64> {
        ratio(self.caught(), self.caught() + self.good_lost)
    }

    /// Adds another score's counts (e.g. of another sequence) to this one.
    pub fn add(&mut self, o: &PrunerScore) {
        self.judged += o.judged;
        self.garbage += o.garbage;
        self.garbage_caught += o.garbage_caught;
        self.flip += o.flip;
        self.flip_caught += o.flip_caught;
        self.good += o.good;
        self.good_lost += o.good_lost;
    }

    fn count(&mut self, kind: PairKind, dropped: bool) {
        self.judged += 1;
        let d = usize::from(dropped);
        match kind {
            PairKind::Good => {
                self.good += 1;
                self.good_lost += d;
            }
            PairKind::Garbage => {
                self.garbage += 1;
                self.garbage_caught += d;
            }
            PairKind::Flip => {
                self.flip += 1;
                self.flip_caught += d;
            }
        }
    }
}

fn ratio(a: usize, b: usize) -> Option<f64> {
    (b > 0).then(|| a as f64 / b as f64)
}

/// The name of the chain's row in [`score_pruners`].
pub const CHAIN: &str = "chain";

/// Per-pruner rows (in the order the pruners first appear in the
/// verdicts), then the chain's row, over the records that carry an
/// [`EdgeRecord::injected`] label; empty when none does.
pub fn score_pruners<'a>(records: impl IntoIterator<Item = &'a EdgeRecord>) -> Vec<PrunerScore> {
    let mut rows: Vec<PrunerScore> = Vec::new();
    let mut chain = PrunerScore {
        pruner: CHAIN.into(),
        ..PrunerScore::default()
    };
    for r in records {
        let Some(kind) = r.injected else {
            continue;
        };
        chain.count(kind, !r.keep);
        for v in &r.verdicts {
            let i = match rows.iter().position(|s| s.pruner == v.pruner) {
                Some(i) => i,
                None => {
                    rows.push(PrunerScore {
                        pruner: v.pruner.to_string(),
                        ..PrunerScore::default()
                    });
                    rows.len() - 1
                }
            };
            rows[i].count(kind, !v.keep);
        }
    }
    if chain.judged > 0 {
        rows.push(chain);
    }
    rows
}

/// Sums the rows of several runs' [`score_pruners`] by pruner name (first
/// appearance order, the chain last).
pub fn merge_scores<'a>(runs: impl IntoIterator<Item = &'a [PrunerScore]>) -> Vec<PrunerScore> {
    let mut rows: Vec<PrunerScore> = Vec::new();
    for run in runs {
        for s in run {
            match rows.iter_mut().find(|r| r.pruner == s.pruner) {
                Some(r) => r.add(s),
                None => rows.push(s.clone()),
            }
        }
    }
    if let Some(i) = rows.iter().position(|r| r.pruner == CHAIN) {
        let c = rows.remove(i);
        rows.push(c);
    }
    rows
}
