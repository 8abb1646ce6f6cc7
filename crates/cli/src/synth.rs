//! `gsgtrack synth`.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use gsgtrack_eval::synth::mesh::Mesh;
use gsgtrack_eval::synth::{Preset, SynthParams, Synthesizer};

/// Arguments of the subcommand (its help text is on `Command` in main.rs).
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Textured mesh in metres (.gltf, .glb, .obj with its MTL, or .ply), e.g.
    /// assets/ycb/006_mustard_bottle_textured.gltf.
    #[arg(long)]
    object: PathBuf,
    /// ho3d (in-hand with a hand occluder) or onepose (table, orbiting camera).
    #[arg(long, default_value = "ho3d")]
    preset: String,
    /// The object's motion in the ho3d preset: smooth (a steady turn of
    /// about 3 degrees per frame) or stop_go (stops, reversals and speed
    /// changes, which defeat a constant-velocity model).
    #[arg(long, default_value = "smooth")]
    motion: String,
    /// Number of frames.
    #[arg(long, default_value_t = 60)]
    frames: usize,
    /// Random seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output folder (created).
    #[arg(long)]
    out: PathBuf,
    /// Image width.
    #[arg(long, default_value_t = 640)]
    width: usize,
    /// Image height.
    #[arg(long, default_value_t = 480)]
    height: usize,
    /// Focal length in pixels (scaled with the width if not given).
    #[arg(long)]
    focal: Option<f32>,
    /// Pixel noise standard deviation.
    #[arg(long, default_value_t = 0.01)]
    noise: f32,
}

pub fn run(a: Args) -> Result<()> {
    let mesh = Mesh::read(&a.object)?;
    let preset: Preset = a.preset.parse()?;
    let mut params = SynthParams::new(preset, a.frames, a.seed);
    params.width = a.width;
    params.height = a.height;
    params.focal = a.focal.unwrap_or(614.0 * a.width as f32 / 640.0);
    params.noise = a.noise;
    params.motion = a.motion.parse()?;
    let synth = Synthesizer::new(&mesh, params)?;
    let name = a
        .object
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let t0 = Instant::now();
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("cannot create {}", a.out.display()))?;
    let mut occ = Vec::new();
    synth.write(&a.out, &name, |i, f| {
        occ.push(f.occluded);
        eprint!(
            "\rsynth: frame {}/{} ({:.1} s)",
            i + 1,
            a.frames,
            t0.elapsed().as_secs_f64()
        );
    })?;
    eprintln!();
    let total_rot = synth.total_rotation_deg();
    let mean_occ = occ.iter().sum::<f64>() / occ.len().max(1) as f64 * 100.0;
    println!(
        "wrote {} frames of {} ({:?}) to {}: {:.1} deg of rotation ({:.2} deg/frame), occluded {:.0}% on average",
        a.frames,
        name,
        preset,
        a.out.display(),
        total_rot,
        total_rot / (a.frames.max(2) - 1) as f64,
        mean_occ
    );
    Ok(())
}
