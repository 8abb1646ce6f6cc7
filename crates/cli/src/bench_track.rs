//! `gsgtrack bench track`: the tracker on full-length synthetic `ho3d`
//! sequences of the shipped objects, with accuracy, reconstruction and
//! speed, against a standing-still baseline evaluated in the same run.

use std::path::PathBuf;

use anyhow::Result;
use gsgtrack_pipeline::bench::{BenchTrackSpec, bench_track, bench_track_table};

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
    /// Objects (shipped names in assets/ycb, or paths of .gltf, .glb, .obj or .ply meshes).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "006_mustard_bottle_textured.gltf,010_potted_meat_can_textured.gltf"
    )]
    objects: Vec<String>,
    /// Sequence seeds: one sequence per object and seed (several seeds
    /// tell a change's effect from one sequence's luck).
    #[arg(long, value_delimiter = ',', default_value = "0")]
    seeds: Vec<u64>,
    /// The object's motion: smooth or stop_go (see `gsgtrack synth --help`).
    #[arg(long, default_value = "smooth")]
    motion: String,
    /// Work folder (sequences and tracker outputs are kept there).
    #[arg(long, default_value = "gsgtrack-bench-track")]
    out: PathBuf,
    /// Print the rows as JSON (one object per sequence, with every key of
    /// `gsgtrack eval --json`, plus `object`, `seed`, `motion`, `fps` and
    /// the standing-still baseline's `still_*`) instead of the table.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    set: crate::run::SetArg,
    #[command(flatten)]
    renderer: crate::run::RendererArg,
}

pub fn track(a: TrackArgs) -> Result<()> {
    let mut cfg = crate::run::load_config(a.config.as_deref(), &a.set)?;
    a.renderer.apply(&mut cfg);
    let spec = BenchTrackSpec {
        objects: a.objects,
        seeds: a.seeds,
        frames: a.frames,
        motion: a.motion.parse()?,
        out: a.out,
        progress: true,
    };
    let rows = bench_track(&cfg, &spec)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
    } else {
        println!(
            "gsgtrack bench track: synthetic ho3d ({} motion), simulated prior (reference profile), AUCs over [0, 0.1] m; standing still = the first pose held",
            spec.motion
        );
        print!("{}", bench_track_table(&rows));
    }
    Ok(())
}
