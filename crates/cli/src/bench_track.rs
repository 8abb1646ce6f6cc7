//! `gsgtrack bench track`: the tracker on full-length synthetic `ho3d`
//! sequences of the shipped objects, with accuracy, reconstruction and
//! speed, against a standing-still baseline evaluated in the same run.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use gsgtrack_eval::report::{Summary, model_from_mesh};
use gsgtrack_eval::synth::{Motion, Preset, SynthParams};
use gsgtrack_pipeline::RunOptions;
use gsgtrack_pipeline::flow::{mesh_path, standing_still, synthesise, track_and_evaluate};

/// Options of `bench track`.
#[derive(clap::Args, Debug)]
pub struct TrackArgs {
    /// Tracker configuration (default: the built-in defaults, which equal
    /// configs/gsgtrack.toml).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Frames per sequence.
    #[arg(long, default_value_t = 100)]
    frames: usize,
    /// Objects (shipped glTF names in assets/ycb, or paths).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "006_mustard_bottle_textured.gltf,010_potted_meat_can_textured.gltf"
    )]
    objects: Vec<String>,
    /// Sequence seeds: one sequence per object and seed (several seeds
    /// tell a change's effect from one sequence's luck).
    #[arg(long, value_delimiter = ',', default_value = "0")]
    seeds: Vec<u64>,
    /// The object's motion: smooth or stop_go (see `gsgtrack synth --help`).
    #[arg(long, default_value = "smooth")]
    motion: String,
    /// Work folder (sequences and tracker outputs are kept there).
    #[arg(long, default_value = "gsgtrack-bench-track")]
    out: PathBuf,
    /// Print the rows as JSON (one object per sequence, with every key of
    /// `gsgtrack eval --json`, plus `object`, `seed`, `motion`, `fps` and
    /// the standing-still baseline's `still_*`) instead of the table.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    set: crate::run::SetArg,
    #[command(flatten)]
    renderer: crate::run::RendererArg,
}

/// One sequence's figures.
struct Row {
    name: String,
    seed: u64,
    frames: usize,
    eval: Summary,
    still: Summary,
    fps: f64,
}

pub fn track(a: TrackArgs) -> Result<()> {
    let mut cfg = crate::run::load_config(a.config.as_deref(), &a.set)?;
    a.renderer.apply(&mut cfg);
    let motion: Motion = a.motion.parse()?;
    let mut rows = Vec::new();
    for obj in &a.objects {
        let path = mesh_path(obj);
        let name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        for &seed in &a.seeds {
            let dir = a.out.join(format!("{name}-{}-{seed}", a.motion));
            let seq_dir = dir.join("sequence");
            eprintln!(
                "bench track: synthesising {} ho3d frames of {name} (640 x 480, {} motion, seed {seed}) ...",
                a.frames, a.motion
            );
            let mesh = synthesise(
                &path,
                SynthParams {
                    motion,
                    ..SynthParams::new(Preset::Ho3d, a.frames, seed)
                },
                &seq_dir,
            )?;
            let model = model_from_mesh(&mesh, 50_000);
            let t0 = Instant::now();
            let opts = RunOptions {
                progress: true,
                ..RunOptions::default()
            };
            let x = track_and_evaluate(&cfg, &seq_dir, &dir.join("track"), &opts, &model)?;
            eprintln!(
                "bench track: {name} seed {seed}: {} frames in {:.0} s",
                x.run.frames,
                t0.elapsed().as_secs_f64()
            );
            // The peer: the first frame's pose held for the whole sequence.
            let b = standing_still(&seq_dir, &dir.join("standing-still"), &model)?;
            rows.push(Row {
                name: name.clone(),
                seed,
                frames: x.run.frames,
                eval: x.eval.summary,
                still: b.summary,
                fps: x.run.fps,
            });
        }
    }
    if a.json {
        let out: Vec<serde_json::Value> = rows
            .iter()
            .map(|r| {
                let mut v = serde_json::to_value(&r.eval).unwrap_or_default();
                if let Some(o) = v.as_object_mut() {
                    o.insert("object".into(), r.name.clone().into());
                    o.insert("seed".into(), r.seed.into());
                    o.insert("motion".into(), a.motion.clone().into());
                    o.insert("fps".into(), r.fps.into());
                    o.insert("still_adds_auc_10cm".into(), r.still.adds_auc_10cm.into());
                    o.insert("still_add_auc_10cm".into(), r.still.add_auc_10cm.into());
                    o.insert(
                        "still_mean_rotation_error_deg".into(),
                        r.still.mean_rotation_error_deg.into(),
                    );
                }
                v
            })
            .collect();
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    println!(
        "gsgtrack bench track: synthetic ho3d ({} motion), simulated prior (reference profile), AUCs over [0, 0.1] m; standing still = the first pose held",
        a.motion
    );
    println!(
        "| object | seed | frames | ADD-S AUC | ADD AUC | rot. err. mean / max deg | PSNR / PSNR_gt | SSIM | IoU mean / min | floaters % | fps | standing still ADD-S / ADD, rot. |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    let opt = |v: Option<f64>, d: usize| v.map_or("-".to_string(), |x| format!("{x:.d$}"));
    for r in &rows {
        let m = &r.eval;
        println!(
            "| {} | {} | {} | {:.1} | {:.1} | {:.1} / {:.1} | {} / {} | {} | {} / {} | {} | {:.2} | {:.1} / {:.1}, {:.1} |",
            r.name,
            r.seed,
            r.frames,
            m.adds_auc_10cm,
            m.add_auc_10cm,
            m.mean_rotation_error_deg,
            m.max_rotation_error_deg,
            opt(m.psnr, 1),
            opt(m.psnr_gt, 1),
            opt(m.ssim, 3),
            opt(m.mean_iou, 2),
            opt(m.min_iou, 2),
            opt(m.floater_pct, 0),
            r.fps,
            r.still.adds_auc_10cm,
            r.still.add_auc_10cm,
            r.still.mean_rotation_error_deg
        );
    }
    if rows.len() > 1 {
        let n = rows.len() as f64;
        let mean = |f: &dyn Fn(&Row) -> f64| rows.iter().map(f).sum::<f64>() / n;
        let mean_opt = |f: &dyn Fn(&Row) -> Option<f64>| {
            let v: Vec<f64> = rows.iter().filter_map(f).collect();
            (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
        };
        println!(
            "| mean | | | {:.1} | {:.1} | {:.1} / {:.1} | {} / {} | {} | {} / {} | {} | {:.2} | {:.1} / {:.1}, {:.1} |",
            mean(&|r| r.eval.adds_auc_10cm),
            mean(&|r| r.eval.add_auc_10cm),
            mean(&|r| r.eval.mean_rotation_error_deg),
            mean(&|r| r.eval.max_rotation_error_deg),
            opt(mean_opt(&|r| r.eval.psnr), 1),
            opt(mean_opt(&|r| r.eval.psnr_gt), 1),
            opt(mean_opt(&|r| r.eval.ssim), 3),
            opt(mean_opt(&|r| r.eval.mean_iou), 2),
            opt(mean_opt(&|r| r.eval.min_iou), 2),
            opt(mean_opt(&|r| r.eval.floater_pct), 0),
            mean(&|r| r.fps),
            mean(&|r| r.still.adds_auc_10cm),
            mean(&|r| r.still.add_auc_10cm),
            mean(&|r| r.still.mean_rotation_error_deg)
        );
    }
    Ok(())
}
