//! The synthesise-track-evaluate flow behind `gsgtrack demo`, `gsgtrack
//! bench track` and every pair of an ablation sweep: a synthetic sequence
//! of a shipped (or given) mesh, the tracker over it, and the evaluation of
//! its outputs as `gsgtrack eval` does, beside a do-nothing peer (the first
//! pose held still).

use std::path::{Path, PathBuf};

use gsgtrack_eval::io::{Sequence, write_pose};
use gsgtrack_eval::report::{EvalOptions, Evaluation, GroundTruthModel, Prediction, evaluate};
use gsgtrack_eval::synth::mesh::Mesh;
use gsgtrack_eval::synth::{SynthParams, Synthesizer};
use gsgtrack_track::TrackerConfig;

use crate::error::{Context, Result};
use crate::runner::{RunOptions, RunSummary, track_sequence};

/// The shipped asset `name` (`assets/ycb/`), looked up in the working
/// directory first, then next to the sources this crate was built from.
pub fn asset(name: &str) -> PathBuf {
    let here = Path::new("assets/ycb").join(name);
    if here.is_file() {
        return here;
    }
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../assets/ycb")
        .join(name)
}

/// `name` as a file if it is one, else the shipped asset of that name.
pub fn mesh_path(name: &str) -> PathBuf {
    let p = PathBuf::from(name);
    if p.is_file() { p } else { asset(name) }
}

/// Synthesises the sequence `params` describes of the mesh (any format `Mesh::read` takes) at
/// `mesh_path` into `dir` (BundleSDF layout); returns the mesh.
pub fn synthesise(mesh_path: &Path, params: SynthParams, dir: &Path) -> Result<Mesh> {
    let mesh =
        Mesh::read(mesh_path).with_context(|| format!("cannot read {}", mesh_path.display()))?;
    let name = mesh_path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    Synthesizer::new(&mesh, params)?.write(dir, &name, |_, _| {})?;
    Ok(mesh)
}

/// A tracked and evaluated sequence.
#[derive(Clone, Debug)]
pub struct Experiment {
    /// The run.
    pub run: RunSummary,
    /// Its evaluation (`gsgtrack eval`'s figures).
    pub eval: Evaluation,
}

/// Tracks `seq_dir` into `track_dir` and evaluates the outputs against the
/// sequence's ground truth and `model` (for ADD, ADD-S and Chamfer).
pub fn track_and_evaluate(
    cfg: &TrackerConfig,
    seq_dir: &Path,
    track_dir: &Path,
    opts: &RunOptions,
    model: &GroundTruthModel,
) -> Result<Experiment> {
    let run = track_sequence(cfg, seq_dir, track_dir, opts)?;
    let gt = Sequence::open(seq_dir)?;
    let eval = evaluate(
        &gt,
        &Prediction::open(track_dir, &gt.frames)?,
        model,
        &EvalOptions::default(),
    )?;
    Ok(Experiment { run, eval })
}

/// The do-nothing peer: the first frame's ground-truth pose held for every
/// frame, written to `dir/poses` and evaluated like a run.
pub fn standing_still(seq_dir: &Path, dir: &Path, model: &GroundTruthModel) -> Result<Evaluation> {
    let gt = Sequence::open(seq_dir)?;
    std::fs::create_dir_all(dir.join("poses"))
        .with_context(|| format!("cannot create {}", dir.display()))?;
    let first = gt
        .pose(0)?
        .context("the sequence has no ground-truth pose for its first frame")?;
    for f in &gt.frames {
        write_pose(&dir.join("poses").join(format!("{f}.txt")), &first)?;
    }
    Ok(evaluate(
        &gt,
        &Prediction::open(dir, &gt.frames)?,
        model,
        &EvalOptions::default(),
    )?)
}
