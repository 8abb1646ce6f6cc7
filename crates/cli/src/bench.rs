//! `gsgtrack bench render`: forward and backward timings of the CPU and
//! wgpu rasterizers on synthetic object-like scenes.

use anyhow::{Context, Result};
use gsgtrack_splat::bench::{
    RenderBenchRow, RenderTiming, model_camera, object_camera, object_scene, render_bench_table,
    time_renderer,
};
use gsgtrack_splat::{Camera, CpuRenderer, GaussianModel, Renderer};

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
    let mut cpu = CpuRenderer::new();
    let wants = |name: &str| a.backends.iter().any(|b| b == name);
    let (with_cpu, mut gpu) = (wants("cpu"), wants("wgpu").then(GpuRows::open).flatten());
    if !a.json {
        println!(
            "Median of {} runs after a warm-up (forward = projection + binning + compositing; \
             backward = raster + projection gradients), every backend on the same scene in this run.",
            a.repeat
        );
        if with_cpu {
            println!("- cpu: {}", cpu.name());
        }
        if let Some(g) = &gpu {
            println!(
                "- wgpu: {}; `wgpu rows` / `wgpu tiles` are its two schedules, the adapter's default first",
                g.name()
            );
        }
        println!();
    }
    let mut rows = Vec::new();
    let models: Vec<GaussianModel> = match &a.model {
        Some(p) => vec![gsgtrack_splat::ply::read(p)?],
        None => a.counts.iter().map(|&n| object_scene(n, 42)).collect(),
    };
    for model in &models {
        let n = model.len();
        for &(w, h) in &sizes {
            let cam = match &a.model {
                Some(_) => model_camera(model, w, h)?,
                None => object_camera(w, h)?,
            };
            let mut timed: Vec<(&str, Option<&str>, RenderTiming)> = Vec::new();
            if with_cpu {
                let t = time_renderer(&mut cpu, model, &cam, a.repeat)?;
                let evals = cpu.last_pixel_evaluations() as f64;
                eprintln!(
                    "bench: cpu {n} {w}x{h}: {:.2e} pixel-Gaussian evaluations/s",
                    evals / (t.total_ms() * 1e-3)
                );
                timed.push(("cpu", None, t));
            }
            if let Some(g) = gpu.as_mut() {
                for (schedule, t) in g.time(model, &cam, a.repeat)? {
                    timed.push(("wgpu", Some(schedule), t));
                }
            }
            let base = with_cpu.then(|| timed[0].2.total_ms());
            for (backend, schedule, t) in timed {
                rows.push(RenderBenchRow::of(backend, schedule, n, (w, h), &t, base));
            }
        }
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
    } else {
        print!("{}", render_bench_table(&rows));
    }
    Ok(())
}

/// The wgpu renderer whose two schedules are timed, on one device.
#[cfg(feature = "wgpu")]
struct GpuRows(gsgtrack_splat::WgpuRenderer);

#[cfg(feature = "wgpu")]
impl GpuRows {
    /// The preferred adapter, or `None` with a message.
    fn open() -> Option<Self> {
        match gsgtrack_splat::WgpuRenderer::new() {
            Ok(r) => Some(Self(r)),
            Err(e) => {
                eprintln!("bench: no wgpu rows: {e}");
                None
            }
        }
    }

    fn name(&self) -> String {
        self.0.name()
    }

    /// Both schedules' timings, the adapter's default first.
    fn time(
        &mut self,
        model: &GaussianModel,
        cam: &Camera,
        repeat: usize,
    ) -> Result<Vec<(&'static str, RenderTiming)>> {
        use gsgtrack_splat::Schedule;
        let rows = gsgtrack_splat::bench::time_wgpu_schedules(&mut self.0, model, cam, repeat)?;
        Ok(rows
            .into_iter()
            .map(|(s, t)| {
                let name = match s {
                    Schedule::Rows => "rows",
                    Schedule::Tiles => "tiles",
                };
                (name, t)
            })
            .collect())
    }
}

/// Built without the `wgpu` feature: never constructed.
#[cfg(not(feature = "wgpu"))]
enum GpuRows {}

#[cfg(not(feature = "wgpu"))]
impl GpuRows {
    fn open() -> Option<Self> {
        eprintln!("bench: no wgpu rows: built without the `wgpu` feature");
        None
    }

    fn name(&self) -> String {
        match *self {}
    }

    fn time(
        &mut self,
        _: &GaussianModel,
        _: &Camera,
        _: usize,
    ) -> Result<Vec<(&'static str, RenderTiming)>> {
        match *self {}
    }
}
