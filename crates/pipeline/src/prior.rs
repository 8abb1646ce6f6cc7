//! Which pair prior a run uses, and building it for a sequence.

use std::fmt;
use std::path::PathBuf;
use std::str::FromStr;

use gsgtrack_eval::io::Sequence;
use gsgtrack_track::prior::{FilePrior, GroundTruthFrame, PairPrior, SimulatedPrior, WorkerPrior};
use gsgtrack_track::{TrackError, TrackerConfig};

use crate::error::{PipelineError, Result};

/// The pair prior of a run.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum PriorChoice {
    /// The simulated DUSt3R-like prior, made from the sequence's ground-truth
    /// depth and poses (`configs`' `prior.simulated` profile).
    Simulated,
    /// Pairs precomputed offline (`scripts/dust3r_pairs.py`) in this folder.
    File(PathBuf),
    /// A subprocess asked for each pair online (protocol
    /// `gsgtrack-prior/1`, [`gsgtrack_track::prior::WorkerPrior`]), this
    /// shell command.
    Worker(String),
}

impl PriorChoice {
    /// Whether it needs the sequence's depth and poses.
    pub fn needs_ground_truth(&self) -> bool {
        matches!(self, Self::Simulated)
    }

    /// The prior for `seq` under `cfg` (the simulated prior reads the
    /// ground truth lazily, frame by frame).
    pub fn build(&self, seq: &Sequence, cfg: &TrackerConfig) -> Result<Box<dyn PairPrior>> {
        match self {
            Self::Simulated => {
                let seq = seq.clone();
                let source = Box::new(move |i: usize| {
                    // A read error, or the ground truth the prior is built
                    // from missing.
                    fn need<T>(
                        r: Result<Option<T>, gsgtrack_eval::EvalError>,
                        file: String,
                    ) -> Result<T, TrackError> {
                        r.map_err(|e| TrackError::Prior(e.to_string()))?
                            .ok_or_else(|| {
                                TrackError::Prior(format!("the simulated prior needs {file}"))
                            })
                    }
                    let (dir, name) = (seq.dir.display(), &seq.frames[i]);
                    let depth = need(seq.depth(i), format!("{dir}/depth/{name}.png"))?;
                    let pose = need(seq.pose(i), format!("{dir}/annotated_poses/{name}.txt"))?;
                    Ok(GroundTruthFrame {
                        cam_from_obj: pose,
                        depth,
                        width: seq.width,
                        height: seq.height,
                    })
                });
                Ok(Box::new(SimulatedPrior::new(
                    source,
                    cfg.prior.simulated.clone(),
                    cfg.seed,
                )?))
            }
            Self::File(dir) => Ok(Box::new(FilePrior::new(dir)?)),
            Self::Worker(command) => Ok(Box::new(WorkerPrior::spawn(
                command,
                std::time::Duration::from_secs_f64(cfg.prior.worker_timeout_s),
            )?)),
        }
    }
}

impl FromStr for PriorChoice {
    type Err = PipelineError;

    /// `simulated`, `file:DIR` or `worker:COMMAND`.
    fn from_str(s: &str) -> Result<Self> {
        if s == "simulated" {
            Ok(Self::Simulated)
        } else if let Some(dir) = s.strip_prefix("file:") {
            Ok(Self::File(PathBuf::from(dir)))
        } else if let Some(cmd) = s.strip_prefix("worker:").filter(|c| !c.trim().is_empty()) {
            Ok(Self::Worker(cmd.to_string()))
        } else {
            Err(PipelineError::Invalid(format!(
                "--prior must be 'simulated', 'file:DIR' or 'worker:COMMAND', got '{s}'"
            )))
        }
    }
}

impl fmt::Display for PriorChoice {
    /// The spelling `from_str` reads (checkpoints and `run.json` record it).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Simulated => write!(f, "simulated"),
            Self::File(dir) => write!(f, "file:{}", dir.display()),
            Self::Worker(command) => write!(f, "worker:{command}"),
        }
    }
}
