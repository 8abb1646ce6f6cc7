//! `tracking.method = "given"`: every frame mapped at a known pose, the
//! model built in that pose's object frame (the mapping's upper bound).

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

mod common;

use gsgtrack_lie::{LieGroup, SE3, SO3};
use gsgtrack_splat::CpuRenderer;
use gsgtrack_track::tracking::TrackingMethod;
use gsgtrack_track::{Tracker, TrackerConfig};
use nalgebra::Vector3;

fn small() -> TrackerConfig {
    let mut cfg = TrackerConfig::default();
    cfg.crop.size = [48, 48];
    cfg.init.iterations = 40;
    cfg.tracking.iterations = 5;
    cfg.mapping.iterations = 20;
    cfg.keyframe.max_interval = 2;
    cfg
}

/// Silhouette IoU of the model rendered at `pose` in `frame`'s crop.
fn iou(tracker: &Tracker<CpuRenderer>, frame: &gsgtrack_track::Frame, pose: &SE3<f64>) -> f64 {
    let view = gsgtrack_track::View::of(frame, [48, 48], 0.15).unwrap();
    let out = tracker
        .map()
        .render(&mut CpuRenderer::new(), &view, pose)
        .unwrap();
    let (mut inter, mut union) = (0usize, 0usize);
    for (a, &m) in out.alpha.iter().zip(&view.mask) {
        let r = *a > 0.5;
        inter += usize::from(r && m);
        union += usize::from(r || m);
    }
    inter as f64 / union.max(1) as f64
}

#[test]
fn given_poses_are_kept_and_the_model_is_built_in_their_frame() {
    let mut cfg = small();
    cfg.tracking.method = TrackingMethod::Given;
    let (frames, prior, poses) = common::mustard_posed(7, 0, true, &cfg);
    let mut tracker = Tracker::new(cfg, Box::new(prior), CpuRenderer::new()).unwrap();
    // Under "given", a frame without its pose is refused.
    let err = tracker.step(&frames[0]).unwrap_err().to_string();
    assert!(err.contains("step_at"), "{err}");
    let mut keyframes = 0;
    for (f, p) in frames.iter().zip(&poses) {
        let r = tracker.step_at(f, *p).unwrap();
        // The result is the given pose, bit for bit.
        assert_eq!(r.cam_from_obj, *p, "frame {}", f.index);
        keyframes += usize::from(r.keyframe);
    }
    assert!(keyframes >= 3, "{keyframes} keyframes");
    // Every stored keyframe keeps its given pose (no refinement).
    for k in tracker.keyframes().as_slice() {
        assert_eq!(k.cam_from_obj, poses[k.view.frame]);
    }
    // The model lies in the given poses' object frame: it covers the last
    // frame's mask at that frame's pose, and much less turned by 40 deg.
    let last = frames.len() - 1;
    let at = iou(&tracker, &frames[last], &poses[last]);
    let turned = SE3::from_parts(
        SO3::exp(&Vector3::new(0.0, 40f64.to_radians(), 0.0)),
        Vector3::zeros(),
    );
    let off = iou(&tracker, &frames[last], &poses[last].compose(&turned));
    // (Measured 0.70 and 0.49; below 1 at the pose because the model also
    // holds what the hand hides, which the visible mask leaves out.)
    eprintln!("IoU {at:.3} at the given pose, {off:.3} turned");
    assert!(at > 0.6, "IoU at the given pose {at:.3}");
    assert!(off < at - 0.15, "IoU {at:.3} at the pose, {off:.3} turned");
}

#[test]
fn a_given_pose_needs_the_given_method() {
    let cfg = small();
    let (frames, prior, poses) = common::mustard_posed(1, 0, true, &cfg);
    let mut tracker = Tracker::new(cfg, Box::new(prior), CpuRenderer::new()).unwrap();
    let err = tracker
        .step_at(&frames[0], poses[0])
        .unwrap_err()
        .to_string();
    assert!(err.contains("tracking.method = \"given\""), "{err}");
    // The tracker is still usable.
    assert!(tracker.step(&frames[0]).is_ok());
}
