//! `gsgtrack bench render`: forward and backward timings of the CPU and
//! wgpu rasterizers on synthetic object-like scenes.

use std::time::Instant;

use anyhow::{Context, Result};
use gsgtrack_lie::{LieGroup, SE3};
use gsgtrack_splat::rng::Rng;
use gsgtrack_splat::{
    Camera, CpuRenderer, GaussianModel, Intrinsics, OutputGrads, RenderSettings, Renderer,
};
use nalgebra::Vector6;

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
}

pub fn run(cmd: BenchCommand) -> Result<()> {
    match cmd {
        BenchCommand::Render(a) => render(a),
        BenchCommand::Structure(a) => crate::bench_geometry::structure(a),
        BenchCommand::Pnp(a) => crate::bench_geometry::pnp(a),
        BenchCommand::Track(a) => crate::bench_track::track(a),
    }
}

/// A shell of `n` Gaussians around the origin, sized so that neighbours
/// overlap like a trained object model.
pub fn object_scene(n: usize, seed: u64) -> GaussianModel {
    let mut rng = Rng::new(seed);
    let mut m = GaussianModel::new(0).expect("degree 0");
    let spacing = (4.0 * std::f64::consts::PI * 0.1 * 0.1 / n as f64).sqrt() as f32;
    for _ in 0..n {
        let (x, y, z) = (rng.normal(), rng.normal(), rng.normal());
        let r = (x * x + y * y + z * z).sqrt().max(1e-9);
        let rad = 0.1 * (1.0 + 0.05 * rng.normal());
        let p = [
            (x / r * rad) as f32,
            (y / r * rad) as f32,
            (z / r * rad) as f32,
        ];
        let s = spacing * (0.6 + 0.8 * rng.uniform() as f32);
        let q = [
            rng.normal() as f32,
            rng.normal() as f32,
            rng.normal() as f32,
            rng.normal() as f32,
        ];
        let c = [
            rng.uniform() as f32,
            rng.uniform() as f32,
            rng.uniform() as f32,
        ];
        m.push(
            p,
            q,
            [s, s * 0.7, s * 0.3],
            0.3 + 0.6 * rng.uniform() as f32,
            c,
        );
    }
    m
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

pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// One backend's forward and backward times (median ms) on one case.
struct Timing {
    forward: f64,
    backward: f64,
    visible: usize,
}

fn time_backend(
    r: &mut dyn Renderer,
    model: &GaussianModel,
    cam: &Camera,
    repeat: usize,
) -> Result<Timing> {
    let settings = RenderSettings::default();
    let (w, h) = (cam.width, cam.height);
    let v: Vec<f32> = (0..w * h * 3)
        .map(|i| ((i % 7) as f32 - 3.0) * 0.01)
        .collect();
    let va: Vec<f32> = (0..w * h).map(|i| ((i % 5) as f32 - 2.0) * 0.01).collect();
    let grads = OutputGrads {
        rgb: Some(&v),
        alpha: Some(&va),
        depth: Some(&va),
    };
    let mut tf = Vec::new();
    let mut tb = Vec::new();
    let mut out = r.render(model, cam, &settings)?;
    r.backward(&out.tape, model, &grads)?;
    for _ in 0..repeat.max(1) {
        let t0 = Instant::now();
        out = r.render(model, cam, &settings)?;
        tf.push(t0.elapsed().as_secs_f64() * 1e3);
        let t0 = Instant::now();
        r.backward(&out.tape, model, &grads)?;
        tb.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    Ok(Timing {
        forward: median(tf),
        backward: median(tb),
        visible: out.visible,
    })
}

fn bench_camera(w: usize, h: usize) -> Result<Camera> {
    let f = 0.95 * w as f32 / (2.0 * 0.12 / 0.5);
    let pose = SE3::from_parts(
        SE3::<f32>::exp(&Vector6::new(0.0, 0.0, 0.0, 0.3, 0.2, 0.0))
            .rotation()
            .to_owned(),
        nalgebra::Vector3::new(0.0, 0.0, 0.5),
    );
    Ok(Camera::new(
        Intrinsics {
            fx: f,
            fy: f,
            cx: w as f32 / 2.0,
            cy: h as f32 / 2.0,
        },
        w,
        h,
        pose,
    )?)
}

fn render(a: RenderArgs) -> Result<()> {
    // The CPU backend uses the global pool (--threads).
    if let Some(b) = a.backends.iter().find(|b| *b != "cpu" && *b != "wgpu") {
        anyhow::bail!("--backends: unknown backend '{b}' (expected cpu, wgpu)");
    }
    let mut cpu = CpuRenderer::new();
    let mut gpu = if a.backends.iter().any(|b| b == "wgpu") {
        GpuRows::open()
    } else {
        None
    };
    println!(
        "Median of {} runs after a warm-up (forward = projection + binning + compositing; \
         backward = raster + projection gradients), every backend on the same scene in this run.",
        a.repeat
    );
    let with_cpu = a.backends.iter().any(|b| b == "cpu");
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
    println!(
        "| backend | Gaussians | resolution | forward ms | backward ms | total ms | visible | CPU / this |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for &n in &a.counts {
        let model = object_scene(n, 42);
        for size in &a.sizes {
            let (w, h) = parse_size(size)?;
            let cam = bench_camera(w, h)?;
            let base = if with_cpu {
                let t = time_backend(&mut cpu, &model, &cam, a.repeat)?;
                let total = t.forward + t.backward;
                println!(
                    "| cpu | {n} | {w}x{h} | {:.1} | {:.1} | {total:.1} | {} | 1.00 |",
                    t.forward, t.backward, t.visible
                );
                let evals = cpu.last_pixel_evaluations() as f64;
                eprintln!(
                    "bench: cpu {n} {w}x{h}: {:.2e} pixel-Gaussian evaluations/s",
                    evals / (total * 1e-3)
                );
                Some(total)
            } else {
                None
            };
            if let Some(g) = gpu.as_mut() {
                for (label, t) in g.time(&model, &cam, a.repeat)? {
                    let total = t.forward + t.backward;
                    let ratio = base.map_or("-".to_string(), |b| format!("{:.2}", b / total));
                    println!(
                        "| {label} | {n} | {w}x{h} | {:.1} | {:.1} | {total:.1} | {} | {ratio} |",
                        t.forward, t.backward, t.visible
                    );
                }
            }
        }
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

    /// Both schedules' timings, the adapter's default first; the default
    /// is restored afterwards.
    fn time(
        &mut self,
        model: &GaussianModel,
        cam: &Camera,
        repeat: usize,
    ) -> Result<Vec<(&'static str, Timing)>> {
        use gsgtrack_splat::Schedule;
        let default = self.0.schedule();
        let order = match default {
            Schedule::Rows => [Schedule::Rows, Schedule::Tiles],
            Schedule::Tiles => [Schedule::Tiles, Schedule::Rows],
        };
        let mut out = Vec::new();
        for s in order {
            self.0.set_schedule(s);
            let label = match s {
                Schedule::Rows => "wgpu rows",
                Schedule::Tiles => "wgpu tiles",
            };
            let t = time_backend(&mut self.0, model, cam, repeat);
            self.0.set_schedule(default);
            out.push((label, t?));
        }
        Ok(out)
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
    ) -> Result<Vec<(&'static str, Timing)>> {
        match *self {}
    }
}
