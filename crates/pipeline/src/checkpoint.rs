//! Checkpoints: the whole tracker state with what it was computed from, so
//! that `--resume` continues a killed run and repeats an uninterrupted one
//! byte for byte.
//!
//! The file is binary: the magic bytes `GSGTCKPT`, the format version as a
//! little-endian `u32`, then the [postcard](https://docs.rs/postcard)
//! encoding of the configuration (as TOML text), the sequence, the prior,
//! the [`TrackerState`] (floats as their exact little-endian bits), the mask
//! source and, with propagated masks, the background colours learnt so far. The
//! state is bounded by `keyframe.max_keyframes`: keyframes, graph nodes and
//! edges (each edge holds two pointmaps) beyond it are dropped as the run
//! goes, so the file does not grow with the sequence.

use std::path::Path;

use gsgtrack_track::masks::ColourModel;
use gsgtrack_track::{TrackerConfig, TrackerState};
use serde::{Deserialize, Serialize};

use crate::error::{Context, PipelineError, Result, bail};
use crate::prior::PriorChoice;

/// The checkpoint's file name in a run's output folder.
pub const CHECKPOINT_FILE: &str = "checkpoint.bin";

/// The first bytes of every checkpoint.
pub const CHECKPOINT_MAGIC: &[u8; 8] = b"GSGTCKPT";

/// The checkpoint layout's version: bumped whenever `TrackerState` or the
/// body changes shape, so an old checkpoint is refused by name instead of
/// misread. Format 1 was JSON (`checkpoint.json`); format 5 added the mask
/// source and the propagation's background colours; format 6 the injected
/// failure of each judged edge; format 7 its fitted depth factor
/// (`EdgeRecord::depth_fit`); format 8 each edge's measured rotation, the
/// frame results' rotation averaging and the graph's rotation-only
/// measurements (`graph.rotation_averaging`); format 9 the frame results'
/// online pose (`FrameResult::online_cam_from_obj`); format 10 each
/// keyframe's surround masks (`Keyframe::surround`).
pub const CHECKPOINT_FORMAT: u32 = 10;

/// The checkpoint: the whole tracker state (3DGS model, optimiser moments,
/// structure graph, keyframes, random generator, per-frame results) plus
/// what it was computed from.
#[derive(Clone, Debug)]
pub struct Checkpoint {
    /// The configuration.
    pub config: TrackerConfig,
    /// The sequence folder, as given.
    pub sequence: String,
    /// The prior ([`PriorChoice`]'s spelling).
    pub prior: String,
    /// The tracker's state.
    pub state: TrackerState,
    /// Where the masks come from ([`MaskSource::spelling`]).
    pub masks: String,
    /// With propagated masks: the background colours learnt so far.
    pub mask_background: Option<ColourModel>,
}

/// What follows the magic and the version.
#[derive(Deserialize)]
struct Body {
    config_toml: String,
    sequence: String,
    prior: String,
    state: TrackerState,
    masks: String,
    mask_background: Option<ColourModel>,
}

/// [`Body`] borrowed from a [`Checkpoint`], for writing without copying
/// the state (serde encodes a reference as its value, so the bytes are
/// `Body`'s).
#[derive(Serialize)]
struct BodyRef<'a> {
    config_toml: String,
    sequence: &'a str,
    prior: &'a str,
    state: &'a TrackerState,
    masks: &'a str,
    mask_background: &'a Option<ColourModel>,
}

impl Checkpoint {
    /// The bytes of the file.
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        let body = BodyRef {
            config_toml: toml::to_string(&self.config)?,
            sequence: &self.sequence,
            prior: &self.prior,
            state: &self.state,
            masks: &self.masks,
            mask_background: &self.mask_background,
        };
        let mut bytes = CHECKPOINT_MAGIC.to_vec();
        bytes.extend_from_slice(&CHECKPOINT_FORMAT.to_le_bytes());
        postcard::to_extend(&body, bytes)
            .map_err(|e| PipelineError::Invalid(format!("cannot encode the checkpoint: {e}")))
    }

    /// Parses a file's bytes (`origin` names it in errors): the magic and
    /// the format version first, so a checkpoint of another layout is named
    /// as such rather than reported as unreadable.
    pub fn from_bytes(bytes: &[u8], origin: &str) -> Result<Self> {
        if bytes.len() < 12 || &bytes[..8] != CHECKPOINT_MAGIC {
            bail!("{origin} is not a gsgtrack checkpoint (it does not start with GSGTCKPT)");
        }
        let mut v = [0u8; 4];
        v.copy_from_slice(&bytes[8..12]);
        let format = u32::from_le_bytes(v);
        if format != CHECKPOINT_FORMAT {
            bail!(
                "{origin} has checkpoint format {format}, this build reads format {CHECKPOINT_FORMAT}; remove it or drop --resume"
            );
        }
        let body: Body = postcard::from_bytes(&bytes[12..]).map_err(|e| {
            PipelineError::Invalid(format!(
                "{origin} is not a checkpoint (truncated or corrupt: {e})"
            ))
        })?;
        let config =
            TrackerConfig::from_toml(&body.config_toml, &format!("{origin}: configuration"))?;
        Ok(Self {
            config,
            sequence: body.sequence,
            prior: body.prior,
            state: body.state,
            masks: body.masks,
            mask_background: body.mask_background,
        })
    }

    /// Reads `path`.
    pub fn read(path: &Path) -> Result<Self> {
        let bytes =
            std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
        Self::from_bytes(&bytes, &path.display().to_string())
    }

    /// Writes it atomically (a killed write leaves the previous one).
    pub fn write(&self, path: &Path) -> Result<()> {
        Ok(gsgtrack_eval::io::text::write_atomic_bytes(
            path,
            &self.to_bytes()?,
        )?)
    }

    /// Whether it was written for this configuration, sequence folder and
    /// prior. The renderer is not compared: a run may resume on another
    /// backend.
    pub fn matches(&self, cfg: &TrackerConfig, seq_dir: &Path, prior: &PriorChoice) -> bool {
        let same_renderer = TrackerConfig {
            renderer: self.config.renderer,
            ..cfg.clone()
        };
        self.config == same_renderer
            && self.sequence == seq_dir.display().to_string()
            && self.prior == prior.to_string()
    }
}

/// Whether `out` holds a checkpoint that `--resume` can continue with this
/// configuration, sequence and prior.
pub fn resumable(cfg: &TrackerConfig, seq_dir: &Path, out: &Path, prior: &PriorChoice) -> bool {
    Checkpoint::read(&out.join(CHECKPOINT_FILE)).is_ok_and(|c| c.matches(cfg, seq_dir, prior))
}
