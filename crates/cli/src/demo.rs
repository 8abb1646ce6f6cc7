//! `gsgtrack demo`: synthesise, track, evaluate, report.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use gsgtrack_eval::io::Sequence;
use gsgtrack_eval::report::{EvalOptions, Prediction, evaluate, model_from_mesh, write_report};
use gsgtrack_eval::synth::mesh::Mesh;
use gsgtrack_eval::synth::{Preset, SynthParams, Synthesizer};
use gsgtrack_track::TrackerConfig;

/// The demo's configuration (configs/demo.toml, compiled in).
pub const DEMO_CONFIG: &str = include_str!("../../../configs/demo.toml");

/// Arguments of `demo`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Output folder: sequence/, track/, report/ (created).
    #[arg(long, default_value = "gsgtrack-demo")]
    out: PathBuf,
    /// Frames to synthesise and track.
    #[arg(long, default_value_t = 60)]
    frames: usize,
    /// Object mesh (default: the shipped mustard bottle).
    #[arg(long)]
    object: Option<PathBuf>,
    /// Seed of the synthetic sequence.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[command(flatten)]
    set: crate::run::SetArg,
    #[command(flatten)]
    renderer: crate::run::RendererArg,
}

/// The shipped asset `name`, looked up in the working directory's
/// `assets/ycb/` first, then next to the sources this binary was built from.
pub fn asset(name: &str) -> PathBuf {
    let here = Path::new("assets/ycb").join(name);
    if here.is_file() {
        return here;
    }
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../assets/ycb")
        .join(name)
}

/// Synthesises `frames` ho3d frames of `mesh_path` into `dir` (at the demo's
/// 320 x 240, f = 307, a quarter of the pixels of HO3D's 640 x 480).
pub fn synthesise(mesh_path: &Path, frames: usize, seed: u64, dir: &Path) -> Result<Mesh> {
    let mesh = Mesh::read_gltf(mesh_path)?;
    let mut p = SynthParams::new(Preset::Ho3d, frames, seed);
    p.width = 320;
    p.height = 240;
    p.focal = 307.0;
    let name = mesh_path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    Synthesizer::new(&mesh, p)?.write(dir, &name, |_, _| {})?;
    Ok(mesh)
}

pub fn run(a: Args) -> Result<()> {
    let t0 = Instant::now();
    let mut cfg = a
        .set
        .apply(TrackerConfig::from_toml(DEMO_CONFIG, "configs/demo.toml")?)?;
    a.renderer.apply(&mut cfg);
    let object = a
        .object
        .clone()
        .unwrap_or_else(|| asset("006_mustard_bottle_textured.gltf"));
    let seq_dir = a.out.join("sequence");
    eprintln!(
        "demo: synthesising {} ho3d frames of {} ...",
        a.frames,
        object.display()
    );
    let mesh = synthesise(&object, a.frames, a.seed, &seq_dir)
        .with_context(|| format!("cannot synthesise from {}", object.display()))?;
    let track_dir = a.out.join("track");
    let s = crate::run::track_sequence(&cfg, &seq_dir, &track_dir, "simulated", false, None, true)?;
    let gt = Sequence::open(&seq_dir)?;
    let pred = Prediction::open(&track_dir, &gt.frames)?;
    let e = evaluate(
        &gt,
        &pred,
        &model_from_mesh(&mesh, 50_000),
        &EvalOptions::default(),
    )?;
    let report = a.out.join("report");
    write_report(
        &report,
        "demo: ho3d mustard bottle (simulated prior, reference profile)",
        &e,
    )?;
    let m = &e.summary;
    let opt = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.2}"));
    println!(
        "gsgtrack demo: {} frames of the mustard bottle, simulated DUSt3R-like prior (reference profile)",
        s.frames
    );
    println!(
        "  ADD-S AUC {:.2}  ADD AUC {:.2}  (VOCap, [0, {} m])",
        m.adds_auc, m.add_auc, m.auc_max_m
    );
    println!(
        "  mean rotation error {:.2} deg, APE {:.2} cm",
        m.mean_rotation_error_deg, m.ape_cm
    );
    println!(
        "  PSNR {} dB  SSIM {}  Chamfer {} cm",
        opt(m.psnr),
        m.ssim.map_or("-".into(), |x| format!("{x:.3}")),
        opt(m.chamfer_cm)
    );
    println!(
        "  tracking {:.2} fps, {} keyframes; total {:.0} s",
        s.fps,
        s.keyframes,
        t0.elapsed().as_secs_f64()
    );
    println!("  report: {}", report.join("index.html").display());
    Ok(())
}
