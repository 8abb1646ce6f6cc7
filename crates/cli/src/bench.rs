//! `gsgtrack bench render`: forward and backward timings of the CPU and
//! wgpu rasterizers on synthetic object-like scenes.

use anyhow::{Context, Result};
use gsgtrack_splat::GaussianModel;
use gsgtrack_splat::bench::{RenderBenchPlan, object_scene, render_bench, render_bench_table};

/// Benchmarks.
#[derive(clap::Subcommand, Debug)]
pub enum BenchCommand {
    /// Time forward and backward of the CPU and wgpu rasterizers for
    /// several model sizes and resolutions on an object-like scene (a
    /// textured shell of Gaussians 0.1 m in radius, 0.5 m from the camera,
    /// filling the crop).
    Render(RenderArgs),
    /// Time the structure graph's geometric optimisation (1, 3, 5 edges at
    /// two depth resolutions), Schur complement against a plain sparse
    /// Cholesky of the same problem.
    Structure(crate::bench_geometry::StructureArgs),
    /// Time PnP-RANSAC on a 5000-match oracle case, against OpenCV's
    /// solvePnPRansac through Python when available.
    Pnp(crate::bench_geometry::PnpArgs),
    /// Track full-length synthetic ho3d sequences of the shipped objects
    /// with the simulated prior: ADD-S / ADD AUC, PSNR, SSIM, Chamfer and
    /// frames per second, against a standing-still baseline.
    Track(crate::bench_track::TrackArgs),
    /// The simulated prior's relative poses on the pairs the tracker asks
    /// for (keyframes and edges chosen on the true trajectory), estimated
    /// from the pointmaps by PnP-RANSAC as the pose-consistency pruner
    /// does: RRA@15, RTA@15 and mAA@30 per profile, overall and by
    /// baseline, beside DUSt3R's published figures on CO3Dv2.
    Prior(crate::bench_track::PriorArgs),
}

/// Options of `bench render`.
#[derive(clap::Args, Debug)]
pub struct RenderArgs {
    /// Gaussian counts.
    #[arg(long, value_delimiter = ',', default_value = "10000,50000,200000")]
    counts: Vec<usize>,
    /// Resolutions as WIDTHxHEIGHT.
    #[arg(long, value_delimiter = ',', default_value = "320x240,640x480")]
    sizes: Vec<String>,
    /// Timed repetitions (the median is reported), after one warm-up.
    #[arg(long, default_value_t = 5)]
    repeat: usize,
    /// Backends to time: `cpu`, `wgpu` (skipped with a message when wgpu
    /// finds no adapter). The last column is the CPU's time over this
    /// row's, measured in the same run.
    #[arg(long, value_delimiter = ',', default_value = "cpu,wgpu")]
    backends: Vec<String>,
    /// Print the rows as one JSON list (backend, schedule, gaussians,
    /// width, height, forward_ms, backward_ms, total_ms, visible,
    /// cpu_over_this) instead of the table.
    #[arg(long)]
    json: bool,
    /// Time this Gaussian model (a 3DGS PLY, e.g. a run's `OUT/model.ply`)
    /// instead of the synthetic shells (`--counts` is then ignored),
    /// framed as the tracker's crop frames the object: the realistic case
    /// for a tracker's 128x128 crop (`--sizes 128x128`).
    #[arg(long, value_name = "PLY")]
    model: Option<std::path::PathBuf>,
}

pub fn run(cmd: BenchCommand) -> Result<()> {
    match cmd {
        BenchCommand::Render(a) => render(a),
        BenchCommand::Structure(a) => crate::bench_geometry::structure(a),
        BenchCommand::Pnp(a) => crate::bench_geometry::pnp(a),
        BenchCommand::Track(a) => crate::bench_track::track(a),
        BenchCommand::Prior(a) => crate::bench_track::prior(a),
    }
}

pub fn parse_size(s: &str) -> Result<(usize, usize)> {
    let (w, h) = s
        .split_once('x')
        .with_context(|| format!("size '{s}' is not WIDTHxHEIGHT"))?;
    Ok((
        w.parse().with_context(|| format!("bad width in '{s}'"))?,
        h.parse().with_context(|| format!("bad height in '{s}'"))?,
    ))
}

fn render(a: RenderArgs) -> Result<()> {
    // The CPU backend uses the global pool (--threads).
    if let Some(b) = a.backends.iter().find(|b| *b != "cpu" && *b != "wgpu") {
        anyhow::bail!("--backends: unknown backend '{b}' (expected cpu, wgpu)");
    }
    let sizes = a
        .sizes
        .iter()
        .map(|s| parse_size(s))
        .collect::<Result<Vec<_>>>()?;
    let models: Vec<GaussianModel> = match &a.model {
        Some(p) => vec![gsgtrack_splat::ply::read(p)?],
        None => a.counts.iter().map(|&n| object_scene(n, 42)).collect(),
    };
    let wants = |name: &str| a.backends.iter().any(|b| b == name);
    let plan = RenderBenchPlan {
        models: &models,
        sizes: &sizes,
        frame_the_model: a.model.is_some(),
        repeat: a.repeat,
        cpu: wants("cpu"),
        wgpu: wants("wgpu"),
    };
    let bench = render_bench(&plan, &mut |line| eprintln!("bench: {line}"))?;
    for note in &bench.notes {
        eprintln!("bench: {note}");
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&bench.rows)?);
        return Ok(());
    }
    println!(
        "Median of {} runs after a warm-up (forward = projection + binning + compositing; \
         backward = raster + projection gradients), every backend on the same scene in this run.",
        a.repeat
    );
    if let Some(name) = &bench.cpu {
        println!("- cpu: {name}");
    }
    if let Some(name) = &bench.wgpu {
        println!(
            "- wgpu: {name}; `wgpu rows` / `wgpu tiles` are its two schedules, the adapter's default first"
        );
    }
    println!();
    print!("{}", render_bench_table(&bench.rows));
    Ok(())
}
