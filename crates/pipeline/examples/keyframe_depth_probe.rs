//! Diagnostic: how far each keyframe's depth target (the structure graph's
//! optimised depth, which mapping's depth loss pulls the model towards)
//! and the model's own render lie from the true depth, in a normal
//! tracked run. At every keyframe, after it is mapped, prints over the
//! mask pixels with a true depth: the median of `target - true`, the
//! median of `render - true` (the model's alpha-normalised depth at the
//! keyframe's pose, alpha above 0.5), and the keyframe's distance error
//! along the true viewing ray through the object frame's origin (+ too
//! far). A target nearer than the render by more than the pose error
//! explains is a depth target that pulls the object towards the camera
//! (docs/RESULTS.md "The structure graph's scale").
//!
//! ```text
//! cargo run --release -p gsgtrack-pipeline --example keyframe_depth_probe -- \
//!     SEQ CONFIG.toml [FRAMES] [--set KEY=VALUE ...]
//! ```
//!
//! The sequence needs `annotated_poses/` and `depth/` (a synthetic one).

mod probe_args;

use gsgtrack_lie::{Action, LieGroup};
use gsgtrack_pipeline::prior::PriorChoice;
use gsgtrack_pipeline::sequence::load_frame;
use gsgtrack_splat::{CpuRenderer, RenderSettings, Renderer};
use gsgtrack_track::Tracker;
use nalgebra::Vector3;

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (seq, cfg, n) = probe_args::parse("keyframe_depth_probe")?;
    let prior = PriorChoice::Simulated.build(&seq, &cfg)?;
    let mut tracker = Tracker::new(cfg.clone(), prior, CpuRenderer::new())?;
    let mut r = CpuRenderer::new();
    let truth = |i: usize| -> Result<_, Box<dyn std::error::Error>> {
        seq.pose(i)?
            .ok_or_else(|| format!("frame {i} has no annotated pose").into())
    };
    // The tracker's object origin in the ground truth's object frame.
    let mut origin = None;
    println!("frame  target-true  render-true  distance error (mm, medians over the mask)");
    let (mut targets, mut renders) = (Vec::new(), Vec::new());
    for i in 0..n {
        let frame = load_frame(&seq, i, seq.rgb(i)?, i == 0, None)?;
        let result = tracker.step(&frame)?;
        let gt = truth(i)?;
        let o = *origin.get_or_insert_with(|| {
            gt.inverse()
                .act(&result.cam_from_obj.act(&Vector3::zeros()))
        });
        let Some(kf) = tracker
            .keyframes()
            .last()
            .filter(|k| k.view.frame == i && result.keyframe)
        else {
            continue;
        };
        let (view, pose, target) = (kf.view.clone(), kf.cam_from_obj, kf.depth.clone());
        let true_depth = seq
            .depth(i)?
            .ok_or_else(|| format!("frame {i} has no depth"))?;
        let true_depth = view
            .crop
            .resample_nearest(&true_depth, frame.width, frame.height, 0.0);
        let out = r.render(
            tracker.model(),
            &view.camera(&pose)?,
            &RenderSettings::default(),
        )?;
        let (mut dt, mut dr) = (Vec::new(), Vec::new());
        for (p, &t) in true_depth.iter().enumerate() {
            if !view.mask[p] || t <= 0.0 {
                continue;
            }
            if target[p] > 0.0 {
                dt.push(f64::from(target[p] - t));
            }
            if out.alpha[p] > 0.5 {
                dr.push(f64::from(out.depth[p] / out.alpha[p] - t));
            }
        }
        let at = gt.act(&o);
        let distance = pose.act(&Vector3::zeros()).dot(&at.normalize()) - at.norm();
        let (t, rd) = (median(dt), median(dr));
        println!(
            "{i:5}  {:+10.1}  {:+10.1}  {:+10.1}",
            t * 1e3,
            rd * 1e3,
            distance * 1e3
        );
        if t.is_finite() && rd.is_finite() {
            targets.push(t - distance);
            renders.push(rd - distance);
        }
    }
    println!(
        "keyframes {}: median (target - true) - distance error {:+.1} mm, (render - true) - distance error {:+.1} mm",
        targets.len(),
        median(targets) * 1e3,
        median(renders) * 1e3
    );
    Ok(())
}
