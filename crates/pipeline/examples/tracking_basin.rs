//! Where photometric tracking settles on one frame, against a run's final
//! model, from the frame's true pose and from the previous frame's
//! estimate, under each photometric rule: tells a bias of the loss (it
//! leaves the truth) from a failure of the optimiser (it stops short of a
//! lower loss). The measurements in docs/RESULTS.md "Photometric tracking
//! stops short of the rotation" were made with it.
//!
//! ```text
//! cargo run --release -p gsgtrack-pipeline --example tracking_basin -- SEQ RUN FRAME [ITERATIONS]
//! ```
//!
//! `SEQ` is a sequence folder with `annotated_poses/`, `RUN` the output
//! folder of `gsgtrack run` on it (its `model.ply` and `run.json`; run it
//! with `--frames FRAME --set mapping.final_iterations=0` for the model
//! that tracking saw online), `FRAME` the frame to track. The run's first
//! pose fixes the model's object frame against the ground truth's.

use std::path::{Path, PathBuf};

use gsgtrack_eval::io::Sequence;
use gsgtrack_eval::io::text::read_pose;
use gsgtrack_lie::{LieGroup, SE3};
use gsgtrack_pipeline::error::{Context, PipelineError, Result};
use gsgtrack_pipeline::outputs::RunReport;
use gsgtrack_pipeline::sequence::load_frame;
use gsgtrack_splat::{CpuRenderer, RenderSettings, Renderer, loss};
use gsgtrack_track::occlusion::{classify, masked_target};
use gsgtrack_track::tracking::{TrackingPhotometric, covered_pixels, track_pose};
use gsgtrack_track::{TrackerConfig, View};

/// Bad input, said in words.
fn bad(message: impl Into<String>) -> PipelineError {
    PipelineError::Invalid(message.into())
}

fn main() -> std::process::ExitCode {
    match basin() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("tracking_basin: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// Loads the inputs and prints the table.
fn basin() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 3 {
        return Err(bad("usage: tracking_basin SEQ RUN FRAME [ITERATIONS]"));
    }
    let (seq_dir, run_dir) = (PathBuf::from(&args[0]), PathBuf::from(&args[1]));
    let i: usize = args[2]
        .parse()
        .map_err(|_| bad("FRAME is not a frame number"))?;
    let iterations: usize = match args.get(3) {
        Some(s) => s.parse().map_err(|_| bad("ITERATIONS is not a number"))?,
        None => 200,
    };
    let seq = Sequence::open(&seq_dir)?;
    if i == 0 || i >= seq.len() {
        return Err(bad(format!(
            "FRAME must be in 1..{} (frame 0 fixes the gauge)",
            seq.len()
        )));
    }
    let model = gsgtrack_splat::ply::read(run_dir.join("model.ply"))?;
    let per_frame = RunReport::read(&run_dir.join("run.json"))?.per_frame;
    if per_frame.len() < i {
        return Err(bad(format!(
            "the run tracked {} frames, fewer than FRAME",
            per_frame.len()
        )));
    }
    let truth = |k: usize| -> Result<SE3<f64>> {
        let name = &seq.frames[k];
        Ok(read_pose(
            &Path::new(&seq_dir).join(format!("annotated_poses/{name}.txt")),
        )?)
    };
    // obj_model_from_obj_truth, from frame 0.
    let align = per_frame[0].cam_from_obj.inverse() * truth(0)?;
    let gt = truth(i)? * align.inverse();
    let previous = per_frame[i - 1].cam_from_obj;
    let cfg = TrackerConfig::default();
    let frame = load_frame(&seq, i, seq.rgb(i)?, false, None)?;
    let view =
        View::of(&frame, cfg.crop.size, cfg.crop.margin).context("the frame's mask is empty")?;
    let mut r = CpuRenderer::new();
    println!(
        "frame {i}, {} Gaussians, {iterations} iterations (stopping rule off, constant velocity off)",
        model.len()
    );
    println!("rule             start  start error (deg)  -> error (deg)  error (mm)  loss -> loss");
    for (name, rule) in [
        ("covered_at_start", TrackingPhotometric::CoveredAtStart),
        ("covered", TrackingPhotometric::Covered),
        ("whole_crop", TrackingPhotometric::WholeCrop),
    ] {
        for (start_name, start) in [("truth", gt), ("previous", previous)] {
            let mut tc = cfg.tracking.clone();
            tc.constant_velocity = false;
            tc.photometric = rule;
            tc.stop_update_norm = 0.0;
            tc.iterations = 1;
            let first = track_pose(&mut r, &model, &view, &start, &tc, &cfg.occlusion)?.loss;
            tc.iterations = iterations;
            let out = track_pose(&mut r, &model, &view, &start, &tc, &cfg.occlusion)?;
            println!(
                "{name:16} {start_name:8} {:17.2}  -> {:13.2}  {:10.1}  {first:.5} -> {:.5}",
                start.rotation_distance(&gt).to_degrees(),
                out.pose.rotation_distance(&gt).to_degrees(),
                (out.pose.translation() - gt.translation()).norm() * 1000.0,
                out.loss
            );
        }
    }
    // The covered-at-start loss along the geodesic from the previous pose
    // to the truth, its pixels and targets fixed at the previous pose.
    let settings = RenderSettings::default();
    let at_start = r.render(&model, &view.camera(&previous)?, &settings)?;
    let (w, premul) = covered_pixels(
        &classify(&view, &cfg.occlusion),
        &at_start.alpha,
        &masked_target(&view),
        cfg.tracking.cover_alpha,
    );
    let step = (previous.inverse() * gt).log();
    print!("covered_at_start loss from the previous pose (0) to the truth (1):");
    for k in 0..=12 {
        let t = f64::from(k) / 10.0;
        let pose = previous * SE3::exp(&(step * t));
        let out = r.render(&model, &view.camera(&pose)?, &settings)?;
        let (l, _) = loss::l1_rgb(&out.rgb, &premul, Some(&w))?;
        print!(" {t:.1}: {l:.5}");
    }
    println!();
    Ok(())
}
