//! The rasterizer benchmark's scene and timing, as a library so that
//! `gsgtrack bench render`, scripts and embedders time the same thing: an
//! object-like shell of Gaussians filling the view, forward then backward
//! with every output's gradient, the median of repeated runs after one
//! warm-up.

use std::time::Instant;

use gsgtrack_lie::rng::Rng;
use gsgtrack_lie::{LieGroup, SE3};
use nalgebra::{Vector3, Vector6};
use serde::{Deserialize, Serialize};

use crate::{Camera, GaussianModel, Intrinsics, OutputGrads, RenderSettings, Renderer, SplatError};

/// A shell of `n` Gaussians around the origin, 0.1 m in radius, sized so
/// that neighbours overlap like a trained object model (random
/// orientations, anisotropic scales, opacities 0.3-0.9, random colours;
/// the same `seed` gives the same model).
pub fn object_scene(n: usize, seed: u64) -> GaussianModel {
    let mut rng = Rng::new(seed);
    let mut m = GaussianModel::default(); // SH degree 0
    let spacing = (4.0 * std::f64::consts::PI * 0.1 * 0.1 / n.max(1) as f64).sqrt() as f32;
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

/// The camera of the benchmark at `width x height`: 0.5 m from the
/// [`object_scene`]'s centre, turned a little, the focal length chosen so
/// that the shell fills 95% of the width.
pub fn object_camera(width: usize, height: usize) -> Result<Camera, SplatError> {
    let f = 0.95 * width as f32 / (2.0 * 0.12 / 0.5);
    let turn = *SE3::<f32>::exp(&Vector6::new(0.0, 0.0, 0.0, 0.3, 0.2, 0.0)).rotation();
    Camera::new(
        Intrinsics {
            fx: f,
            fy: f,
            cx: width as f32 / 2.0,
            cy: height as f32 / 2.0,
        },
        width,
        height,
        SE3::from_parts(turn, Vector3::new(0.0, 0.0, 0.5)),
    )
}

/// A camera at `width x height` framing `model` as the tracker's crop
/// frames the object: 0.5 m from the centroid of the Gaussians' means along
/// the model's +z axis (no rotation), the focal length chosen so that the
/// 95th-percentile distance from the centroid fills 95% of the width. For
/// timing the renderer on a model that tracking produced (`gsgtrack bench
/// render --model OUT/model.ply`). An error for an empty model.
pub fn model_camera(
    model: &GaussianModel,
    width: usize,
    height: usize,
) -> Result<Camera, SplatError> {
    if model.is_empty() {
        return Err(SplatError::Model("no Gaussians to frame".into()));
    }
    let n = model.len() as f64;
    let mut c = [0.0f64; 3];
    for p in &model.means {
        for k in 0..3 {
            c[k] += f64::from(p[k]) / n;
        }
    }
    let mut d: Vec<f64> = model
        .means
        .iter()
        .map(|p| {
            (0..3)
                .map(|k| (f64::from(p[k]) - c[k]).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .collect();
    d.sort_by(f64::total_cmp);
    let radius = d[(d.len() * 95 / 100).min(d.len() - 1)].max(1e-6);
    let dist = 0.5f64.max(3.0 * radius);
    let f = 0.95 * width as f64 / (2.0 * radius / dist);
    Camera::new(
        Intrinsics {
            fx: f as f32,
            fy: f as f32,
            cx: width as f32 / 2.0,
            cy: height as f32 / 2.0,
        },
        width,
        height,
        SE3::from_translation(Vector3::new(
            -c[0] as f32,
            -c[1] as f32,
            (dist - c[2]) as f32,
        )),
    )
}

/// One renderer's times on one case: medians in milliseconds.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RenderTiming {
    /// Projection, binning and compositing.
    pub forward_ms: f64,
    /// Gradients of every parameter from gradients on RGB, alpha and depth.
    pub backward_ms: f64,
    /// Gaussians that passed culling.
    pub visible: usize,
}

impl RenderTiming {
    /// Forward plus backward.
    pub fn total_ms(&self) -> f64 {
        self.forward_ms + self.backward_ms
    }
}

/// Times `renderer` on `model` seen by `camera`: one warm-up forward and
/// backward, then `repeat` (at least 1) timed pairs; the medians. The
/// backward receives fixed, non-zero gradients on RGB, alpha and depth, so
/// every branch of it runs.
pub fn time_renderer(
    renderer: &mut dyn Renderer,
    model: &GaussianModel,
    camera: &Camera,
    repeat: usize,
) -> Result<RenderTiming, SplatError> {
    let settings = RenderSettings::default();
    let (w, h) = (camera.width, camera.height);
    let g_rgb: Vec<f32> = (0..w * h * 3)
        .map(|i| ((i % 7) as f32 - 3.0) * 0.01)
        .collect();
    let g_px: Vec<f32> = (0..w * h).map(|i| ((i % 5) as f32 - 2.0) * 0.01).collect();
    let grads = OutputGrads {
        rgb: Some(&g_rgb),
        alpha: Some(&g_px),
        depth: Some(&g_px),
    };
    let mut out = renderer.render(model, camera, &settings)?;
    renderer.backward(&out.tape, model, &grads)?;
    let (mut tf, mut tb) = (Vec::new(), Vec::new());
    for _ in 0..repeat.max(1) {
        let t0 = Instant::now();
        out = renderer.render(model, camera, &settings)?;
        tf.push(t0.elapsed().as_secs_f64() * 1e3);
        let t0 = Instant::now();
        renderer.backward(&out.tape, model, &grads)?;
        tb.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    Ok(RenderTiming {
        forward_ms: median(tf),
        backward_ms: median(tb),
        visible: out.visible,
    })
}

/// The median (the upper one of an even count; NaN when empty).
pub fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// One row of `gsgtrack bench render --json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RenderBenchRow {
    /// `cpu` or `wgpu`.
    pub backend: String,
    /// The wgpu schedule (`rows` or `tiles`); `null` for the CPU.
    pub schedule: Option<String>,
    /// Gaussians in the model.
    pub gaussians: usize,
    /// Image width.
    pub width: usize,
    /// Image height.
    pub height: usize,
    /// Median forward time.
    pub forward_ms: f64,
    /// Median backward time.
    pub backward_ms: f64,
    /// Their sum.
    pub total_ms: f64,
    /// Gaussians that passed culling.
    pub visible: usize,
    /// The CPU's total over this row's, measured in the same run (`null`
    /// when the CPU was not timed).
    pub cpu_over_this: Option<f64>,
}

/// Times both schedules of a wgpu renderer ([`time_renderer`] each), the
/// adapter's default first; the default is restored afterwards, also on an
/// error.
#[cfg(feature = "wgpu")]
pub fn time_wgpu_schedules(
    renderer: &mut crate::WgpuRenderer,
    model: &GaussianModel,
    camera: &Camera,
    repeat: usize,
) -> Result<Vec<(crate::Schedule, RenderTiming)>, SplatError> {
    use crate::Schedule;
    let default = renderer.schedule();
    let order = match default {
        Schedule::Rows => [Schedule::Rows, Schedule::Tiles],
        Schedule::Tiles => [Schedule::Tiles, Schedule::Rows],
    };
    let mut out = Vec::new();
    for s in order {
        renderer.set_schedule(s);
        let t = time_renderer(renderer, model, camera, repeat);
        renderer.set_schedule(default);
        out.push((s, t?));
    }
    Ok(out)
}

impl RenderBenchRow {
    /// The row of `timing` for `backend` (and wgpu `schedule`) on
    /// `gaussians` at `width x height`; `cpu_total_ms` is the CPU's total
    /// on the same case in the same run, if it was timed.
    pub fn of(
        backend: &str,
        schedule: Option<&str>,
        gaussians: usize,
        (width, height): (usize, usize),
        timing: &RenderTiming,
        cpu_total_ms: Option<f64>,
    ) -> Self {
        Self {
            backend: backend.into(),
            schedule: schedule.map(String::from),
            gaussians,
            width,
            height,
            forward_ms: timing.forward_ms,
            backward_ms: timing.backward_ms,
            total_ms: timing.total_ms(),
            visible: timing.visible,
            cpu_over_this: cpu_total_ms.map(|b| b / timing.total_ms()),
        }
    }
}

/// The rows as the Markdown table `gsgtrack bench render` prints.
pub fn render_bench_table(rows: &[RenderBenchRow]) -> String {
    let mut t = String::from(
        "| backend | Gaussians | resolution | forward ms | backward ms | total ms | visible | CPU / this |\n|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        t += &format!(
            "| {}{} | {} | {}x{} | {:.1} | {:.1} | {:.1} | {} | {} |\n",
            r.backend,
            r.schedule
                .as_deref()
                .map_or(String::new(), |s| format!(" {s}")),
            r.gaussians,
            r.width,
            r.height,
            r.forward_ms,
            r.backward_ms,
            r.total_ms,
            r.visible,
            r.cpu_over_this.map_or("-".into(), |x| format!("{x:.2}"))
        );
    }
    t
}

/// What [`render_bench`] times.
#[derive(Clone, Debug)]
pub struct RenderBenchPlan<'a> {
    /// The models.
    pub models: &'a [GaussianModel],
    /// Image sizes `(width, height)`.
    pub sizes: &'a [(usize, usize)],
    /// Frame each model as the tracker's crop frames the object
    /// ([`model_camera`]) instead of the synthetic shells' camera
    /// ([`object_camera`]).
    pub frame_the_model: bool,
    /// Timed repetitions after one warm-up.
    pub repeat: usize,
    /// Time the CPU renderer.
    pub cpu: bool,
    /// Time both wgpu schedules (skipped, with a note, when wgpu finds no
    /// adapter or the crate is built without the `wgpu` feature).
    pub wgpu: bool,
}

/// What [`render_bench`] measured: the renderers' descriptions, the rows
/// (every backend on the same case in the same run, so `cpu_over_this` is
/// a same-run ratio), and notes (a missing wgpu adapter).
#[derive(Clone, Debug, Default)]
pub struct RenderBench {
    /// The CPU renderer's description, when timed.
    pub cpu: Option<String>,
    /// The wgpu adapter's description, when timed.
    pub wgpu: Option<String>,
    /// One row per backend (and wgpu schedule), model and size.
    pub rows: Vec<RenderBenchRow>,
    /// Why a backend was not timed.
    pub notes: Vec<String>,
}

/// Times every planned backend on every model and size; `progress` hears
/// a line per CPU case (its pixel-Gaussian evaluations per second).
pub fn render_bench(
    plan: &RenderBenchPlan<'_>,
    progress: &mut dyn FnMut(&str),
) -> Result<RenderBench, SplatError> {
    let mut bench = RenderBench::default();
    let mut cpu = crate::CpuRenderer::new();
    if plan.cpu {
        bench.cpu = Some(cpu.name());
    }
    #[cfg(feature = "wgpu")]
    let mut gpu = if plan.wgpu {
        match crate::WgpuRenderer::new() {
            Ok(r) => {
                bench.wgpu = Some(r.name());
                Some(r)
            }
            Err(e) => {
                bench.notes.push(format!("no wgpu rows: {e}"));
                None
            }
        }
    } else {
        None
    };
    #[cfg(not(feature = "wgpu"))]
    if plan.wgpu {
        bench
            .notes
            .push("no wgpu rows: built without the `wgpu` feature".into());
    }
    for model in plan.models {
        let n = model.len();
        for &(w, h) in plan.sizes {
            let cam = if plan.frame_the_model {
                model_camera(model, w, h)?
            } else {
                object_camera(w, h)?
            };
            let mut timed: Vec<(&str, Option<&str>, RenderTiming)> = Vec::new();
            if plan.cpu {
                let t = time_renderer(&mut cpu, model, &cam, plan.repeat)?;
                let evals = cpu.last_pixel_evaluations() as f64;
                progress(&format!(
                    "cpu {n} {w}x{h}: {:.2e} pixel-Gaussian evaluations/s",
                    evals / (t.total_ms() * 1e-3)
                ));
                timed.push(("cpu", None, t));
            }
            #[cfg(feature = "wgpu")]
            if let Some(g) = gpu.as_mut() {
                for (schedule, t) in time_wgpu_schedules(g, model, &cam, plan.repeat)? {
                    let name = match schedule {
                        crate::Schedule::Rows => "rows",
                        crate::Schedule::Tiles => "tiles",
                    };
                    timed.push(("wgpu", Some(name), t));
                }
            }
            let base = plan.cpu.then(|| timed[0].2.total_ms());
            for (backend, schedule, t) in timed {
                bench
                    .rows
                    .push(RenderBenchRow::of(backend, schedule, n, (w, h), &t, base));
            }
        }
    }
    Ok(bench)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::CpuRenderer;

    #[test]
    fn render_bench_gives_a_row_per_model_and_size_with_same_run_ratios() {
        let models = [object_scene(300, 1), object_scene(600, 2)];
        let plan = RenderBenchPlan {
            models: &models,
            sizes: &[(32, 24), (48, 36)],
            frame_the_model: false,
            repeat: 1,
            cpu: true,
            wgpu: false,
        };
        let mut lines = 0;
        let b = render_bench(&plan, &mut |_| lines += 1).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(b.rows.len(), 4);
        assert_eq!(lines, 4, "one progress line per CPU case");
        assert!(b.cpu.is_some() && b.wgpu.is_none() && b.notes.is_empty());
        let sizes: Vec<_> = b.rows.iter().map(|r| (r.gaussians, r.width)).collect();
        assert_eq!(sizes, [(300, 32), (300, 48), (600, 32), (600, 48)]);
        // The CPU row is its own peer.
        assert!(b.rows.iter().all(|r| r.cpu_over_this == Some(1.0)));
        assert!(
            b.rows
                .iter()
                .all(|r| r.backend == "cpu" && r.total_ms > 0.0)
        );
    }

    #[test]
    fn the_scene_fills_the_camera_and_times_are_positive() {
        let m = object_scene(500, 1);
        assert_eq!(m.len(), 500);
        assert_eq!(m, object_scene(500, 1), "the seed fixes the scene");
        let cam = object_camera(64, 48).unwrap_or_else(|e| panic!("{e}"));
        let t =
            time_renderer(&mut CpuRenderer::new(), &m, &cam, 2).unwrap_or_else(|e| panic!("{e}"));
        // The shell is in front of the camera and inside its view.
        assert!(t.visible > 400, "{} of 500 visible", t.visible);
        assert!(t.forward_ms > 0.0 && t.backward_ms > 0.0);
        assert_eq!(t.total_ms(), t.forward_ms + t.backward_ms);
    }

    #[test]
    fn a_model_is_framed_in_the_crop_and_an_empty_one_refused() {
        // The shell moved off the origin: the camera follows its centroid.
        let mut m = object_scene(800, 3);
        for p in &mut m.means {
            p[0] += 1.0;
            p[2] -= 2.0;
        }
        let cam = model_camera(&m, 128, 128).unwrap_or_else(|e| panic!("{e}"));
        let mut r = CpuRenderer::new();
        let out = r
            .render(&m, &cam, &RenderSettings::default())
            .unwrap_or_else(|e| panic!("{e}"));
        assert!(out.visible > 760, "{} of 800 visible", out.visible);
        // It fills the crop: covered pixels reach near every border.
        let covered: Vec<(usize, usize)> = (0..128 * 128)
            .filter(|&i| out.alpha[i] > 0.5)
            .map(|i| (i % 128, i / 128))
            .collect();
        let (x0, x1) = (
            covered.iter().map(|c| c.0).min().unwrap_or(128),
            covered.iter().map(|c| c.0).max().unwrap_or(0),
        );
        assert!(x0 < 16 && x1 > 111, "columns {x0}..{x1}");
        let err = model_camera(&GaussianModel::default(), 64, 64)
            .err()
            .map(|e| e.to_string());
        assert_eq!(
            err.as_deref(),
            Some("invalid Gaussian model: no Gaussians to frame")
        );
    }

    #[test]
    fn the_table_has_a_line_per_row() {
        let t = RenderTiming {
            forward_ms: 1.25,
            backward_ms: 2.0,
            visible: 9,
        };
        let row = RenderBenchRow::of("wgpu", Some("tiles"), 10, (4, 3), &t, None);
        assert_eq!(row.total_ms, 3.25);
        assert_eq!(
            RenderBenchRow::of("cpu", None, 10, (4, 3), &t, Some(6.5)).cpu_over_this,
            Some(2.0)
        );
        let t = render_bench_table(&[row]);
        assert_eq!(
            t.lines().nth(2),
            Some("| wgpu tiles | 10 | 4x3 | 1.2 | 2.0 | 3.2 | 9 | - |")
        );
    }

    #[test]
    fn median_takes_the_middle() {
        assert_eq!(median(vec![3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(vec![4.0, 1.0, 3.0, 2.0]), 3.0);
        assert!(median(Vec::new()).is_nan());
    }
}
