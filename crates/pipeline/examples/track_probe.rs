//! Diagnostic: how well pose tracking (step 5) converges against a model
//! built from the true poses, apart from everything else the tracker does.
//! Builds the model with `tracking.method = "given"` and, at every third
//! frame before it is mapped, tracks it (constant velocity off) from three
//! starts: its true pose turned by `TURN` degrees (default 5) about a
//! varying axis, the previous frame's true pose, and the true pose itself
//! (how far tracking pulls a right pose towards the views the model was
//! built from). Prints the rotation errors before and after, the signed
//! change of the object's distance along the viewing ray (+ away from the
//! camera) from the previous pose and from the truth, and the means.
//!
//! ```text
//! cargo run --release -p gsgtrack-pipeline --example track_probe -- \
//!     SEQ CONFIG.toml [FRAMES] [--set KEY=VALUE ...]
//! ```
//!
//! The sequence needs `annotated_poses/` and the simulated prior's ground
//! truth (`depth/`); README "Where it departs" quotes its figures.

mod probe_args;

use gsgtrack_lie::{SE3, SO3};
use gsgtrack_pipeline::prior::PriorChoice;
use gsgtrack_pipeline::sequence::load_frame;
use gsgtrack_splat::CpuRenderer;
use gsgtrack_track::tracking::{TrackingMethod, track_pose};
use gsgtrack_track::{Tracker, View};
use nalgebra::Vector3;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (seq, mut cfg, n) = probe_args::parse("track_probe")?;
    let mut track_cfg = cfg.tracking.clone();
    track_cfg.constant_velocity = false;
    cfg.tracking.method = TrackingMethod::Given;
    let prior = PriorChoice::Simulated.build(&seq, &cfg)?;
    let mut tracker = Tracker::new(cfg.clone(), prior, CpuRenderer::new())?;
    let turn_deg: f64 = std::env::var("TURN")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(5.0);
    let (mut sum_turn, mut sum_prev, mut sum_prev0, mut count) = (0.0, 0.0, 0.0, 0usize);
    let (mut sum_dz_prev, mut sum_dz_truth) = (0.0, 0.0);
    let mut prev: Option<SE3<f64>> = None;
    for i in 0..n {
        let frame = load_frame(&seq, i, seq.rgb(i)?, i == 0, None)?;
        let truth = seq
            .pose(i)?
            .ok_or_else(|| format!("frame {i} has no annotated pose"))?;
        if i > 0 && i % 3 == 1 {
            let view = View::of(&frame, cfg.crop.size, cfg.crop.margin)
                .ok_or_else(|| format!("frame {i}: empty mask"))?;
            let axis = Vector3::new((i as f64).sin(), (1.7 * i as f64).cos(), 0.5).normalize();
            let start = SE3::from_parts(
                SO3::exp(&(axis * turn_deg.to_radians())) * *truth.rotation(),
                *truth.translation(),
            );
            let mut r = CpuRenderer::new();
            let a = track_pose(
                &mut r,
                tracker.model(),
                &view,
                &start,
                &track_cfg,
                &cfg.occlusion,
            )?;
            let e_turn = a.pose.rotation_distance(&truth).to_degrees();
            let p = prev.unwrap_or(truth);
            let b = track_pose(
                &mut r,
                tracker.model(),
                &view,
                &p,
                &track_cfg,
                &cfg.occlusion,
            )?;
            let e_prev0 = p.rotation_distance(&truth).to_degrees();
            let e_prev = b.pose.rotation_distance(&truth).to_degrees();
            let dt = (b.pose.translation() - truth.translation()).norm() * 1000.0;
            let c = track_pose(
                &mut r,
                tracker.model(),
                &view,
                &truth,
                &track_cfg,
                &cfg.occlusion,
            )?;
            let e_truth = c.pose.rotation_distance(&truth).to_degrees();
            // Signed distance change along the viewing ray (mm, + away).
            let along = |q: &SE3<f64>| (q.translation().norm() - truth.translation().norm()) * 1e3;
            let (dz_prev, dz_truth) = (along(&b.pose), along(&c.pose));
            sum_dz_prev += dz_prev;
            sum_dz_truth += dz_truth;
            let towards = c.pose.rotation_distance(&p).to_degrees();
            println!(
                "frame {i:3}: turned {turn_deg:.1} -> {e_turn:5.2} deg (iou {:.2}); previous {e_prev0:5.2} -> {e_prev:5.2} deg, {dt:5.1} mm (iou {:.2}, {} it); truth -> {e_truth:5.2} deg ({towards:5.2} from previous); along the ray: from previous {dz_prev:+5.1} mm, from truth {dz_truth:+5.1} mm",
                a.iou, b.iou, b.iterations
            );
            sum_turn += e_turn;
            sum_prev += e_prev;
            sum_prev0 += e_prev0;
            count += 1;
        }
        tracker.step_at(&frame, truth)?;
        prev = Some(truth);
    }
    let c = count.max(1) as f64;
    println!(
        "mean: turned {turn_deg:.1} -> {:.2} deg; previous {:.2} -> {:.2} deg; along the ray from previous {:+.2} mm, from truth {:+.2} mm ({count} frames, {} gaussians)",
        sum_turn / c,
        sum_prev0 / c,
        sum_prev / c,
        sum_dz_prev / c,
        sum_dz_truth / c,
        tracker.model().len()
    );
    Ok(())
}
