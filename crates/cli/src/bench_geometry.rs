//! `gsgtrack bench structure` and `gsgtrack bench pnp`: the structure
//! graph's geometric optimisation (Schur complement against a plain sparse
//! Cholesky of the same problem) and PnP-RANSAC (against OpenCV through
//! Python when a peer is available), each as ratios measured in one run.

use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use gsgtrack_geom::pnp::{PnpParams, pnp_ransac};
use gsgtrack_lie::{SE3, SO3};
use gsgtrack_structure::testing::{Ellipsoid, PredictionNoise, look_at, make_edge, make_node};
use gsgtrack_structure::{
    GeometricParams, GeometricSolver, Pinhole, StructureGraph, align_edge, optimize_current,
};
use nalgebra::{Matrix4, Vector2, Vector3};

use crate::bench::{median, parse_size};

/// Options of `bench structure`.
#[derive(clap::Args, Debug)]
pub struct StructureArgs {
    /// Edge counts (each edge joins the current node to one reference).
    #[arg(long, value_delimiter = ',', default_value = "1,3,5")]
    edges: Vec<usize>,
    /// Depth-variable resolutions as WIDTHxHEIGHT (the node crops are
    /// twice as large, sampled with stride 2).
    #[arg(long, value_delimiter = ',', default_value = "64x48,128x96")]
    resolutions: Vec<String>,
    /// Timed repetitions (the median is reported).
    #[arg(long, default_value_t = 3)]
    repeat: usize,
    /// Gauss-Newton iterations per optimisation (fixed, so that both
    /// solvers do the same work).
    #[arg(long, default_value_t = 10)]
    iterations: usize,
}

/// Options of `bench pnp`.
#[derive(clap::Args, Debug)]
pub struct PnpArgs {
    /// A PnP case in the oracle format (points_obj, pixels, K).
    #[arg(long, default_value = "tests/fixtures/geometry/pnp_case3.json")]
    case: PathBuf,
    /// Timed repetitions (the median is reported).
    #[arg(long, default_value_t = 11)]
    repeat: usize,
    /// Python with `cv2` for the OpenCV peer (default: $GSGTRACK_PYTHON,
    /// then python3); the peer is skipped, with a note, if it cannot run.
    #[arg(long)]
    python: Option<String>,
}

fn view(deg: f64) -> SE3<f64> {
    let a = deg.to_radians();
    look_at(
        Vector3::new(0.45 * a.sin(), -0.12, -0.45 * a.cos()),
        Vector3::new(0.0, -1.0, 0.0),
    )
}

/// The current node (3 degrees, 1 cm off) and `edges` references around it.
fn scene(edges: usize, w: usize, h: usize) -> Result<StructureGraph> {
    let e = Ellipsoid {
        axes: Vector3::new(0.06, 0.04, 0.03),
    };
    let f = 280.0 * w as f64 / 128.0;
    let k = Pinhole::new(f, f, w as f64 / 2.0, h as f64 / 2.0);
    let cur = make_node(100, view(0.0), k, w, h, &e);
    let mut g = StructureGraph::new();
    let start = SE3::from_translation(Vector3::new(0.006, -0.004, 0.007))
        * cur.cam_from_obj
        * SE3::from_parts(SO3::exp(&Vector3::new(0.03, -0.03, 0.02)), Vector3::zeros());
    let rendered = make_node(100, start, k, w, h, &e);
    let mut c = cur.clone();
    c.cam_from_obj = start;
    c.depth = rendered
        .depth
        .iter()
        .zip(&cur.mask)
        .map(|(&d, &m)| if m { d } else { 0.0 })
        .collect();
    g.add_node(c)?;
    for i in 0..edges {
        let deg = [-20.0, 20.0, -40.0, 40.0, 60.0, -60.0][i % 6];
        let r = make_node(i, view(deg), k, w, h, &e);
        g.add_node(r.clone())?;
        let noise = PredictionNoise {
            sigma: 0.0003,
            outlier_fraction: 0.05,
            seed: i as u64,
            ..Default::default()
        };
        g.add_edge(i, 100, make_edge(&r, &cur, &cur.cam_from_obj, &noise))?;
        let s = align_edge(&g, i, 100, 2.0, Some(100))?;
        if let Some(edge) = g.edge_mut(i, 100) {
            edge.world_from_edge = s;
        }
    }
    Ok(g)
}

pub fn structure(a: StructureArgs) -> Result<()> {
    println!(
        "Geometric optimisation, {} Gauss-Newton iterations, median of {} runs, {} threads.",
        a.iterations,
        a.repeat,
        rayon::current_num_threads()
    );
    println!();
    println!(
        "| edges | depth resolution | residuals | depth variables | Schur ms | plain sparse ms | Schur / sparse |"
    );
    println!("|---|---|---|---|---|---|---|");
    for res in &a.resolutions {
        let (dw, dh) = parse_size(res)?;
        for &n in &a.edges {
            if n == 0 {
                bail!("--edges must be at least 1");
            }
            let base = scene(n, dw * 2, dh * 2)?;
            let mut times = [Vec::new(), Vec::new()];
            let mut report = None;
            for (k, solver) in [GeometricSolver::Schur, GeometricSolver::Sparse]
                .into_iter()
                .enumerate()
            {
                let params = GeometricParams {
                    depth_stride: 2,
                    max_iterations: a.iterations,
                    relative_error_tol: 0.0,
                    linear_solver: solver,
                    ..Default::default()
                };
                for _ in 0..a.repeat.max(1) {
                    let mut g = base.clone();
                    let t0 = Instant::now();
                    let r = optimize_current(&mut g, 100, &params)?;
                    times[k].push(t0.elapsed().as_secs_f64() * 1e3);
                    report = Some(r);
                }
            }
            let r = report.context("no run")?;
            let (s, p) = (median(times[0].clone()), median(times[1].clone()));
            println!(
                "| {n} | {dw}x{dh} | {} | {} | {s:.1} | {p:.1} | {:.2} |",
                r.residuals,
                r.depth_variables,
                s / p
            );
        }
    }
    Ok(())
}

/// A PnP case: matches, intrinsics, and the true pose if known.
struct PnpCase {
    points: Vec<Vector3<f64>>,
    pixels: Vec<Vector2<f64>>,
    camera: Pinhole,
    truth: Option<SE3<f64>>,
}

fn case_arrays(v: &serde_json::Value) -> Result<PnpCase> {
    let num = |x: &serde_json::Value| x.as_f64().context("expected a number");
    let pts = v["points_obj"]
        .as_array()
        .context("no points_obj")?
        .iter()
        .map(|p| Ok(Vector3::new(num(&p[0])?, num(&p[1])?, num(&p[2])?)))
        .collect::<Result<Vec<_>>>()?;
    let pix = v["pixels"]
        .as_array()
        .context("no pixels")?
        .iter()
        .map(|p| Ok(Vector2::new(num(&p[0])?, num(&p[1])?)))
        .collect::<Result<Vec<_>>>()?;
    let k = &v["K"];
    let cam = Pinhole::new(
        num(&k[0][0])?,
        num(&k[1][1])?,
        num(&k[0][2])?,
        num(&k[1][2])?,
    );
    let truth = v["cam_from_obj_true"].as_array().and_then(|rows| {
        let f: Vec<f64> = rows
            .iter()
            .flat_map(|r| {
                r.as_array()
                    .into_iter()
                    .flatten()
                    .filter_map(|x| x.as_f64())
            })
            .collect();
        (f.len() == 16)
            .then(|| SE3::from_matrix4(&Matrix4::from_row_slice(&f)).ok())
            .flatten()
    });
    Ok(PnpCase {
        points: pts,
        pixels: pix,
        camera: cam,
        truth,
    })
}

pub fn pnp(a: PnpArgs) -> Result<()> {
    let text = std::fs::read_to_string(&a.case)
        .with_context(|| format!("cannot read {}", a.case.display()))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{} is not JSON", a.case.display()))?;
    let PnpCase {
        points: pts,
        pixels: pix,
        camera: cam,
        truth,
    } = case_arrays(&v)?;
    let params = PnpParams::default();
    let mut times = Vec::new();
    let mut last = None;
    for _ in 0..a.repeat.max(1) {
        let t0 = Instant::now();
        let r = pnp_ransac(&pts, &pix, &cam, &params)?;
        times.push(t0.elapsed().as_secs_f64() * 1e3);
        last = Some(r);
    }
    let r = last.context("no run")?;
    let ours = median(times);
    let err = |t: &SE3<f64>| {
        truth.map(|g| {
            (
                t.rotation_distance(&g).to_degrees(),
                (t.translation() - g.translation()).norm() * 1e3,
            )
        })
    };
    println!(
        "PnP-RANSAC on {} matches ({}), 8 px, confidence 0.999, median of {} runs.",
        pts.len(),
        a.case.display(),
        a.repeat
    );
    println!();
    println!("| solver | ms | iterations | inliers | rotation error deg | translation error mm |");
    println!("|---|---|---|---|---|---|");
    let (re, te) = err(&r.cam_from_obj).map_or(("-".into(), "-".into()), |(x, y)| {
        (format!("{x:.4}"), format!("{y:.4}"))
    });
    println!(
        "| gsgtrack (P3P + LM) | {ours:.2} | {} | {} | {re} | {te} |",
        r.iterations, r.num_inliers
    );
    let python = a
        .python
        .or_else(|| std::env::var("GSGTRACK_PYTHON").ok())
        .unwrap_or_else(|| "python3".into());
    let script = PathBuf::from("scripts/bench_pnp_opencv.py");
    let out = Command::new(&python)
        .arg(&script)
        .arg(&a.case)
        .arg(a.repeat.max(1).to_string())
        .output();
    match out {
        Ok(o) if o.status.success() => {
            let p: serde_json::Value =
                serde_json::from_slice(&o.stdout).context("the OpenCV peer printed no JSON")?;
            let ms = p["median_ms"].as_f64().context("no median_ms")?;
            let fmt = |k: &str, s: f64| {
                p[k].as_f64()
                    .map_or("-".into(), |x| format!("{:.4}", x * s))
            };
            println!(
                "| OpenCV {} (SQPnP + refineLM) | {ms:.2} | - | {} | {} | {} |",
                p["version"].as_str().unwrap_or("?"),
                p["inliers"],
                fmt("rotation_error_deg", 1.0),
                fmt("translation_error_m", 1e3)
            );
            println!();
            println!("gsgtrack / OpenCV time: {:.2}", ours / ms);
        }
        Ok(o) => eprintln!(
            "note: no OpenCV peer ({python} {}): {}",
            script.display(),
            String::from_utf8_lossy(&o.stderr)
                .lines()
                .last()
                .unwrap_or("failed")
        ),
        Err(e) => eprintln!("note: no OpenCV peer: cannot run {python}: {e}"),
    }
    Ok(())
}
