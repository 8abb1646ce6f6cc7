//! Diagnostic: how far the model's rendered depth (the alpha-normalised
//! expected depth `sum_i w_i z_i / alpha` that keyframe nodes, edge
//! placement and seeding read) lies from the true depth, on a model built
//! from the true poses (`tracking.method = "given"`), so that neither pose
//! nor prior error is in it. Every `STEP`-th frame (default 6), before it is
//! mapped, the model is rendered at the frame's true pose and compared with
//! the sequence's `depth/` on the mask pixels the model covers (alpha above
//! 0.5): the median ratio rendered / true, the median and 90th percentile of
//! |ratio - 1|, and the same for the opaque pixels only (alpha above 0.95).
//!
//! ```text
//! cargo run --release -p gsgtrack-pipeline --example depth_probe -- \
//!     SEQ CONFIG.toml [FRAMES] [--set KEY=VALUE ...]
//! ```

mod probe_args;

use gsgtrack_pipeline::prior::PriorChoice;
use gsgtrack_pipeline::sequence::load_frame;
use gsgtrack_splat::{CpuRenderer, RenderSettings, Renderer};
use gsgtrack_track::tracking::TrackingMethod;
use gsgtrack_track::{Tracker, View};

fn quantile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (seq, mut cfg, n) = probe_args::parse("depth_probe")?;
    let step: usize = std::env::var("STEP")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(6);
    cfg.tracking.method = TrackingMethod::Given;
    let prior = PriorChoice::Simulated.build(&seq, &cfg)?;
    let mut tracker = Tracker::new(cfg.clone(), prior, CpuRenderer::new())?;
    let mut r = CpuRenderer::new();
    let mut all = Vec::new();
    for i in 0..n {
        let frame = load_frame(&seq, i, seq.rgb(i)?, i == 0, None)?;
        let truth = seq
            .pose(i)?
            .ok_or_else(|| format!("frame {i} has no annotated pose"))?;
        if i > 0 && i % step == 0 {
            let view = View::of(&frame, cfg.crop.size, cfg.crop.margin)
                .ok_or_else(|| format!("frame {i}: empty mask"))?;
            let gt = seq
                .depth(i)?
                .ok_or_else(|| format!("frame {i} has no depth"))?;
            let gt = view
                .crop
                .resample_nearest(&gt, frame.width, frame.height, 0.0);
            let out = r.render(
                tracker.model(),
                &view.camera(&truth)?,
                &RenderSettings::default(),
            )?;
            let (mut dev, mut ratio, mut opaque) = (Vec::new(), Vec::new(), Vec::new());
            for (p, &truth_depth) in gt.iter().enumerate() {
                if view.mask[p] && truth_depth > 0.0 && out.alpha[p] > 0.5 {
                    let q = f64::from(out.depth[p] / out.alpha[p]) / f64::from(truth_depth);
                    ratio.push(q);
                    dev.push((q - 1.0).abs());
                    if out.alpha[p] > 0.95 {
                        opaque.push((q - 1.0).abs());
                    }
                }
            }
            let covered = ratio.len();
            println!(
                "frame {i:3}: {covered} covered pixels, ratio median {:.4}, |ratio - 1| median {:.4} p90 {:.4}; opaque {} median {:.4}",
                quantile(&mut ratio, 0.5),
                quantile(&mut dev, 0.5),
                quantile(&mut dev, 0.9),
                opaque.len(),
                quantile(&mut opaque, 0.5),
            );
            all.extend(ratio);
        }
        tracker.step_at(&frame, truth)?;
    }
    println!(
        "all: ratio median {:.4}, p10 {:.4}, p90 {:.4} ({} gaussians)",
        quantile(&mut all, 0.5),
        quantile(&mut all, 0.1),
        quantile(&mut all, 0.9),
        tracker.model().len()
    );
    Ok(())
}
