//! No forgetting: the model keeps explaining the first view while 30 later
//! keyframes are mapped, because every keyframe's refinement also renders
//! keyframes drawn from the whole store (`mapping.random_keyframes`).

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

mod common;

use gsgtrack_splat::CpuRenderer;
use gsgtrack_track::{Tracker, TrackerConfig};

/// PSNR of the model on the first keyframe's visible mask, at its stored
/// pose (the gauge: it never moves).
fn first_view_psnr(tracker: &Tracker<CpuRenderer>) -> f64 {
    let k = &tracker.keyframes().as_slice()[0];
    let out = tracker
        .map()
        .render(&mut CpuRenderer::new(), &k.view, &k.cam_from_obj)
        .unwrap();
    gsgtrack_eval::metrics::psnr(&out.rgb, &k.view.rgb, 3, Some(&k.view.mask)).unwrap()
}

/// Tracks 31 frames, each a keyframe, and returns the first view's PSNR
/// after the first frame and after the last.
fn run(random_keyframes: usize) -> (f64, f64, usize) {
    let mut cfg = common::small_config();
    cfg.mapping.random_keyframes = random_keyframes;
    // Today's defaults otherwise (2026-12-22). Until then this test kept
    // older mapping settings (clone and split, means learning rate 3.2e-5,
    // depth weight 0.5) and the older tracking domain, because the
    // defaults of the day lost the first view here (25.0 -> 20.3 dB); the
    // defaults now keep it.
    cfg.keyframe.max_interval = 1;
    let (frames, prior) = common::mustard(31, 2, true, &cfg);
    let mut tracker = Tracker::new(cfg, Box::new(prior), CpuRenderer::new()).unwrap();
    tracker.step(&frames[0]).unwrap();
    let before = first_view_psnr(&tracker);
    for f in &frames[1..] {
        tracker.step(f).unwrap();
    }
    let after = first_view_psnr(&tracker);
    (before, after, tracker.keyframes().len())
}

#[test]
fn the_first_view_stays_within_1_db_after_30_keyframes() {
    let (before, after, keyframes) = run(TrackerConfig::default().mapping.random_keyframes);
    let (_, forgot, _) = run(0);
    eprintln!(
        "first view: {before:.2} dB after frame 0, {after:.2} dB after {keyframes} keyframes ({forgot:.2} dB without random past keyframes)"
    );
    assert_eq!(keyframes, 31);
    assert!(before > 15.0, "the first frame's model: {before:.2} dB");
    assert!(after > before - 1.0, "{before:.2} dB -> {after:.2} dB");
    // Measured 24.97 -> 24.12 dB (24.19 without the rotation averaging,
    // 22.93 with it at sigma 2 degrees, which trusted the edges more than
    // their measured noise), and 18.11 dB with only the newest keyframes
    // revisited: the test sees forgetting when there is some.
    assert!(
        forgot < before - 1.0,
        "without random past keyframes: {before:.2} dB -> {forgot:.2} dB"
    );
}
