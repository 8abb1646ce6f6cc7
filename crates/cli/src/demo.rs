//! `gsgtrack demo`: synthesise, track, evaluate, report
//! (`gsgtrack_pipeline::flow`).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use gsgtrack_eval::report::{model_from_mesh, write_report};
use gsgtrack_eval::synth::{Preset, SynthParams};
use gsgtrack_pipeline::flow::{asset, synthesise, track_and_evaluate};
use gsgtrack_pipeline::{PriorChoice, RunOptions};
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
    // 320 x 240, f = 307: a quarter of the pixels of HO3D's 640 x 480.
    let params = SynthParams {
        width: 320,
        height: 240,
        focal: 307.0,
        ..SynthParams::new(Preset::Ho3d, a.frames, a.seed)
    };
    let mesh = synthesise(&object, params, &seq_dir)
        .with_context(|| format!("cannot synthesise from {}", object.display()))?;
    let track_dir = a.out.join("track");
    let opts = RunOptions {
        prior: PriorChoice::Simulated,
        progress: true,
        ..RunOptions::default()
    };
    let x = track_and_evaluate(
        &cfg,
        &seq_dir,
        &track_dir,
        &opts,
        &model_from_mesh(&mesh, 50_000),
    )?;
    let (s, e) = (&x.run, &x.eval);
    let report = a.out.join("report");
    let profile = &cfg.prior.simulated.profile;
    write_report(
        &report,
        &format!("demo: ho3d mustard bottle (simulated prior, {profile} profile)"),
        e,
    )?;
    println!(
        "gsgtrack demo: {} frames of the mustard bottle, simulated DUSt3R-like prior ({profile} profile)",
        s.frames
    );
    for line in e.summary.text().lines() {
        println!("  {line}");
    }
    println!(
        "  tracking {:.2} fps, {} keyframes; total {:.0} s",
        s.fps,
        s.keyframes,
        t0.elapsed().as_secs_f64()
    );
    println!("  report: {}", report.join("index.html").display());
    Ok(())
}
