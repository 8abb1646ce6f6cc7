//! `gsgtrack bench structure` and `gsgtrack bench pnp`: the structure
//! graph's geometric optimisation (Schur complement against a plain sparse
//! Cholesky of the same problem) and PnP-RANSAC (against OpenCV through
//! Python when a peer is available), each as ratios measured in one run.

use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use gsgtrack_geom::pnp::{PnpCase, PnpParams, pnp_ransac};
use gsgtrack_lie::SE3;
use gsgtrack_splat::bench::median;
use gsgtrack_structure::testing::time_geometric_solvers;

use crate::bench::parse_size;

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
            let t = time_geometric_solvers(n, dw * 2, dh * 2, a.iterations, a.repeat)?;
            println!(
                "| {n} | {dw}x{dh} | {} | {} | {:.1} | {:.1} | {:.2} |",
                t.residuals,
                t.depth_variables,
                t.schur_ms,
                t.sparse_ms,
                t.schur_ms / t.sparse_ms
            );
        }
    }
    Ok(())
}

pub fn pnp(a: PnpArgs) -> Result<()> {
    let text = std::fs::read_to_string(&a.case)
        .with_context(|| format!("cannot read {}", a.case.display()))?;
    let case: PnpCase = serde_json::from_str(&text).with_context(|| {
        format!(
            "{} is not a PnP case (points_obj, pixels, K)",
            a.case.display()
        )
    })?;
    let (pts, pix, cam, truth) = (
        case.points(),
        case.pixel_vectors(),
        case.camera(),
        case.truth(),
    );
    let params = PnpParams::default();
    let mut times = Vec::new();
    let mut last = None;
    for _ in 0..a.repeat.max(1) {
        let t0 = Instant::now();
        // Mismatched or too few matches are refused by `pnp_ransac`.
        let r =
            pnp_ransac(&pts, &pix, &cam, &params).with_context(|| a.case.display().to_string())?;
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
