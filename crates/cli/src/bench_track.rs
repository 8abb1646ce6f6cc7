//! `gsgtrack bench track`: the tracker on full-length synthetic `ho3d`
//! sequences of the shipped objects, with accuracy, reconstruction and
//! speed, against a standing-still baseline evaluated in the same run; and
//! `gsgtrack bench prior`: the simulated prior's relative-pose accuracy.

use std::path::PathBuf;

use anyhow::Result;
use gsgtrack_pipeline::bench::{BenchTrackSpec, bench_track, bench_track_table};

/// The shipped objects, the benchmarks' default.
const SHIPPED_OBJECTS: &str = "006_mustard_bottle_textured.gltf,010_potted_meat_can_textured.gltf";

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
    #[arg(long, value_delimiter = ',', default_value = SHIPPED_OBJECTS)]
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
            "gsgtrack bench track: synthetic ho3d ({} motion), simulated prior ({} profile), AUCs over [0, 0.1] m; standing still = the first pose held",
            spec.motion, cfg.prior.simulated.profile
        );
        print!("{}", bench_track_table(&rows));
    }
    Ok(())
}

/// Options of `bench prior`.
#[derive(clap::Args, Debug)]
pub struct PriorArgs {
    /// Tracker configuration: its keyframe and connection policy choose
    /// the pairs, its crop the views (default: the built-in defaults).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Simulated profiles to measure (reference, dust3r, hard, perfect, or
    /// `config`: the configuration's own `prior.simulated`, e.g. a named
    /// profile changed by --set prior.simulated.KEY=VALUE).
    #[arg(long, value_delimiter = ',', default_value = "reference,dust3r,hard")]
    profiles: Vec<String>,
    /// Frames per sequence.
    #[arg(long, default_value_t = 100)]
    frames: usize,
    /// Objects (shipped names in assets/ycb, or mesh paths).
    #[arg(long, value_delimiter = ',', default_value = SHIPPED_OBJECTS)]
    objects: Vec<String>,
    /// Presets: one sequence per object and preset.
    #[arg(long, value_delimiter = ',', default_value = "ho3d,onepose")]
    presets: Vec<String>,
    /// The sequences' seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Work folder (the sequences are synthesised there once and reused).
    #[arg(long, default_value = "gsgtrack-bench-prior")]
    out: PathBuf,
    /// Print one JSON object keyed by profile, each with `pairs`, `rra15`,
    /// `rta15`, `maa30` (percent), `bins`, `good`, `garbage` and `flips`,
    /// instead of the table.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    set: crate::run::SetArg,
}

pub fn prior(a: PriorArgs) -> Result<()> {
    use gsgtrack_pipeline::bench_prior::{
        PriorBenchSpec, bench_prior, bench_prior_json, bench_prior_table, profiles_named,
    };
    let cfg = crate::run::load_config(a.config.as_deref(), &a.set)?;
    let profiles = profiles_named(&a.profiles, &cfg)?;
    let presets = a
        .presets
        .iter()
        .map(|p| p.parse())
        .collect::<std::result::Result<Vec<_>, _>>()?;
    let spec = PriorBenchSpec {
        objects: a.objects,
        presets,
        frames: a.frames,
        seed: a.seed,
        out: a.out,
        profiles,
    };
    let rows = bench_prior(&cfg, &spec)?;
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&bench_prior_json(&rows)?)?
        );
    } else {
        println!(
            "gsgtrack bench prior: relative poses by PnP-RANSAC on the simulated pointmaps of the tracker's pairs ({} frames, {} sequences); percent",
            spec.frames,
            spec.objects.len() * spec.presets.len()
        );
        print!("{}", bench_prior_table(&rows));
    }
    Ok(())
}
