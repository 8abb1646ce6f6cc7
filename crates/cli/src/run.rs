//! `gsgtrack run`: track a sequence folder and write the outputs (the
//! runner is `gsgtrack_pipeline::track_sequence`); the flags shared by the
//! commands that track.

use std::path::{Path, PathBuf};

use anyhow::Result;
use gsgtrack_pipeline::video::input_sequence;
use gsgtrack_pipeline::{
    Interrupt, MaskSource, PipelineError, PriorChoice, RunOptions, track_sequence,
};
use gsgtrack_splat::Backend;
use gsgtrack_track::TrackerConfig;
use gsgtrack_track::masks::PropagationConfig;

/// Track a sequence and write poses, the 3DGS model, the fused point cloud
/// and run.json.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Tracker configuration (TOML), e.g. configs/gsgtrack.toml (default:
    /// the built-in defaults, which equal configs/gsgtrack.toml).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Sequence folder: rgb/ (PNG or JPEG, any frame names in natural
    /// order), masks/ (or only the first frame's: --mask), cam_K.txt (and
    /// depth/, annotated_poses/ for the simulated prior and the first-frame
    /// scale).
    #[arg(long, required_unless_present = "video")]
    pub seq: Option<PathBuf>,
    /// A video file instead of --seq: decoded by ffmpeg into OUT/input/
    /// (every frame, with its presentation time), with --intrinsics and
    /// --mask (the first frame's mask; later ones are propagated).
    #[arg(long, conflicts_with = "seq", requires_all = ["intrinsics", "mask"])]
    pub video: Option<PathBuf>,
    /// The camera of --video: a cam_K.txt (3x3, OpenCV convention).
    #[arg(long, requires = "video", value_name = "cam_K.txt")]
    pub intrinsics: Option<PathBuf>,
    /// Output folder (created).
    #[arg(long)]
    pub out: PathBuf,
    /// Pair prior: `simulated` (from the sequence's ground truth),
    /// `file:DIR` (pairs precomputed by scripts/dust3r_pairs.py) or
    /// `worker:COMMAND` (a subprocess asked for each pair as the tracker
    /// needs it, protocol gsgtrack-prior/1: e.g. `worker:python
    /// scripts/dust3r_worker.py --weights W`).
    #[arg(long, default_value = "simulated", value_parser = str::parse::<PriorChoice>)]
    pub prior: PriorChoice,
    /// Continue from OUT/checkpoint.bin (same configuration and sequence).
    #[arg(long)]
    pub resume: bool,
    /// Track only the first N frames.
    #[arg(long)]
    pub frames: Option<usize>,
    /// The first frame's object mask (PNG, non-zero = object); every later
    /// frame's mask is then propagated from the model rendered at the
    /// predicted pose and refined by colour (written to OUT/masks/; see
    /// gsgtrack_track::masks for the rule and its limits). masks/ files of
    /// later frames, if any, are only compared with.
    #[arg(long, value_name = "FIRST.png")]
    pub mask: Option<PathBuf>,
    /// Propagate the masks as --mask does, the first frame's taken from
    /// masks/.
    #[arg(long, conflicts_with = "mask")]
    pub propagate_masks: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    #[command(flatten)]
    pub set: SetArg,
    #[command(flatten)]
    pub renderer: RendererArg,
}

/// `--set KEY=VALUE`, shared by the commands that take a configuration
/// (`run`, `demo`, `bench track`, `ablate`).
#[derive(clap::Args, Debug, Default)]
pub struct SetArg {
    /// Override one configuration value, after --config: a dotted TOML key
    /// and a TOML value, e.g. --set tracking.iterations=30 --set
    /// graph.enabled=false --set crop.size=[96,96]. Repeatable, applied in
    /// order; unknown keys and ill-typed values are refused by name.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

impl SetArg {
    /// `cfg` with the overrides applied (and validated).
    pub fn apply(&self, cfg: TrackerConfig) -> Result<TrackerConfig> {
        Ok(cfg.with_overrides(&self.set)?)
    }
}

/// The configuration of `--config` (or the defaults) with `--set` applied.
pub fn load_config(path: Option<&Path>, set: &SetArg) -> Result<TrackerConfig> {
    let cfg = match path {
        Some(p) => TrackerConfig::load(p)?,
        None => TrackerConfig::default(),
    };
    set.apply(cfg)
}

/// `--renderer`, shared by the commands that track (`run`, `demo`,
/// `bench track`).
#[derive(clap::Args, Debug)]
pub struct RendererArg {
    /// Rasterizer, overriding the configuration's `renderer`: `cpu`,
    /// `wgpu` (fails when wgpu finds no adapter) or `auto` (a hardware GPU
    /// when there is one, else the CPU). The choice is printed.
    #[arg(long = "renderer", value_name = "cpu|wgpu|auto", value_parser = str::parse::<Backend>)]
    pub backend: Option<Backend>,
}

impl RendererArg {
    /// Writes the flag, when given, into `cfg`.
    pub fn apply(&self, cfg: &mut TrackerConfig) {
        if let Some(b) = self.backend {
            cfg.renderer = b;
        }
    }
}

/// The exit status of a run stopped by Ctrl-C (128 + SIGINT, as a shell
/// reports it).
const INTERRUPTED_EXIT: i32 = 130;

/// Ctrl-C (SIGINT) as a stop request: the first asks the run to stop
/// before the next frame, keeping a checkpoint; a second, while the first
/// is pending, ends the process at once. `None` (Ctrl-C kills, as before)
/// if the handler cannot be installed.
fn stop_on_ctrl_c() -> Option<Interrupt> {
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};
    let flag = Arc::new(AtomicBool::new(false));
    let sigint = signal_hook::consts::SIGINT;
    // Registered first, so it sees the flag before the second handler
    // sets it: a repeated Ctrl-C exits.
    signal_hook::flag::register_conditional_shutdown(sigint, INTERRUPTED_EXIT, flag.clone())
        .ok()?;
    signal_hook::flag::register(sigint, flag.clone()).ok()?;
    Some(Interrupt::new(move || flag.load(Ordering::Relaxed)))
}

pub fn run(a: Args) -> Result<()> {
    let mut cfg = load_config(a.config.as_deref(), &a.set)?;
    a.renderer.apply(&mut cfg);
    let opts = RunOptions {
        prior: a.prior,
        resume: a.resume,
        limit: a.frames,
        progress: !a.quiet,
        masks: if a.mask.is_some() || a.propagate_masks {
            MaskSource::Propagate {
                first: a.mask.clone(),
                config: PropagationConfig::default(),
            }
        } else {
            MaskSource::PerFrame
        },
        interrupt: stop_on_ctrl_c(),
    };
    let video = a.video.as_deref().zip(a.intrinsics.as_deref());
    let seq = input_sequence(a.seq.as_deref(), video, &a.out, a.frames)?;
    let s = match track_sequence(&cfg, &seq, &a.out, &opts) {
        Err(PipelineError::Interrupted { frame, checkpoint }) => {
            eprintln!(
                "stopped (Ctrl-C) before frame {frame}; {} is kept: the same command with --resume goes on",
                checkpoint.display()
            );
            std::process::exit(INTERRUPTED_EXIT);
        }
        r => r?,
    };
    println!(
        "tracked {} frames ({} keyframes) at {:.2} fps into {}",
        s.frames,
        s.keyframes,
        s.fps,
        a.out.display()
    );
    if let Some(iou) = s.propagated_mask_iou {
        println!("propagated masks: mean IoU {iou:.3} against the sequence's masks/");
    }
    Ok(())
}
