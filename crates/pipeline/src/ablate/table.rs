//! The sweep's tables: `table.md`, `index.html` and the recall plots.

use std::path::Path;

use gsgtrack_eval::io::text::write_atomic;
use gsgtrack_eval::report::plot::{Chart, Series, line_chart};

use super::pairs::{finished, pair_dir};
use super::suite::{PairResult, ResolvedConfig, Suite};
use crate::error::Result;

/// A summary number formatted, or "-".
pub(crate) fn num(summary: &serde_json::Value, key: &str, digits: usize) -> String {
    summary
        .get(key)
        .and_then(serde_json::Value::as_f64)
        .map_or("-".into(), |x| format!("{x:.digits$}"))
}

/// The table's columns: summary key, heading, digits.
pub(crate) const COLUMNS: [(&str, &str, usize); 8] = [
    ("adds_auc", "ADD-S AUC", 2),
    ("add_auc", "ADD AUC", 2),
    ("psnr", "PSNR dB", 2),
    ("ssim", "SSIM", 3),
    ("chamfer_cm", "Chamfer cm", 2),
    ("ape_cm", "APE cm", 2),
    ("rpe_cm", "RPE cm", 2),
    ("fps", "fps", 2),
];

/// The pruner columns after [`COLUMNS`]: the chain's recall of the
/// simulated prior's injected failures and the share of good pairs it
/// dropped, pooled over the sequences (percent; "-" with a real prior).
pub(crate) const PRUNER_COLUMNS: [&str; 2] = ["failures caught %", "good pairs lost %"];

/// One table row: per-column means over the sequences with a result.
pub(crate) struct Row<'a> {
    pub(crate) config: &'a ResolvedConfig,
    pub(crate) results: Vec<Option<PairResult>>,
}

impl Row<'_> {
    fn value(r: &PairResult, key: &str) -> Option<f64> {
        if key == "fps" {
            Some(r.fps)
        } else {
            r.summary.get(key).and_then(serde_json::Value::as_f64)
        }
    }

    /// The mean of `key` over the finished sequences that have it.
    fn mean(&self, key: &str) -> Option<f64> {
        let v: Vec<f64> = self
            .results
            .iter()
            .flatten()
            .filter_map(|r| Self::value(r, key))
            .collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    }

    /// The chain's scores pooled over the finished sequences.
    fn chain(&self) -> Option<gsgtrack_prune::PrunerScore> {
        gsgtrack_prune::merge_scores(
            self.results
                .iter()
                .flatten()
                .map(|r| r.pruner_scores.as_slice()),
        )
        .into_iter()
        .find(|s| s.pruner == gsgtrack_prune::CHAIN)
    }

    fn finished(&self) -> usize {
        self.results.iter().flatten().count()
    }
}

pub(crate) fn fmt(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |x| format!("{x:.digits$}"))
}

/// Writes `table.md`, `index.html` and the recall plots from the results
/// in `out`.
pub(crate) fn tabulate(out: &Path, suite: &Suite, jobs: usize) -> Result<()> {
    let rows: Vec<Row> = suite
        .configs
        .iter()
        .map(|c| Row {
            config: c,
            results: suite
                .sequences
                .iter()
                .map(|s| finished(out, c, s))
                .collect(),
        })
        .collect();
    let n_seq = suite.sequences.len();
    let mut md = format!("# {}\n\n", suite.title);
    if let Some(d) = &suite.description {
        md.push_str(&format!("{}\n\n", d.trim()));
    }
    let threads: Vec<usize> = rows
        .iter()
        .flat_map(|r| r.results.iter().flatten().map(|p| p.threads))
        .collect();
    md.push_str(&format!(
        "Means over {n_seq} sequence(s); AUCs in percent on [0, 0.3] m (VOCap), PSNR/SSIM in the mask at the true views, poses aligned by the first frame (as `gsgtrack eval`). fps: tracking only, {}{}.\n\n",
        match (threads.iter().min(), threads.iter().max()) {
            (Some(a), Some(b)) if a == b => format!("{a} thread(s) per run"),
            (Some(a), Some(b)) => format!("{a}-{b} threads per run"),
            _ => "no runs yet".into(),
        },
        if jobs > 1 {
            format!(", {jobs} runs at a time")
        } else {
            String::new()
        }
    ));
    let mut head = vec!["configuration".to_string(), "runs".to_string()];
    head.extend(COLUMNS.iter().map(|c| c.1.to_string()));
    head.extend(PRUNER_COLUMNS.iter().map(|c| c.to_string()));
    head.extend(
        suite
            .sequences
            .iter()
            .map(|s| format!("{} ADD-S / ADD", s.name)),
    );
    let mut table: Vec<Vec<String>> = Vec::new();
    for r in &rows {
        let mut cells = vec![
            r.config.label.clone(),
            format!("{}/{}", r.finished(), n_seq),
        ];
        cells.extend(COLUMNS.iter().map(|(k, _, d)| fmt(r.mean(k), *d)));
        let chain = r.chain();
        cells.push(fmt(
            chain.as_ref().and_then(|c| c.recall()).map(|x| 100.0 * x),
            1,
        ));
        cells.push(fmt(
            chain
                .as_ref()
                .and_then(|c| c.good_lost_rate())
                .map(|x| 100.0 * x),
            1,
        ));
        cells.extend(r.results.iter().map(|p| match p {
            Some(p) => format!(
                "{} / {}",
                num(&p.summary, "adds_auc", 2),
                num(&p.summary, "add_auc", 2)
            ),
            None => "-".into(),
        }));
        table.push(cells);
    }
    md.push_str(&format!("| {} |\n", head.join(" | ")));
    md.push_str(&format!("|{}\n", "---|".repeat(head.len())));
    for cells in &table {
        md.push_str(&format!("| {} |\n", cells.join(" | ")));
    }
    md.push_str(
        "\nPer pair: runs/CONFIG/SEQUENCE/eval/index.html (the `gsgtrack eval` report) and track/run.json.\n",
    );
    write_atomic(&out.join("table.md"), &md)?;
    let plots = recall_plots(out, suite, &rows)?;
    let esc = |s: &str| {
        s.replace('&', "&amp;")
            .replace('<', "&lt;")
            .replace('>', "&gt;")
    };
    let mut html = format!(
        "<!doctype html><html><head><meta charset=\"utf-8\"><title>{t}</title><style>body{{font-family:sans-serif;margin:2em}}table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:4px 8px;text-align:right}}td:first-child,th:first-child{{text-align:left}}</style></head><body><h1>{t}</h1>",
        t = esc(&suite.title)
    );
    if let Some(d) = &suite.description {
        html.push_str(&format!("<p>{}</p>", esc(d.trim())));
    }
    html.push_str("<table><tr>");
    for h in &head {
        html.push_str(&format!("<th>{}</th>", esc(h)));
    }
    html.push_str("</tr>");
    for (r, cells) in rows.iter().zip(&table) {
        html.push_str("<tr>");
        for (i, cell) in cells.iter().enumerate() {
            let first = 2 + COLUMNS.len() + PRUNER_COLUMNS.len();
            let link = i >= first;
            let seq = i.checked_sub(first).map(|j| &suite.sequences[j]);
            match seq {
                Some(s) if link && cell != "-" => html.push_str(&format!(
                    "<td><a href=\"runs/{}/{}/eval/index.html\">{}</a></td>",
                    r.config.name,
                    s.name,
                    esc(cell)
                )),
                _ => html.push_str(&format!("<td>{}</td>", esc(cell))),
            }
        }
        html.push_str("</tr>");
    }
    html.push_str("</table>");
    for p in plots {
        html.push_str(&format!("<p><img src=\"{p}\"></p>"));
    }
    html.push_str("</body></html>\n");
    write_atomic(&out.join("index.html"), &html)?;
    println!("{md}");
    eprintln!(
        "tables: {} and {}",
        out.join("table.md").display(),
        out.join("index.html").display()
    );
    Ok(())
}

/// ADD-S and ADD recall against the threshold, one curve per
/// configuration over all its sequences' frames (from each pair's
/// eval/metrics.json).
pub(crate) fn recall_plots(out: &Path, suite: &Suite, rows: &[Row]) -> Result<Vec<&'static str>> {
    const COLORS: [(u8, u8, u8); 8] = [
        (214, 39, 40),
        (31, 119, 180),
        (44, 160, 44),
        (255, 127, 14),
        (148, 103, 189),
        (140, 86, 75),
        (227, 119, 194),
        (23, 190, 207),
    ];
    let mut written = Vec::new();
    for (key, file, title) in [
        ("adds_m", "adds_recall.png", "ADD-S recall"),
        ("add_m", "add_recall.png", "ADD recall"),
    ] {
        let mut series = Vec::new();
        for (k, r) in rows.iter().enumerate() {
            let mut errs: Vec<f64> = Vec::new();
            for (s, p) in suite.sequences.iter().zip(&r.results) {
                if p.is_none() {
                    continue;
                }
                let metrics = pair_dir(out, &r.config.name, &s.name).join("eval/metrics.json");
                let Some(v) = std::fs::read_to_string(&metrics)
                    .ok()
                    .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
                else {
                    continue;
                };
                let frames = v["per_frame"].as_array().cloned().unwrap_or_default();
                // An untracked frame (null) never counts as recalled.
                errs.extend(
                    frames
                        .iter()
                        .map(|f| f[key].as_f64().unwrap_or(f64::INFINITY)),
                );
            }
            if errs.is_empty() {
                continue;
            }
            let points = (0..=300)
                .map(|i| {
                    let t = f64::from(i) * 0.001;
                    let n = errs.iter().filter(|&&e| e < t).count();
                    (t * 100.0, 100.0 * n as f64 / errs.len() as f64)
                })
                .collect();
            let (cr, cg, cb) = COLORS[k % COLORS.len()];
            series.push(Series {
                name: r.config.label.clone(),
                color: plotters::style::RGBColor(cr, cg, cb),
                points,
            });
        }
        if series.is_empty() {
            continue;
        }
        line_chart(
            &out.join(file),
            &Chart {
                title,
                x_label: "threshold (cm)",
                y_label: "frames below (%)",
                x_range: Some((0.0, 30.0)),
                y_range: Some((0.0, 100.0)),
                equal_aspect: false,
                integer_x: false,
            },
            &series,
            (720, 480),
        )?;
        written.push(file);
    }
    Ok(written)
}
