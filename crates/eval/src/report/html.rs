//! The HTML report of an evaluation: `metrics.json`, `index.html` and
//! its plots (recall curves, per-frame errors, trajectory).

use std::path::Path;

use super::{Evaluation, FrameMetrics, plot, summary_json};
use crate::EvalError;
use crate::io::text::write_atomic;

fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:.digits$}"),
        Some(_) => "inf".into(),
        None => "-".into(),
    }
}

/// Writes the report into `out`: `metrics.json` (summary, options, per
/// frame), `recall.png` (ADD/ADD-S recall against the threshold),
/// `errors.png` (per-frame ADD, ADD-S and rotation error), `trajectory.png`
/// (top and side views of the camera in the object frame),
/// `panel_<frame>.png` for the first, middle and last frame (the frame,
/// the model at the estimated pose and the difference; see
/// [`Panel`](super::Panel)) and `index.html`, which shows them with the
/// metrics table. `title` heads
/// the page (e.g. the sequence name).
pub fn write_report(out: &Path, title: &str, e: &Evaluation) -> Result<(), EvalError> {
    std::fs::create_dir_all(out).map_err(|err| EvalError::io(out, err))?;
    let json = serde_json::json!({ "summary": summary_json(e), "options": e.options, "per_frame": e.per_frame });
    write_atomic(&out.join("metrics.json"), &format!("{json:#}\n"))?;
    write_plots(out, e)?;
    let mut panels = String::new();
    for p in &e.panels {
        let name = format!("panel_{}.png", p.frame);
        crate::io::image::write_rgb8(&out.join(&name), p.width, p.height, &p.rgb)?;
        panels.push_str(&format!(
            "<figure><img src=\"{n}\" alt=\"frame {f}: the frame, the model at the estimated pose, the difference\"><figcaption>frame {f}: PSNR {psnr} dB</figcaption></figure>\n",
            n = html_escape(&name),
            f = html_escape(&p.frame),
            psnr = fmt_opt(p.psnr, 2)
        ));
    }
    let panels = if panels.is_empty() {
        String::new()
    } else {
        format!(
            "<h2>The model at the estimated poses</h2>\n<p>Left to right: the frame, the model rendered at the estimated pose, and three times their absolute difference on the visible mask.</p>\n{panels}"
        )
    };
    let s = &e.summary;
    let rows: Vec<(&str, String)> = vec![
        (
            "Frames tracked",
            format!("{} / {}", s.tracked_frames, s.frames),
        ),
        ("ADD-S AUC (VOCap) [%]", format!("{:.2}", s.adds_auc)),
        ("ADD AUC (VOCap) [%]", format!("{:.2}", s.add_auc)),
        (
            "ADD-S AUC (trapezoid) [%]",
            format!("{:.2}", s.adds_auc_trapezoid),
        ),
        (
            "ADD AUC (trapezoid) [%]",
            format!("{:.2}", s.add_auc_trapezoid),
        ),
        ("AUC range [m]", format!("[0, {}]", s.auc_max_m)),
        (
            "ADD-S AUC on [0, 0.1 m] [%]",
            format!("{:.2}", s.adds_auc_10cm),
        ),
        (
            "ADD AUC on [0, 0.1 m] [%]",
            format!("{:.2}", s.add_auc_10cm),
        ),
        ("Mean ADD-S [cm]", fmt_opt(Some(s.mean_adds_cm), 2)),
        ("Mean ADD [cm]", fmt_opt(Some(s.mean_add_cm), 2)),
        (
            "Mean rotation error [deg]",
            fmt_opt(Some(s.mean_rotation_error_deg), 2),
        ),
        (
            "Median / max rotation error [deg]",
            format!(
                "{} / {}",
                fmt_opt(Some(s.median_rotation_error_deg), 2),
                fmt_opt(Some(s.max_rotation_error_deg), 2)
            ),
        ),
        ("APE, first-frame aligned [cm]", fmt_opt(Some(s.ape_cm), 2)),
        ("APE, SE(3)-aligned [cm]", fmt_opt(Some(s.ape_se3_cm), 2)),
        ("APE, Sim(3)-aligned [cm]", fmt_opt(s.ape_sim3_cm, 2)),
        ("RPE [cm]", fmt_opt(s.rpe_cm, 2)),
        ("PSNR [dB]", fmt_opt(s.psnr, 2)),
        ("SSIM", fmt_opt(s.ssim, 4)),
        ("PSNR at the true poses [dB]", fmt_opt(s.psnr_gt, 2)),
        ("SSIM at the true poses", fmt_opt(s.ssim_gt, 4)),
        (
            "Silhouette IoU mean / min",
            format!("{} / {}", fmt_opt(s.mean_iou, 3), fmt_opt(s.min_iou, 3)),
        ),
        ("Chamfer [cm]", fmt_opt(s.chamfer_cm, 2)),
        (
            "Floaters [% of opaque Gaussians]",
            fmt_opt(s.floater_pct, 1),
        ),
    ];
    let table: String = rows
        .iter()
        .map(|(k, v)| {
            format!(
                "<tr><th>{}</th><td>{}</td></tr>\n",
                html_escape(k),
                html_escape(v)
            )
        })
        .collect();
    let opts = serde_json::to_string_pretty(&e.options).unwrap_or_default();
    let html = format!(
        r#"<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>gsgtrack evaluation: {title}</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:2em auto;color:#222}}
table{{border-collapse:collapse}}th,td{{border:1px solid #ccc;padding:4px 10px;text-align:left}}
td{{font-variant-numeric:tabular-nums}}img{{max-width:100%;margin:0.5em 0}}</style></head>
<body><h1>gsgtrack evaluation: {title}</h1>
<p>Poses are aligned by the first frame (est &larr; est est<sub>0</sub><sup>-1</sup> gt<sub>0</sub>) when the options say so;
AUCs integrate recall over the threshold range; APE/RPE are on the camera trajectory in the object frame.</p>
<table>
{table}</table>
<h2>Recall</h2><img src="recall.png" alt="ADD and ADD-S recall against the threshold">
<h2>Per-frame errors</h2><img src="errors.png" alt="per-frame ADD, ADD-S and rotation error">
<h2>Trajectory</h2><img src="trajectory.png" alt="camera trajectory in the object frame">
{panels}<h2>Options</h2><pre>{opts}</pre>
<p>Per-frame figures: <a href="metrics.json">metrics.json</a>.</p>
</body></html>
"#,
        title = html_escape(title),
        opts = html_escape(&opts)
    );
    write_atomic(&out.join("index.html"), &html)
}

fn write_plots(out: &Path, e: &Evaluation) -> Result<(), EvalError> {
    use plot::{ALT, Chart, EST, GT, Series, line_chart};
    let max_cm = e.summary.auc_max_m * 100.0;
    let recall = |f: fn(&FrameMetrics) -> Option<f64>| -> Vec<(f64, f64)> {
        let n = e.per_frame.len().max(1) as f64;
        let errs: Vec<f64> = e
            .per_frame
            .iter()
            .map(|m| f(m).map_or(f64::INFINITY, |v| v * 100.0))
            .collect();
        (0..=200)
            .map(|k| {
                let t = max_cm * k as f64 / 200.0;
                (
                    t,
                    errs.iter().filter(|&&x| x <= t).count() as f64 / n * 100.0,
                )
            })
            .collect()
    };
    let size = (760, 440);
    line_chart(
        &out.join("recall.png"),
        &Chart {
            title: "Recall against the error threshold",
            x_label: "threshold [cm]",
            y_label: "frames below [%]",
            x_range: Some((0.0, max_cm)),
            y_range: Some((0.0, 100.0)),
            equal_aspect: false,
            integer_x: false,
        },
        &[
            Series {
                name: format!("ADD-S (AUC {:.1})", e.summary.adds_auc),
                color: ALT,
                points: recall(|m| m.adds_m),
            },
            Series {
                name: format!("ADD (AUC {:.1})", e.summary.add_auc),
                color: EST,
                points: recall(|m| m.add_m),
            },
        ],
        size,
    )?;
    let per_frame = |f: fn(&FrameMetrics) -> Option<f64>, scale: f64| -> Vec<(f64, f64)> {
        e.per_frame
            .iter()
            .enumerate()
            .map(|(i, m)| (i as f64, f(m).map_or(f64::NAN, |v| v * scale)))
            .collect()
    };
    line_chart(
        &out.join("errors.png"),
        &Chart {
            title: "Per-frame errors",
            x_label: "frame",
            y_label: "cm / degrees",
            x_range: None,
            y_range: None,
            equal_aspect: false,
            integer_x: true,
        },
        &[
            Series {
                name: "ADD [cm]".into(),
                color: EST,
                points: per_frame(|m| m.add_m, 100.0),
            },
            Series {
                name: "ADD-S [cm]".into(),
                color: ALT,
                points: per_frame(|m| m.adds_m, 100.0),
            },
            Series {
                name: "rotation [deg]".into(),
                color: GT,
                points: per_frame(|m| m.rotation_error_deg, 1.0),
            },
        ],
        size,
    )?;
    // Top view (x, z) of the camera positions in the object frame, in cm.
    let view = |a: usize, b: usize| -> [Series; 2] {
        [
            Series {
                name: "ground truth".into(),
                color: GT,
                points: e
                    .gt_trajectory
                    .iter()
                    .map(|p| (p[a] * 100.0, p[b] * 100.0))
                    .collect(),
            },
            Series {
                name: "estimate".into(),
                color: EST,
                points: e
                    .est_trajectory
                    .iter()
                    .map(|p| p.map_or((f64::NAN, f64::NAN), |p| (p[a] * 100.0, p[b] * 100.0)))
                    .collect(),
            },
        ]
    };
    line_chart(
        &out.join("trajectory.png"),
        &Chart {
            title: "Camera in the object frame, top view",
            x_label: "x [cm]",
            y_label: "z [cm]",
            x_range: None,
            y_range: None,
            equal_aspect: true,
            integer_x: false,
        },
        &view(0, 2),
        size,
    )
}
