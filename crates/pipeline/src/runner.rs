//! The sequence runner: a sequence folder in, the outputs of
//! [`crate::outputs`] out, with checkpoints and `--resume`.

use std::fmt;
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use gsgtrack_eval::io::Sequence;
use gsgtrack_eval::io::image::write_gray8;
use gsgtrack_eval::io::write_pose;
use gsgtrack_splat::{Camera, Renderer};
use gsgtrack_track::config::ScaleConfig;
use gsgtrack_track::masks::{ColourModel, PropagationConfig, mask_iou, propagate_mask};
use gsgtrack_track::{FrameStatus, Tracker, TrackerConfig};
use indicatif::{ProgressBar, ProgressStyle};

use crate::checkpoint::{CHECKPOINT_FILE, Checkpoint};
use crate::error::{Context, PipelineError, Result, bail};
use crate::outputs::{RUN_JSON, RunReport, render_estimated_views, write_reconstruction};
use crate::prior::PriorChoice;
use crate::sequence::{load_frame, validate_sequence};

/// How to run a sequence (besides the tracker's configuration).
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// The pair prior.
    pub prior: PriorChoice,
    /// Continue from the output folder's checkpoint when it matches.
    pub resume: bool,
    /// Track only the first this many frames (a checkpoint is kept, so
    /// `resume` goes on).
    pub limit: Option<usize>,
    /// Show a progress bar on standard error.
    pub progress: bool,
    /// Where each frame's object mask comes from.
    pub masks: MaskSource,
    /// Asked before each frame whether to stop (an embedding interpreter's
    /// Ctrl-C, a GUI's cancel button): on `true` the run keeps a checkpoint
    /// and returns [`PipelineError::Interrupted`], so a later run with
    /// `resume` goes on where it stopped.
    pub interrupt: Option<Interrupt>,
}

/// A stop request polled between frames ([`RunOptions::interrupt`]).
#[derive(Clone)]
pub struct Interrupt(pub Arc<dyn Fn() -> bool + Send + Sync>);

impl Interrupt {
    /// Stops when `f` returns `true`.
    pub fn new(f: impl Fn() -> bool + Send + Sync + 'static) -> Self {
        Self(Arc::new(f))
    }

    /// Whether to stop now.
    pub fn requested(&self) -> bool {
        (self.0)()
    }
}

impl fmt::Debug for Interrupt {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("Interrupt(..)")
    }
}

/// Where each frame's object mask comes from.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum MaskSource {
    /// `masks/NAME.png` for every frame (the default).
    #[default]
    PerFrame,
    /// The first frame's mask from `first` (or from `masks/` when `None`);
    /// every later frame's propagated from the model at the predicted pose
    /// (`gsgtrack_track::masks`, whose rule and limits its documentation
    /// gives) and written to `OUT/masks/`. Masks of later frames in the
    /// sequence's `masks/` are then only compared with: their mean IoU
    /// goes into `run.json` as `propagated_mask_iou`.
    Propagate {
        /// The first frame's mask file.
        first: Option<std::path::PathBuf>,
        /// The propagation's parameters.
        config: PropagationConfig,
    },
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            prior: PriorChoice::Simulated,
            resume: false,
            limit: None,
            progress: false,
            masks: MaskSource::PerFrame,
            interrupt: None,
        }
    }
}

impl MaskSource {
    /// How checkpoints name it (`per_frame`, `propagate`,
    /// `propagate:FILE`); a run resumes only with the same.
    pub fn spelling(&self) -> String {
        match self {
            Self::PerFrame => "per_frame".into(),
            Self::Propagate { first: None, .. } => "propagate".into(),
            Self::Propagate { first: Some(p), .. } => format!("propagate:{}", p.display()),
        }
    }
}

/// What a run produced, for the callers that evaluate it.
#[derive(Clone, Debug)]
pub struct RunSummary {
    /// Frames tracked.
    pub frames: usize,
    /// Frames per second (tracking only).
    pub fps: f64,
    /// Keyframes.
    pub keyframes: usize,
    /// With propagated masks: their mean IoU against the sequence's own.
    pub propagated_mask_iou: Option<f64>,
    /// Pruner precision and recall against the simulated prior's injected
    /// failures (as in `run.json`; empty for a real prior).
    pub pruner_scores: Vec<gsgtrack_prune::PrunerScore>,
}

/// Runs the tracker over the sequence folder `seq_dir` into `out` (the
/// layout of [`crate::outputs`]): checks every input first, resumes from
/// `out`'s checkpoint when asked and it matches, writes a checkpoint every
/// `cfg.checkpoint_every` frames, and the outputs at the end.
pub fn track_sequence(
    cfg: &TrackerConfig,
    seq_dir: &Path,
    out: &Path,
    opts: &RunOptions,
) -> Result<RunSummary> {
    let (prior_choice, resume, limit, progress) =
        (&opts.prior, opts.resume, opts.limit, opts.progress);
    let prior_spec = prior_choice.to_string();
    if let Some(layout) = crate::convert::detect_layout(seq_dir)
        && layout != crate::convert::Layout::Sequence
    {
        bail!(
            "{} holds a {} layout; convert it first: gsgtrack convert --from {} --in {} --out SEQ (gsgtrack run --seq does that by itself; from code: convert::prepare_input)",
            seq_dir.display(),
            layout.name(),
            layout.name(),
            seq_dir.display()
        );
    }
    let seq = Sequence::open(seq_dir)?;
    let n = limit.map_or(seq.len(), |l| l.min(seq.len()));
    if n == 0 {
        bail!("{}: no frames to track", seq_dir.display());
    }
    validate_sequence(&seq, n, prior_choice, cfg, &opts.masks)?;
    let prior = prior_choice.build(&seq, cfg)?;
    std::fs::create_dir_all(out.join("poses"))
        .with_context(|| format!("cannot create {}", out.display()))?;
    // A run killed between a write and its rename leaves a `.tmp` beside
    // the target; this run writes those files again.
    for dir in [out.to_path_buf(), out.join("poses")] {
        gsgtrack_geom::io::remove_temporaries(&dir)
            .with_context(|| format!("cannot clear temporaries in {}", dir.display()))?;
    }
    let ckpt_path = out.join(CHECKPOINT_FILE);
    let seq_name = seq.dir.display().to_string();
    let opened = gsgtrack_splat::backend::open(cfg.renderer)?;
    eprintln!("renderer: {}", opened.message);
    let renderer_name = opened.renderer.name();
    let mut resumed_background = None;
    let mut tracker = if resume && ckpt_path.is_file() {
        let c = Checkpoint::read(&ckpt_path)?;
        if !c.matches(cfg, &seq.dir, prior_choice) {
            bail!(
                "{} was written for another configuration, sequence or prior; remove it or drop --resume",
                ckpt_path.display()
            );
        }
        if c.masks != opts.masks.spelling() {
            bail!(
                "{} was written with masks from {}, this run takes them from {}; remove it or drop --resume",
                ckpt_path.display(),
                c.masks,
                opts.masks.spelling()
            );
        }
        resumed_background = c.mask_background;
        Tracker::from_state(cfg.clone(), prior, opened.renderer, c.state)?
    } else {
        if resume {
            eprintln!(
                "note: {} not found, starting from the first frame",
                ckpt_path.display()
            );
        }
        Tracker::new(cfg.clone(), prior, opened.renderer)?
    };
    let save_checkpoint = |tracker: &Tracker<Box<dyn Renderer + Send>>,
                           background: Option<&ColourModel>|
     -> Result<()> {
        Checkpoint {
            config: cfg.clone(),
            sequence: seq_name.clone(),
            prior: prior_spec.clone(),
            state: tracker.state(),
            masks: opts.masks.spelling(),
            mask_background: background.cloned(),
        }
        .write(&ckpt_path)
    };
    let start = tracker.frames_done();
    let bar = if progress {
        let b = ProgressBar::new(n as u64);
        b.set_style(
            ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        b.set_prefix("track");
        b.set_position(start as u64);
        b
    } else {
        ProgressBar::hidden()
    };
    let t0 = Instant::now();
    let want_depth = matches!(cfg.scale, ScaleConfig::FirstFrameDepth);
    let given = cfg.tracking.method == gsgtrack_track::tracking::TrackingMethod::Given;
    // A resumed run goes on with the checkpoint's background colours, so it
    // repeats an uninterrupted one.
    let propagation_config = match &opts.masks {
        MaskSource::Propagate { config, .. } => config.clone(),
        MaskSource::PerFrame => PropagationConfig::default(),
    };
    let mut propagation = Propagation {
        masks: MaskPropagator::new(propagation_config, resumed_background),
        ious: Vec::new(),
    };
    for i in start..n {
        if i > start && opts.interrupt.as_ref().is_some_and(Interrupt::requested) {
            bar.finish_and_clear();
            save_checkpoint(&tracker, propagation.masks.background())?;
            return Err(PipelineError::Interrupted {
                frame: i,
                checkpoint: ckpt_path,
            });
        }
        let rgb = seq.rgb(i)?;
        let mask = frame_mask(
            &mut tracker,
            &seq,
            i,
            &rgb,
            &opts.masks,
            out,
            &mut propagation,
        )?;
        let frame = load_frame(&seq, i, rgb, want_depth && i == 0, mask)?;
        let r = match given {
            false => tracker.step(&frame),
            true => {
                // Checked by `validate_sequence`.
                let pose = seq
                    .pose(i)?
                    .with_context(|| format!("frame {i} ({}) has no pose", seq.frames[i]))?;
                tracker.step_at(&frame, pose)
            }
        }
        .with_context(|| format!("frame {i} ({})", seq.frames[i]))?;
        write_pose(
            &out.join("poses").join(format!("{}.txt", seq.frames[i])),
            &r.cam_from_obj,
        )?;
        let done = i + 1 - start;
        bar.set_position((i + 1) as u64);
        bar.set_message(format!(
            "{:.2} fps, loss {:.4}, {} Gaussians{}",
            done as f64 / t0.elapsed().as_secs_f64(),
            r.tracking_loss,
            r.gaussians,
            if r.keyframe { ", keyframe" } else { "" }
        ));
        if cfg.checkpoint_every > 0 && (i + 1) % cfg.checkpoint_every == 0 && i + 1 < n {
            save_checkpoint(&tracker, propagation.masks.background())?;
        }
    }
    bar.finish_and_clear();
    if n < seq.len() {
        // Stopped early (--frames): keep a checkpoint so --resume goes on.
        save_checkpoint(&tracker, propagation.masks.background())?;
    } else if ckpt_path.is_file() {
        std::fs::remove_file(&ckpt_path)
            .with_context(|| format!("cannot remove {}", ckpt_path.display()))?;
    }
    // The final refinement (after the checkpoint: a resumed run refines
    // its own end) counts in the frame rate.
    let final_iterations = tracker.config().mapping.final_iterations;
    if final_iterations > 0 && progress {
        eprintln!(
            "refining the model over {} keyframes ({final_iterations} iterations)",
            tracker.keyframes().len()
        );
    }
    let t_final = Instant::now();
    let final_loss = tracker.refine_final().context("final refinement")?;
    let final_refinement = final_loss.map(|loss| crate::outputs::FinalRefinement {
        iterations: final_iterations,
        keyframes: tracker.keyframes().len(),
        loss,
        seconds: t_final.elapsed().as_secs_f64(),
    });
    let elapsed = t0.elapsed().as_secs_f64();
    render_estimated_views(&mut tracker, &seq, out)?;
    let kf: Vec<(usize, _)> = tracker
        .keyframes()
        .as_slice()
        .iter()
        .map(|k| (k.view.frame, k.cam_from_obj))
        .collect();
    crate::outputs::write_transforms_json(&kf, &seq, out)?;
    let rec = tracker.finish();
    write_reconstruction(&rec, &seq, out)?;
    let keyframes = rec.results.iter().filter(|r| r.keyframe).count();
    let tracked = n - start;
    let fps = tracked as f64 / elapsed.max(1e-9);
    let count = |s: FrameStatus| rec.results.iter().filter(|r| r.status == s).count();
    let (lost, relocalisations) = (count(FrameStatus::Lost), count(FrameStatus::Relocalised));
    let ious = &propagation.ious;
    let mean_iou = (!ious.is_empty()).then(|| ious.iter().sum::<f64>() / ious.len() as f64);
    let pruner_scores = gsgtrack_prune::score_pruners(rec.results.iter().flat_map(|r| &r.pruning));
    let report = RunReport {
        config: cfg.clone(),
        edges_pruned: rec
            .results
            .iter()
            .flat_map(|r| &r.pruning)
            .filter(|p| !p.keep)
            .count(),
        final_refinement,
        fps,
        frames: n,
        gaussians: rec.model.len(),
        keyframes,
        lost,
        object_diameter_m: rec.diameter,
        peak_rss_mib: peak_rss_mib(),
        propagated_mask_iou: mean_iou,
        pruner_scores: pruner_scores.clone(),
        per_frame: rec.results,
        prior: prior_spec,
        relocalisations,
        renderer: renderer_name.to_string(),
        resumed_at: start,
        seconds: elapsed,
        sequence: seq_name,
    };
    report.write(&out.join(RUN_JSON))?;
    Ok(RunSummary {
        frames: n,
        fps,
        keyframes,
        propagated_mask_iou: mean_iou,
        pruner_scores,
    })
}

/// The process's peak resident memory, MiB (Linux's VmHWM; `None`
/// elsewhere).
pub fn peak_rss_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

/// Masks of the frames after the first, propagated from the model at the
/// tracker's predicted pose and the frame's colours
/// ([`gsgtrack_track::masks::propagate_mask`], whose rule and limits its
/// documentation gives): what `gsgtrack run --mask FIRST.png` does, for
/// embedders that feed frames themselves.
#[derive(Clone, Debug)]
pub struct MaskPropagator {
    config: PropagationConfig,
    /// The object's colours, from the first frame's mask (built when first
    /// needed).
    object: Option<ColourModel>,
    /// The background's, learnt frame by frame (saved in checkpoints).
    background: Option<ColourModel>,
}

impl MaskPropagator {
    /// A propagator with `config`, going on from `background` (a
    /// checkpoint's background colours) when given.
    pub fn new(config: PropagationConfig, background: Option<ColourModel>) -> Self {
        Self {
            config,
            object: None,
            background,
        }
    }

    /// The background colours learnt so far (what a checkpoint keeps).
    pub fn background(&self) -> Option<&ColourModel> {
        self.background.as_ref()
    }

    /// The mask of the frame with colours `rgb` (interleaved, `width x
    /// height`, intrinsics `intrinsics`), or `None` when the tracker has no
    /// pose to predict from yet. `first` gives the first frame's colours
    /// and mask; it is called once, when the object's colours are first
    /// needed.
    pub fn propagate<R: Renderer>(
        &mut self,
        tracker: &mut Tracker<R>,
        intrinsics: gsgtrack_splat::Intrinsics,
        (rgb, width, height): (&[f32], usize, usize),
        first: impl FnOnce() -> Result<(Vec<f32>, Vec<bool>)>,
    ) -> Result<Option<Vec<bool>>> {
        let Some(pose) = tracker.predicted_pose() else {
            return Ok(None);
        };
        let object = match &mut self.object {
            Some(o) => o,
            slot => {
                let (first_rgb, first_mask) = first()?;
                slot.insert(ColourModel::from_masked(
                    &first_rgb,
                    &first_mask,
                    self.config.bins,
                ))
            }
        };
        let background = self
            .background
            .get_or_insert_with(|| ColourModel::new(object.bins()));
        let cam = Camera::new(intrinsics, width, height, pose.cast())?;
        let render = tracker.render(&cam)?;
        let p = propagate_mask(
            rgb,
            &render.alpha,
            width,
            height,
            object,
            background,
            &self.config,
        );
        Ok(Some(p.mask))
    }
}

/// What mask propagation carries from frame to frame in a run.
struct Propagation {
    masks: MaskPropagator,
    /// IoU of each propagated mask against the sequence's own, where it
    /// has one.
    ious: Vec<f64>,
}

/// Frame `i`'s mask under `source`: `None` to read `masks/` (per frame),
/// else the mask given (the first frame's) or propagated from the frame's
/// colours `rgb` (written to `OUT/masks/NAME.png`).
fn frame_mask<R: Renderer>(
    tracker: &mut Tracker<R>,
    seq: &Sequence,
    i: usize,
    rgb: &[f32],
    source: &MaskSource,
    out: &Path,
    state: &mut Propagation,
) -> Result<Option<Vec<bool>>> {
    let MaskSource::Propagate { first, .. } = source else {
        return Ok(None);
    };
    let first_mask = || -> Result<Vec<bool>> {
        match first {
            Some(p) => Ok(seq.mask_file(p)?),
            None => seq.mask(0)?.with_context(|| {
                format!(
                    "{}/masks/{}.png is missing (the first frame's mask)",
                    seq.dir.display(),
                    seq.frames[0]
                )
            }),
        }
    };
    if i == 0 {
        return first_mask().map(Some);
    }
    let Some(mask) = state.masks.propagate(
        tracker,
        seq.intrinsics,
        (rgb, seq.width, seq.height),
        || Ok((seq.rgb(0)?, first_mask()?)),
    )?
    else {
        return Ok(None);
    };
    if let Some(truth) = seq.mask(i)? {
        state.ious.push(mask_iou(&mask, &truth));
    }
    let dir = out.join("masks");
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let bytes: Vec<u8> = mask.iter().map(|&m| if m { 255 } else { 0 }).collect();
    write_gray8(
        &dir.join(format!("{}.png", seq.frames[i])),
        seq.width,
        seq.height,
        &bytes,
    )?;
    Ok(Some(mask))
}
