//! `gsgtrack bench pnp` as a library: PnP-RANSAC on an oracle case (the
//! matches, the intrinsics and optionally the true pose, as JSON), timed
//! beside OpenCV's `solvePnPRansac` run through Python in the same run
//! (`scripts/bench_pnp_opencv.py`) when such a peer is available.

use std::path::Path;
use std::process::Command;
use std::time::Instant;

use gsgtrack_geom::pnp::{PnpCase, PnpParams, pnp_ransac};
use gsgtrack_lie::SE3;
use gsgtrack_splat::bench::median;
use serde::Serialize;

use crate::error::{Context, PipelineError, Result};

/// One solver's figures.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PnpBenchRow {
    /// The solver, in words.
    pub solver: String,
    /// Median time per solve.
    pub ms: f64,
    /// RANSAC iterations (ours only).
    pub iterations: Option<usize>,
    /// Inliers of the answer (`None` when the peer did not say).
    pub inliers: Option<usize>,
    /// Rotation error against the case's true pose, when it has one.
    pub rotation_error_deg: Option<f64>,
    /// Translation error against the case's true pose, when it has one.
    pub translation_error_mm: Option<f64>,
}

/// What [`bench_pnp`] measured.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PnpBench {
    /// Matches in the case.
    pub matches: usize,
    /// Timed repetitions.
    pub repeat: usize,
    /// Ours first, then the OpenCV peer when it ran.
    pub rows: Vec<PnpBenchRow>,
    /// Why there is no peer row.
    pub peer_note: Option<String>,
}

/// Times [`pnp_ransac`] on the case in `case` (`repeat` runs, the median),
/// then the OpenCV peer through `python` (its failure is a note, not an
/// error).
pub fn bench_pnp(case: &Path, repeat: usize, python: &str) -> Result<PnpBench> {
    let text =
        std::fs::read_to_string(case).with_context(|| format!("cannot read {}", case.display()))?;
    let c: PnpCase = serde_json::from_str(&text).map_err(|e| {
        PipelineError::Invalid(format!(
            "{} is not a PnP case (points_obj, pixels, K): {e}",
            case.display()
        ))
    })?;
    let (pts, pix, cam, truth) = (c.points(), c.pixel_vectors(), c.camera(), c.truth());
    let params = PnpParams::default();
    let repeat = repeat.max(1);
    let (mut times, mut last) = (Vec::new(), None);
    for _ in 0..repeat {
        let t0 = Instant::now();
        // Mismatched or too few matches are refused by `pnp_ransac`.
        let r = pnp_ransac(&pts, &pix, &cam, &params)
            .map_err(|e| PipelineError::Invalid(format!("{}: {e}", case.display())))?;
        times.push(t0.elapsed().as_secs_f64() * 1e3);
        last = Some(r);
    }
    let r = last.context("no run")?;
    let err = |t: &SE3<f64>| {
        truth.map(|g| {
            (
                t.rotation_distance(&g).to_degrees(),
                (t.translation() - g.translation()).norm() * 1e3,
            )
        })
    };
    let e = err(&r.cam_from_obj);
    let mut rows = vec![PnpBenchRow {
        solver: "gsgtrack (P3P + LM)".into(),
        ms: median(times),
        iterations: Some(r.iterations),
        inliers: Some(r.num_inliers),
        rotation_error_deg: e.map(|x| x.0),
        translation_error_mm: e.map(|x| x.1),
    }];
    let script = Path::new("scripts/bench_pnp_opencv.py");
    let out = Command::new(python)
        .arg(script)
        .arg(case)
        .arg(repeat.to_string())
        .output();
    let peer_note = match out {
        Ok(o) if o.status.success() => {
            let p: serde_json::Value =
                serde_json::from_slice(&o.stdout).context("the OpenCV peer printed no JSON")?;
            rows.push(PnpBenchRow {
                solver: format!(
                    "OpenCV {} (SQPnP + refineLM)",
                    p["version"].as_str().unwrap_or("?")
                ),
                ms: p["median_ms"]
                    .as_f64()
                    .context("the OpenCV peer gave no median_ms")?,
                iterations: None,
                inliers: p["inliers"].as_u64().map(|n| n as usize),
                rotation_error_deg: p["rotation_error_deg"].as_f64(),
                translation_error_mm: p["translation_error_m"].as_f64().map(|x| x * 1e3),
            });
            None
        }
        Ok(o) => Some(format!(
            "no OpenCV peer ({python} {}): {}",
            script.display(),
            String::from_utf8_lossy(&o.stderr)
                .lines()
                .last()
                .unwrap_or("failed")
        )),
        Err(e) => Some(format!("no OpenCV peer: cannot run {python}: {e}")),
    };
    Ok(PnpBench {
        matches: pts.len(),
        repeat,
        rows,
        peer_note,
    })
}

/// The Markdown table `gsgtrack bench pnp` prints, with the time ratio
/// against the peer when it ran.
pub fn pnp_bench_table(b: &PnpBench) -> String {
    let opt = |x: Option<f64>| x.map_or("-".into(), |v| format!("{v:.4}"));
    let mut t = String::from(
        "| solver | ms | iterations | inliers | rotation error deg | translation error mm |\n|---|---|---|---|---|---|\n",
    );
    for r in &b.rows {
        t += &format!(
            "| {} | {:.2} | {} | {} | {} | {} |\n",
            r.solver,
            r.ms,
            r.iterations.map_or("-".into(), |i| i.to_string()),
            r.inliers.map_or("-".into(), |i| i.to_string()),
            opt(r.rotation_error_deg),
            opt(r.translation_error_mm)
        );
    }
    if let [ours, peer] = b.rows.as_slice() {
        t += &format!("\ngsgtrack / OpenCV time: {:.2}\n", ours.ms / peer.ms);
    }
    t
}
