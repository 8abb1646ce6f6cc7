//! `gsgtrack run`: track a sequence folder and write the outputs; the
//! runner shared with `demo` and `bench track`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use gsgtrack_eval::io::image::write_rgb8;
use gsgtrack_eval::io::text::write_atomic;
use gsgtrack_eval::io::{BopResult, Sequence, write_bop_csv, write_pose, write_tum};
use gsgtrack_eval::metrics::voxel_downsample;
use gsgtrack_graph::structure::Pinhole;
use gsgtrack_lie::LieGroup;
use gsgtrack_splat::{Backend, Camera, Intrinsics, Renderer};
use gsgtrack_track::prior::{FilePrior, GroundTruthFrame, PairPrior, SimulatedPrior};
use gsgtrack_track::{Frame, Tracker, TrackerConfig, TrackerState};
use indicatif::{ProgressBar, ProgressStyle};

/// Track a sequence and write poses, the 3DGS model, the fused point cloud
/// and run.json.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Tracker configuration (TOML), e.g. configs/gsgtrack.toml (default:
    /// the built-in defaults, which equal configs/gsgtrack.toml).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Sequence folder: rgb/, masks/, cam_K.txt (and depth/, annotated_poses/
    /// for the simulated prior and the first-frame scale).
    #[arg(long)]
    pub seq: PathBuf,
    /// Output folder (created).
    #[arg(long)]
    pub out: PathBuf,
    /// Pair prior: `simulated` (from the sequence's ground truth) or
    /// `file:DIR` (pairs precomputed by scripts/dust3r_pairs.py).
    #[arg(long, default_value = "simulated")]
    pub prior: String,
    /// Continue from OUT/checkpoint.json (same configuration and sequence).
    #[arg(long)]
    pub resume: bool,
    /// Track only the first N frames.
    #[arg(long)]
    pub frames: Option<usize>,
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
    #[arg(long = "renderer", value_name = "cpu|wgpu|auto", value_parser = parse_backend)]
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

/// `--renderer`'s values.
fn parse_backend(s: &str) -> Result<Backend, String> {
    s.parse()
}

/// What a run produced, for the callers that evaluate it.
pub struct RunSummary {
    /// Frames tracked.
    pub frames: usize,
    /// Frames per second (tracking only).
    pub fps: f64,
    /// Keyframes.
    pub keyframes: usize,
}

fn prior_for(spec: &str, seq: &Sequence, cfg: &TrackerConfig) -> Result<Box<dyn PairPrior>> {
    if spec == "simulated" {
        let seq = seq.clone();
        let source = Box::new(move |i: usize| {
            use gsgtrack_track::TrackError;
            // A read error, or the ground truth the prior is built from missing.
            fn need<T>(
                r: Result<Option<T>, gsgtrack_eval::EvalError>,
                file: String,
            ) -> Result<T, TrackError> {
                r.map_err(|e| TrackError::Prior(e.to_string()))?
                    .ok_or_else(|| TrackError::Prior(format!("the simulated prior needs {file}")))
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
    } else if let Some(dir) = spec.strip_prefix("file:") {
        Ok(Box::new(FilePrior::new(dir)?))
    } else {
        bail!("--prior must be 'simulated' or 'file:DIR', got '{spec}'")
    }
}

fn pinhole(k: &Intrinsics) -> Pinhole {
    Pinhole::new(
        f64::from(k.fx),
        f64::from(k.fy),
        f64::from(k.cx),
        f64::from(k.cy),
    )
}

/// Checks every input file of the first `n` frames before anything is
/// tracked or written, so that a bad sequence stops at once with the file
/// named: PNG headers (readable, one size; depth 16-bit single-channel),
/// every mask present and none covering the whole image, the first mask not
/// empty, and the ground truth the simulated prior and the first-frame
/// scale need (annotated poses parsed: finite and rigid).
pub fn validate_sequence(
    seq: &Sequence,
    n: usize,
    prior_spec: &str,
    cfg: &TrackerConfig,
) -> Result<()> {
    use gsgtrack_eval::io::image::png_header;
    let size = (seq.width, seq.height);
    let sized = |p: &Path, what: &str| -> Result<(usize, u8)> {
        let (w, h, c, d) = png_header(p)?;
        if (w, h) != size {
            bail!(
                "{}: {what} is {w}x{h}, the sequence's frames are {}x{} (rgb/{}.png)",
                p.display(),
                size.0,
                size.1,
                seq.frames[0]
            );
        }
        Ok((c, d))
    };
    let simulated = prior_spec == "simulated";
    let first_depth = matches!(
        cfg.scale,
        gsgtrack_track::config::ScaleConfig::FirstFrameDepth
    );
    for (i, name) in seq.frames.iter().enumerate().take(n) {
        let file = |sub: &str, ext: &str| seq.dir.join(sub).join(format!("{name}.{ext}"));
        sized(&file("rgb", "png"), "the image")?;
        let mask_path = file("masks", "png");
        if !mask_path.is_file() {
            bail!(
                "{} is missing (the tracker needs a mask per frame; an empty mask marks the object as not visible)",
                mask_path.display()
            );
        }
        sized(&mask_path, "the mask")?;
        let mask = seq.mask(i)?.unwrap_or_default();
        let on = mask.iter().filter(|&&m| m).count();
        if on == mask.len() {
            bail!(
                "{}: the mask covers the whole image; expected the object only, non-zero on the object (is it inverted?)",
                mask_path.display()
            );
        }
        if i == 0 && on == 0 {
            bail!(
                "{}: the first frame's mask is empty; the object must be visible in the first frame",
                mask_path.display()
            );
        }
        if simulated || (i == 0 && first_depth) {
            let d = file("depth", "png");
            if !d.is_file() {
                bail!(
                    "{} is missing ({})",
                    d.display(),
                    if simulated {
                        "the simulated prior is made from the sequence's depth and poses; use --prior file:DIR for a sequence without them"
                    } else {
                        "scale.source = \"first_frame_depth\" needs the first frame's depth; or set scale.source = \"object_diameter\""
                    }
                );
            }
            let (c, bits) = sized(&d, "the depth map")?;
            if c != 1 || bits != 16 {
                bail!(
                    "{}: depth must be a 16-bit single-channel PNG (millimetres), got {bits}-bit with {c} channel(s)",
                    d.display()
                );
            }
        }
        if simulated {
            let p = file("annotated_poses", "txt");
            if !p.is_file() {
                bail!(
                    "{} is missing (the simulated prior needs the ground-truth poses; use --prior file:DIR for a sequence without them)",
                    p.display()
                );
            }
            gsgtrack_eval::io::text::read_pose(&p)?;
        }
    }
    Ok(())
}

fn load_frame(seq: &Sequence, i: usize, want_depth: bool) -> Result<Frame> {
    let rgb = seq.rgb(i)?;
    let mask = seq.mask(i)?.with_context(|| format!("{}/masks/{}.png is missing (the tracker needs a mask per frame; an empty mask marks the object as not visible)", seq.dir.display(), seq.frames[i]))?;
    let depth = if want_depth { seq.depth(i)? } else { None };
    Ok(Frame {
        index: i,
        width: seq.width,
        height: seq.height,
        rgb,
        mask,
        intrinsics: pinhole(&seq.intrinsics),
        depth,
    })
}

/// The checkpoint layout's version: bumped whenever `TrackerState` or this
/// struct changes shape, so an old checkpoint is refused by name instead of
/// misread.
const CHECKPOINT_FORMAT: u32 = 1;

/// The checkpoint: the whole tracker state (3DGS model, optimiser moments,
/// structure graph, keyframes, random generator, per-frame results) plus
/// what it was computed from.
#[derive(serde::Serialize, serde::Deserialize)]
struct Checkpoint {
    /// [`CHECKPOINT_FORMAT`] of the build that wrote it (0: before versions).
    #[serde(default)]
    format: u32,
    config: TrackerConfig,
    sequence: String,
    prior: String,
    state: TrackerState,
}

impl Checkpoint {
    /// Reads `path`, checking the format version first (from a header-only
    /// pass that skips the state), so a checkpoint of another layout is
    /// named as such rather than reported as unreadable.
    fn read(path: &Path) -> Result<Self> {
        /// Just the version (every other field is skipped unparsed).
        #[derive(serde::Deserialize)]
        struct Header {
            #[serde(default)]
            format: u32,
        }
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        let format = serde_json::from_str::<Header>(&text).map_or(0, |h| h.format);
        if format != CHECKPOINT_FORMAT {
            bail!(
                "{} has checkpoint format {format}, this build reads format {CHECKPOINT_FORMAT}; remove it or drop --resume",
                path.display()
            );
        }
        serde_json::from_str(&text)
            .with_context(|| format!("{} is not a checkpoint", path.display()))
    }

    /// Whether it was written for this configuration, sequence folder and
    /// prior. The renderer is not compared: a run may resume on another
    /// backend.
    fn matches(&self, cfg: &TrackerConfig, seq_dir: &Path, prior_spec: &str) -> bool {
        let same_renderer = TrackerConfig {
            renderer: self.config.renderer,
            ..cfg.clone()
        };
        self.config == same_renderer
            && self.sequence == seq_dir.display().to_string()
            && self.prior == prior_spec
    }
}

/// Whether `out` holds a checkpoint that `--resume` can continue with this
/// configuration, sequence and prior.
pub fn resumable(cfg: &TrackerConfig, seq_dir: &Path, out: &Path, prior_spec: &str) -> bool {
    Checkpoint::read(&out.join("checkpoint.json"))
        .is_ok_and(|c| c.matches(cfg, seq_dir, prior_spec))
}

/// Runs the tracker over `seq` into `out`; `progress` shows a bar.
pub fn track_sequence(
    cfg: &TrackerConfig,
    seq_dir: &Path,
    out: &Path,
    prior_spec: &str,
    resume: bool,
    limit: Option<usize>,
    progress: bool,
) -> Result<RunSummary> {
    let seq = Sequence::open(seq_dir)?;
    let n = limit.map_or(seq.len(), |l| l.min(seq.len()));
    if n == 0 {
        bail!("{}: no frames to track", seq_dir.display());
    }
    validate_sequence(&seq, n, prior_spec, cfg)?;
    let prior = prior_for(prior_spec, &seq, cfg)?;
    std::fs::create_dir_all(out.join("poses"))
        .with_context(|| format!("cannot create {}", out.display()))?;
    let ckpt_path = out.join("checkpoint.json");
    let seq_name = seq.dir.display().to_string();
    let opened = gsgtrack_splat::backend::open(cfg.renderer)?;
    eprintln!("renderer: {}", opened.message);
    let renderer_name = opened.renderer.name();
    let mut tracker = if resume && ckpt_path.is_file() {
        let c = Checkpoint::read(&ckpt_path)?;
        if !c.matches(cfg, &seq.dir, prior_spec) {
            bail!(
                "{} was written for another configuration, sequence or prior; remove it or drop --resume",
                ckpt_path.display()
            );
        }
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
    let save_checkpoint = |tracker: &Tracker<Box<dyn Renderer + Send>>| -> Result<()> {
        let c = Checkpoint {
            format: CHECKPOINT_FORMAT,
            config: cfg.clone(),
            sequence: seq_name.clone(),
            prior: prior_spec.to_string(),
            state: tracker.state(),
        };
        Ok(write_atomic(&ckpt_path, &serde_json::to_string(&c)?)?)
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
    let want_depth = matches!(
        cfg.scale,
        gsgtrack_track::config::ScaleConfig::FirstFrameDepth
    );
    for i in start..n {
        let frame = load_frame(&seq, i, want_depth && i == 0)?;
        let r = tracker
            .step(&frame)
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
            save_checkpoint(&tracker)?;
        }
    }
    bar.finish_and_clear();
    let elapsed = t0.elapsed().as_secs_f64();
    if n < seq.len() {
        // Stopped early (--frames): keep a checkpoint so --resume goes on.
        save_checkpoint(&tracker)?;
    } else if ckpt_path.is_file() {
        std::fs::remove_file(&ckpt_path)
            .with_context(|| format!("cannot remove {}", ckpt_path.display()))?;
    }
    // Renders at the ground-truth views (aligned by the first frame).
    let results = tracker.results().to_vec();
    if let (Ok(Some(g0)), Some(first)) = (seq.pose(0), results.first()) {
        std::fs::create_dir_all(out.join("renders"))?;
        let fix = g0.inverse() * first.cam_from_obj;
        for (i, name) in seq.frames.iter().enumerate().take(n) {
            if let Some(gi) = seq.pose(i)? {
                let cam = Camera::new(seq.intrinsics, seq.width, seq.height, (gi * fix).cast())?;
                let img = tracker.render(&cam)?;
                write_rgb8(
                    &out.join("renders").join(format!("{name}.png")),
                    seq.width,
                    seq.height,
                    &img.rgb,
                )?;
            }
        }
    }
    let rec = tracker.finish();
    gsgtrack_splat::ply::write(&rec.model, out.join("model.ply"))?;
    let fused = voxel_downsample(&rec.fused_points, 0.005);
    let fused_f32: Vec<[f32; 3]> = fused
        .iter()
        .map(|p| [p[0] as f32, p[1] as f32, p[2] as f32])
        .collect();
    gsgtrack_splat::ply::write_points(out.join("points.ply"), &fused_f32, None)?;
    let tum: Vec<(f64, gsgtrack_lie::SE3<f64>)> = rec
        .results
        .iter()
        .map(|r| (r.frame as f64, r.cam_from_obj.inverse()))
        .collect();
    write_tum(&out.join("trajectory_obj_from_cam.tum"), &tum)?;
    let bop: Vec<BopResult> = rec
        .results
        .iter()
        .map(|r| BopResult {
            scene_id: 0,
            im_id: r.frame as u32,
            obj_id: 1,
            score: r.iou,
            cam_from_obj: r.cam_from_obj,
            time: r.seconds.total,
        })
        .collect();
    write_bop_csv(&out.join("results_bop.csv"), &bop)?;
    let keyframes = rec.results.iter().filter(|r| r.keyframe).count();
    let tracked = n - start;
    let fps = tracked as f64 / elapsed.max(1e-9);
    let run = serde_json::json!({
        "sequence": seq_name,
        "prior": prior_spec,
        "renderer": renderer_name,
        "config": cfg,
        "frames": n,
        "resumed_at": start,
        "seconds": elapsed,
        "fps": fps,
        "keyframes": keyframes,
        "relocalisations": rec.results.iter().filter(|r| r.status == gsgtrack_track::FrameStatus::Relocalised).count(),
        "lost": rec.results.iter().filter(|r| r.status == gsgtrack_track::FrameStatus::Lost).count(),
        "edges_pruned": rec.results.iter().flat_map(|r| &r.pruning).filter(|p| !p.keep).count(),
        "gaussians": rec.model.len(),
        "peak_rss_mib": peak_rss_mib(),
        "object_diameter_m": rec.diameter,
        "per_frame": rec.results,
    });
    write_atomic(&out.join("run.json"), &format!("{run:#}\n"))?;
    Ok(RunSummary {
        frames: n,
        fps,
        keyframes,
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

pub fn run(a: Args) -> Result<()> {
    let mut cfg = load_config(a.config.as_deref(), &a.set)?;
    a.renderer.apply(&mut cfg);
    let s = track_sequence(&cfg, &a.seq, &a.out, &a.prior, a.resume, a.frames, !a.quiet)?;
    println!(
        "tracked {} frames ({} keyframes) at {:.2} fps into {}",
        s.frames,
        s.keyframes,
        s.fps,
        a.out.display()
    );
    Ok(())
}
