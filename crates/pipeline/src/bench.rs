//! `gsgtrack bench track` as a library: the tracker on synthetic `ho3d`
//! sequences of several objects and seeds, each evaluated beside the
//! standing-still peer (the first pose held) in the same run, as rows that
//! serialise to JSON and print as a Markdown table.

use std::path::{Path, PathBuf};
use std::time::Instant;

use gsgtrack_eval::report::{Summary, model_from_mesh};
use gsgtrack_eval::synth::{Motion, Preset, SynthParams};
use gsgtrack_track::TrackerConfig;
use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::flow::{mesh_path, standing_still, synthesise, track_and_evaluate};
use crate::runner::RunOptions;

/// What [`bench_track`] runs.
#[derive(Clone, Debug, PartialEq)]
pub struct BenchTrackSpec {
    /// Objects: shipped names in `assets/ycb`, or paths of .gltf, .glb, .obj or .ply meshes.
    pub objects: Vec<String>,
    /// One sequence per object and seed.
    pub seeds: Vec<u64>,
    /// Frames per sequence.
    pub frames: usize,
    /// The object's motion.
    pub motion: Motion,
    /// Work folder: each sequence and its outputs in
    /// `OBJECT-MOTION-SEED/{sequence,track,standing-still}`.
    pub out: PathBuf,
    /// Show the tracker's progress bar.
    pub progress: bool,
}

/// One sequence's figures: every key of `gsgtrack eval --json`, plus the
/// sequence, the speed and the standing-still peer's headline figures.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BenchTrackRow {
    /// The object's name (the mesh file's stem).
    pub object: String,
    /// The sequence's seed.
    pub seed: u64,
    /// Its motion (`smooth`, `stop_go`).
    pub motion: String,
    /// The tracker's figures.
    #[serde(flatten)]
    pub eval: Summary,
    /// Frames tracked per second.
    pub fps: f64,
    /// The standing-still peer's ADD-S AUC over [0, 0.1 m].
    pub still_adds_auc_10cm: f64,
    /// The peer's ADD AUC over [0, 0.1 m].
    pub still_add_auc_10cm: f64,
    /// The peer's mean rotation error, degrees.
    pub still_mean_rotation_error_deg: f64,
}

/// Synthesises, tracks under `cfg` and evaluates every sequence of
/// `spec`, in order (object-major), with a line of progress per sequence
/// on stderr.
pub fn bench_track(cfg: &TrackerConfig, spec: &BenchTrackSpec) -> Result<Vec<BenchTrackRow>> {
    let motion_name = spec.motion.to_string();
    let mut rows = Vec::new();
    for obj in &spec.objects {
        let path = mesh_path(obj);
        let name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        for &seed in &spec.seeds {
            let dir = bench_track_dir(&spec.out, &name, spec.motion, seed);
            let seq_dir = dir.join("sequence");
            eprintln!(
                "bench track: synthesising {} ho3d frames of {name} (640 x 480, {motion_name} motion, seed {seed}) ...",
                spec.frames
            );
            let mesh = synthesise(
                &path,
                SynthParams {
                    motion: spec.motion,
                    ..SynthParams::new(Preset::Ho3d, spec.frames, seed)
                },
                &seq_dir,
            )?;
            let model = model_from_mesh(&mesh, 50_000);
            let t0 = Instant::now();
            let opts = RunOptions {
                progress: spec.progress,
                ..RunOptions::default()
            };
            let x = track_and_evaluate(cfg, &seq_dir, &dir.join("track"), &opts, &model)?;
            eprintln!(
                "bench track: {name} seed {seed}: {} frames in {:.0} s",
                x.run.frames,
                t0.elapsed().as_secs_f64()
            );
            let still = standing_still(&seq_dir, &dir.join("standing-still"), &model)?.summary;
            rows.push(BenchTrackRow {
                object: name.clone(),
                seed,
                motion: motion_name.clone(),
                eval: x.eval.summary,
                fps: x.run.fps,
                still_adds_auc_10cm: still.adds_auc_10cm,
                still_add_auc_10cm: still.add_auc_10cm,
                still_mean_rotation_error_deg: still.mean_rotation_error_deg,
            });
        }
    }
    Ok(rows)
}

/// The rows as a Markdown table, with a mean row when there are several
/// (optional figures averaged over the rows that have them).
pub fn bench_track_table(rows: &[BenchTrackRow]) -> String {
    let mut t = String::from(
        "| object | seed | frames | ADD-S AUC | ADD AUC | rot. err. mean / max deg | distance err. along / across cm | PSNR / PSNR_gt | SSIM | IoU mean / min | floaters % | fps | standing still ADD-S / ADD, rot. |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let opt = |v: Option<f64>, d: usize| v.map_or("-".to_string(), |x| format!("{x:.d$}"));
    let line = |label: &str, seed: &str, frames: &str, m: &Summary, fps: f64, still: [f64; 3]| {
        format!(
            "| {label} | {seed} | {frames} | {:.1} | {:.1} | {:.1} / {:.1} | {} / {} | {} / {} | {} | {} / {} | {} | {fps:.2} | {:.1} / {:.1}, {:.1} |\n",
            m.adds_auc_10cm,
            m.add_auc_10cm,
            m.mean_rotation_error_deg,
            m.max_rotation_error_deg,
            opt(m.mean_abs_depth_error_cm, 1),
            opt(m.mean_lateral_error_cm, 1),
            opt(m.psnr, 1),
            opt(m.psnr_gt, 1),
            opt(m.ssim, 3),
            opt(m.mean_iou, 2),
            opt(m.min_iou, 2),
            opt(m.floater_pct, 0),
            still[0],
            still[1],
            still[2]
        )
    };
    for r in rows {
        t += &line(
            &r.object,
            &r.seed.to_string(),
            &r.eval.frames.to_string(),
            &r.eval,
            r.fps,
            [
                r.still_adds_auc_10cm,
                r.still_add_auc_10cm,
                r.still_mean_rotation_error_deg,
            ],
        );
    }
    if rows.len() > 1 {
        let n = rows.len() as f64;
        let mean = |f: &dyn Fn(&BenchTrackRow) -> f64| rows.iter().map(f).sum::<f64>() / n;
        let mean_opt = |f: &dyn Fn(&BenchTrackRow) -> Option<f64>| {
            let v: Vec<f64> = rows.iter().filter_map(f).collect();
            (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
        };
        let m = Summary {
            adds_auc_10cm: mean(&|r| r.eval.adds_auc_10cm),
            add_auc_10cm: mean(&|r| r.eval.add_auc_10cm),
            mean_rotation_error_deg: mean(&|r| r.eval.mean_rotation_error_deg),
            max_rotation_error_deg: mean(&|r| r.eval.max_rotation_error_deg),
            mean_depth_error_cm: mean_opt(&|r| r.eval.mean_depth_error_cm),
            mean_abs_depth_error_cm: mean_opt(&|r| r.eval.mean_abs_depth_error_cm),
            mean_lateral_error_cm: mean_opt(&|r| r.eval.mean_lateral_error_cm),
            psnr: mean_opt(&|r| r.eval.psnr),
            psnr_gt: mean_opt(&|r| r.eval.psnr_gt),
            ssim: mean_opt(&|r| r.eval.ssim),
            mean_iou: mean_opt(&|r| r.eval.mean_iou),
            min_iou: mean_opt(&|r| r.eval.min_iou),
            floater_pct: mean_opt(&|r| r.eval.floater_pct),
            ..rows[0].eval.clone()
        };
        t += &line(
            "mean",
            "",
            "",
            &m,
            mean(&|r| r.fps),
            [
                mean(&|r| r.still_adds_auc_10cm),
                mean(&|r| r.still_add_auc_10cm),
                mean(&|r| r.still_mean_rotation_error_deg),
            ],
        );
    }
    t
}

/// The work folder of one sequence of a [`BenchTrackSpec`].
pub fn bench_track_dir(out: &Path, object: &str, motion: Motion, seed: u64) -> PathBuf {
    out.join(format!("{object}-{motion}-{seed}"))
}
