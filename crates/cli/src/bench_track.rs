//! `gsgtrack bench track`: the tracker on full-length synthetic `ho3d`
//! sequences of the shipped objects, with accuracy, reconstruction and
//! speed, against a standing-still baseline evaluated in the same run.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use gsgtrack_eval::report::model_from_mesh;
use gsgtrack_eval::synth::{Preset, SynthParams};
use gsgtrack_pipeline::RunOptions;
use gsgtrack_pipeline::flow::{mesh_path, standing_still, synthesise, track_and_evaluate};

/// Options of `bench track`.
#[derive(clap::Args, Debug)]
pub struct TrackArgs {
    /// Tracker configuration (default: the built-in defaults, which equal
    /// configs/gsgtrack.toml).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Frames per sequence.
    #[arg(long, default_value_t = 100)]
    frames: usize,
    /// Objects (shipped glTF names in assets/ycb, or paths).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "006_mustard_bottle_textured.gltf,010_potted_meat_can_textured.gltf"
    )]
    objects: Vec<String>,
    /// Sequence seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Work folder (sequences and tracker outputs are kept there).
    #[arg(long, default_value = "gsgtrack-bench-track")]
    out: PathBuf,
    #[command(flatten)]
    set: crate::run::SetArg,
    #[command(flatten)]
    renderer: crate::run::RendererArg,
}

/// One object's figures.
struct Row {
    name: String,
    frames: usize,
    adds: f64,
    add: f64,
    rot: f64,
    psnr: Option<f64>,
    ssim: Option<f64>,
    chamfer: Option<f64>,
    fps: f64,
    still_adds: f64,
    still_add: f64,
}

pub fn track(a: TrackArgs) -> Result<()> {
    let mut cfg = crate::run::load_config(a.config.as_deref(), &a.set)?;
    a.renderer.apply(&mut cfg);
    let mut rows = Vec::new();
    for obj in &a.objects {
        let path = mesh_path(obj);
        let name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let dir = a.out.join(&name);
        let seq_dir = dir.join("sequence");
        eprintln!(
            "bench track: synthesising {} ho3d frames of {name} (640 x 480) ...",
            a.frames
        );
        let mesh = synthesise(
            &path,
            SynthParams::new(Preset::Ho3d, a.frames, a.seed),
            &seq_dir,
        )?;
        let model = model_from_mesh(&mesh, 50_000);
        let t0 = Instant::now();
        let opts = RunOptions {
            progress: true,
            ..RunOptions::default()
        };
        let x = track_and_evaluate(&cfg, &seq_dir, &dir.join("track"), &opts, &model)?;
        eprintln!(
            "bench track: {name}: {} frames in {:.0} s",
            x.run.frames,
            t0.elapsed().as_secs_f64()
        );
        // The peer: the first frame's pose held for the whole sequence.
        let b = standing_still(&seq_dir, &dir.join("standing-still"), &model)?;
        let m = &x.eval.summary;
        rows.push(Row {
            name,
            frames: x.run.frames,
            adds: m.adds_auc,
            add: m.add_auc,
            rot: m.mean_rotation_error_deg,
            psnr: m.psnr,
            ssim: m.ssim,
            chamfer: m.chamfer_cm,
            fps: x.run.fps,
            still_adds: b.summary.adds_auc,
            still_add: b.summary.add_auc,
        });
    }
    let opt = |v: Option<f64>, d: usize| v.map_or("-".to_string(), |x| format!("{x:.d$}"));
    println!(
        "gsgtrack bench track: synthetic ho3d, simulated prior (reference profile), AUCs over [0, 0.3] m"
    );
    println!(
        "| object | frames | ADD-S AUC | ADD AUC | mean rot. err. deg | PSNR | SSIM | Chamfer cm | fps | standing still ADD-S / ADD |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for r in &rows {
        println!(
            "| {} | {} | {:.2} | {:.2} | {:.1} | {} | {} | {} | {:.2} | {:.2} / {:.2} |",
            r.name,
            r.frames,
            r.adds,
            r.add,
            r.rot,
            opt(r.psnr, 2),
            opt(r.ssim, 3),
            opt(r.chamfer, 2),
            r.fps,
            r.still_adds,
            r.still_add
        );
    }
    Ok(())
}
