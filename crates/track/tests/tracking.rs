//! Step 5 on its own: pose tracking against a frozen model that explains
//! the frame exactly (or half of it), from a start turned away from the
//! truth.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use gsgtrack_lie::{Action, LieGroup, SE3, SO3};
use gsgtrack_splat::{Camera, CpuRenderer, GaussianModel, Intrinsics, RenderSettings, Renderer};
use gsgtrack_structure::Pinhole;
use gsgtrack_track::occlusion::OcclusionConfig;
use gsgtrack_track::tracking::{TrackingConfig, TrackingPhotometric, track_pose};
use gsgtrack_track::{Frame, View};
use nalgebra::Vector3;

/// A textured ellipsoid shell of Gaussians (object frame, centred at 0).
fn model() -> GaussianModel {
    let mut m = GaussianModel::new(0).unwrap();
    let n = 1500;
    for i in 0..n {
        let z = 1.0 - 2.0 * (i as f32 + 0.5) / n as f32;
        let s = (1.0 - z * z).sqrt();
        let phi = i as f32 * 2.399_963;
        let d = [s * phi.cos(), s * phi.sin(), z];
        let stripe = ((6.0 * d[0]).sin() * (5.0 * d[1] + 2.0 * d[2]).cos() > 0.0) as u8 as f32;
        m.push(
            [0.06 * d[0], 0.04 * d[1], 0.03 * d[2]],
            [1.0, 0.0, 0.0, 0.0],
            [0.006; 3],
            0.95,
            [
                0.2 + 0.6 * stripe,
                0.3 + 0.4 * d[2].abs(),
                0.7 - 0.5 * stripe,
            ],
        );
    }
    m
}

/// The frame of `model` seen at `truth` (96 x 96, f = 200).
fn frame(model: &GaussianModel, truth: &SE3<f64>) -> Frame {
    let (w, h) = (96, 96);
    let k = Intrinsics {
        fx: 200.0,
        fy: 200.0,
        cx: 48.0,
        cy: 48.0,
    };
    let out = CpuRenderer::new()
        .render(
            model,
            &Camera::new(k, w, h, truth.cast()).unwrap(),
            &RenderSettings::default(),
        )
        .unwrap();
    Frame {
        index: 1,
        width: w,
        height: h,
        rgb: out.rgb,
        mask: out.alpha.iter().map(|&a| a > 0.5).collect(),
        occluder: None,
        intrinsics: Pinhole::new(200.0, 200.0, 48.0, 48.0),
        depth: None,
    }
}

/// Tracks `view` against `model` from `start` with `cfg` (constant
/// velocity off) and returns the rotation error (degrees) and translation
/// error (metres) against `truth`.
fn track_with(
    model: &GaussianModel,
    view: &View,
    start: &SE3<f64>,
    truth: &SE3<f64>,
    cfg: TrackingConfig,
) -> (f64, f64) {
    let cfg = TrackingConfig {
        constant_velocity: false,
        ..cfg
    };
    let out = track_pose(
        &mut CpuRenderer::new(),
        model,
        view,
        start,
        &cfg,
        &OcclusionConfig::default(),
    )
    .unwrap();
    (
        out.pose.rotation_distance(truth).to_degrees(),
        (out.pose.translation() - truth.translation()).norm(),
    )
}

/// [`track_with`] for 100 iterations of the given photometric rule.
fn track(
    model: &GaussianModel,
    view: &View,
    start: &SE3<f64>,
    truth: &SE3<f64>,
    photometric: TrackingPhotometric,
) -> (f64, f64) {
    let cfg = TrackingConfig {
        photometric,
        iterations: 100,
        ..TrackingConfig::default()
    };
    track_with(model, view, start, truth, cfg)
}

#[test]
fn tracking_from_a_turned_start_recovers_the_rotation() {
    let m = model();
    let truth = SE3::from_parts(
        SO3::exp(&Vector3::new(0.3, -0.5, 0.2)),
        Vector3::new(0.005, -0.004, 0.35),
    );
    let view = View::of(&frame(&m, &truth), [64, 64], 0.15).unwrap();
    let turn = SO3::exp(&Vector3::new(0.05, 0.08, -0.03)); // 5.6 degrees
    let start = SE3::from_parts(turn * *truth.rotation(), *truth.translation());
    let start_err = start.rotation_distance(&truth).to_degrees();
    let (fixed_rot, fixed_t) = track(
        &m,
        &view,
        &start,
        &truth,
        TrackingPhotometric::CoveredAtStart,
    );
    let (moving_rot, moving_t) = track(&m, &view, &start, &truth, TrackingPhotometric::Covered);
    eprintln!(
        "start {start_err:.2} deg; covered_at_start {fixed_rot:.2} deg {:.1} mm; covered {moving_rot:.2} deg {:.1} mm",
        fixed_t * 1000.0,
        moving_t * 1000.0
    );
    assert!(
        fixed_rot < 0.5 * start_err,
        "{fixed_rot:.2} of {start_err:.2} deg left"
    );
    assert!(fixed_t < 0.005, "{:.1} mm", fixed_t * 1000.0);

    // A model that has seen only half of the object (the frame shows all
    // of it): the uncovered half must not pull the pose.
    let mut half = m.clone();
    let keep: Vec<bool> = half.means.iter().map(|p| p[0] > -0.01).collect();
    half.retain(&keep);
    let (h_fixed, h_moving) = (
        track(
            &half,
            &view,
            &start,
            &truth,
            TrackingPhotometric::CoveredAtStart,
        )
        .0,
        track(&half, &view, &start, &truth, TrackingPhotometric::Covered).0,
    );
    eprintln!("half model: covered_at_start {h_fixed:.2} deg, covered {h_moving:.2} deg");
    assert!(
        h_fixed < 0.5 * start_err,
        "half model: {h_fixed:.2} deg left"
    );
    // Measured 0.21 against 1.96 degrees: re-choosing the pixels at every
    // iteration lets the pose slide to where it covers less.
    assert!(
        h_fixed < 0.5 * h_moving,
        "{h_fixed:.2} vs {h_moving:.2} deg"
    );
}

/// The translation error (metres) of tracking from the truth against
/// `model` with a strong silhouette term (weight 5, so that its pull
/// shows against the photometric term's).
fn track_silhouette(model: &GaussianModel, view: &View, truth: &SE3<f64>, cap_px: f32) -> f64 {
    let cfg = TrackingConfig {
        iterations: 60,
        silhouette: true,
        silhouette_weight: 5.0,
        silhouette_truncate_px: cap_px,
        ..TrackingConfig::default()
    };
    track_with(model, view, truth, truth, cfg).1
}

#[test]
fn a_truncated_silhouette_term_is_not_pulled_by_a_far_floater() {
    let m = model();
    let truth = SE3::from_parts(
        SO3::exp(&Vector3::new(0.3, -0.5, 0.2)),
        Vector3::new(0.005, -0.004, 0.35),
    );
    let view = View::of(&frame(&m, &truth), [64, 64], 0.15).unwrap();
    // A floater: a small blob of opaque Gaussians on the crop pixel
    // farthest from the mask, at the object's depth.
    let maps =
        gsgtrack_splat::loss::SilhouetteMaps::new(&view.mask, view.width(), view.height()).unwrap();
    let (far, &dist) = maps
        .outside
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .unwrap();
    assert!(dist > 6.0, "the farthest crop pixel is only {dist} px out");
    let centre = truth
        .inverse()
        .act(&view.intrinsics.unproject_pixel(far, view.width(), 0.35));
    let mut floater = m.clone();
    for k in 0..8 {
        let o = 0.002 * (k as f64 - 3.5);
        floater.push(
            [
                (centre.x + o) as f32,
                (centre.y - o) as f32,
                centre.z as f32,
            ],
            [1.0, 0.0, 0.0, 0.0],
            [0.003; 3],
            0.9,
            [0.8, 0.8, 0.2],
        );
    }
    // Without the floater the tracked pose is not the truth either (the
    // frame is a render on black, masked and premultiplied once more, so
    // its edges are darker than the model's): the floater's effect is the
    // difference.
    let clean = track_silhouette(&m, &view, &truth, 0.0);
    let pulled = track_silhouette(&floater, &view, &truth, 0.0);
    let capped_clean = track_silhouette(&m, &view, &truth, 3.0);
    let capped = track_silhouette(&floater, &view, &truth, 3.0);
    eprintln!(
        "floater {dist:.1} px out: untruncated {:.2} mm, {:.2} mm without the floater; \
         capped at 3 px {:.2} mm, {:.2} mm without",
        pulled * 1e3,
        clean * 1e3,
        capped * 1e3,
        capped_clean * 1e3
    );
    // Measured: 6.12 against 4.21 mm untruncated, 3.58 against 4.21 capped
    // (the capped floater still moves the pose a little: its alpha grows
    // with the pose's nearness).
    let (pull, capped_pull) = ((pulled - clean).abs(), (capped - capped_clean).abs());
    assert!(
        pull > 1e-3,
        "the floater did not pull: {:.2} mm",
        pull * 1e3
    );
    assert!(
        capped_pull < 0.5 * pull,
        "capped {:.2} mm against {:.2} mm",
        capped_pull * 1e3,
        pull * 1e3
    );
}
