//! PnP: the minimal solver against known poses, robustness to 50%
//! outliers, determinism and input errors. (RANSAC against OpenCV's
//! results on the shared oracles is in the top-level `oracles` suite,
//! `tests/oracles/pnp.rs`.)

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use gsgtrack_geom::Pinhole;
use gsgtrack_geom::pnp::{PnpParams, p3p, pnp_ransac};
use gsgtrack_lie::rng::Rng;
use gsgtrack_lie::{Action, LieGroup, SE3};
use nalgebra::{Vector2, Vector3, Vector6};

/// Matches (object points, pixels, outlier flags), the true pose, the camera.
type Scene = (
    Vec<Vector3<f64>>,
    Vec<Vector2<f64>>,
    Vec<bool>,
    SE3<f64>,
    Pinhole,
);

fn scene(seed: u64, n: usize, outlier_fraction: f64, noise_px: f64) -> Scene {
    let mut rng = Rng::new(seed);
    let cam = Pinhole::new(600.0, 600.0, 320.0, 240.0);
    let truth = SE3::exp(&Vector6::new(0.03, -0.02, 0.5, 0.4, -1.1, 0.7));
    let (mut pts, mut pix, mut out) = (Vec::new(), Vec::new(), Vec::new());
    while pts.len() < n {
        // Points on a 10 cm box-ish object.
        let p = Vector3::new(
            rng.uniform() - 0.5,
            rng.uniform() - 0.5,
            rng.uniform() - 0.5,
        ) * 0.1;
        let Some(uv) = cam.project(&truth.act(&p)) else {
            continue;
        };
        let is_out = rng.uniform() < outlier_fraction;
        let uv = if is_out {
            Vector2::new(rng.uniform() * 640.0, rng.uniform() * 480.0)
        } else {
            uv + Vector2::new(rng.normal(), rng.normal()) * noise_px
        };
        pts.push(p);
        pix.push(uv);
        out.push(is_out);
    }
    (pts, pix, out, truth, cam)
}

#[test]
fn half_outliers_recovered_to_half_a_degree_and_one_percent() {
    for seed in 0..5 {
        let (pts, pix, out, truth, cam) = scene(seed, 400, 0.5, 1.0);
        let res = pnp_ransac(
            &pts,
            &pix,
            &cam,
            &PnpParams {
                seed,
                ..Default::default()
            },
        )
        .unwrap();
        let rot = res.cam_from_obj.rotation_distance(&truth).to_degrees();
        let trans = (res.cam_from_obj.translation() - truth.translation()).norm();
        assert!(
            rot < 0.5 && trans < 0.01 * 0.1,
            "seed {seed}: {rot:.3} deg, {:.2} mm",
            trans * 1e3
        );
        let true_inliers = out.iter().filter(|o| !**o).count();
        let found = res
            .inliers
            .iter()
            .zip(&out)
            .filter(|(i, o)| **i && !**o)
            .count();
        assert!(
            found as f64 >= 0.97 * true_inliers as f64,
            "seed {seed}: kept {found} of {true_inliers} inliers"
        );
    }
}

#[test]
fn p3p_finds_the_true_pose() {
    let mut rng = Rng::new(3);
    for case in 0..200 {
        let truth = SE3::exp(&Vector6::new(
            rng.normal() * 0.1,
            rng.normal() * 0.1,
            0.6 + rng.uniform(),
            rng.normal(),
            rng.normal(),
            rng.normal(),
        ));
        let p: [Vector3<f64>; 3] =
            std::array::from_fn(|_| Vector3::new(rng.normal(), rng.normal(), rng.normal()) * 0.1);
        let b: [Vector3<f64>; 3] = std::array::from_fn(|i| truth.act(&p[i]).normalize());
        if p.iter().any(|q| truth.act(q).z <= 0.05) {
            continue;
        }
        let sols = p3p(&b, &p);
        assert!(
            !sols.is_empty() && sols.len() <= 4,
            "case {case}: {} solutions",
            sols.len()
        );
        let best = sols
            .iter()
            .map(|s| s.rotation_distance(&truth) + (s.translation() - truth.translation()).norm())
            .fold(f64::INFINITY, f64::min);
        assert!(best < 1e-6, "case {case}: nearest solution {best:e} away");
    }
    // Collinear points: no solution rather than garbage.
    let p = [
        Vector3::new(0.0, 0.0, 1.0),
        Vector3::new(0.1, 0.0, 1.0),
        Vector3::new(0.2, 0.0, 1.0),
    ];
    let b = p.map(|q| q.normalize());
    assert!(p3p(&b, &p).is_empty());
}

#[test]
fn same_seed_same_result_and_clear_errors() {
    let (pts, pix, _, _, cam) = scene(9, 200, 0.3, 0.5);
    let a = pnp_ransac(&pts, &pix, &cam, &PnpParams::default()).unwrap();
    let b = pnp_ransac(&pts, &pix, &cam, &PnpParams::default()).unwrap();
    assert_eq!(a, b);
    let err = pnp_ransac(&pts[..10], &pix[..9], &cam, &PnpParams::default())
        .unwrap_err()
        .to_string();
    assert!(err.contains("10 points but 9 pixels"), "{err}");
    let err = pnp_ransac(&pts[..3], &pix[..3], &cam, &PnpParams::default())
        .unwrap_err()
        .to_string();
    assert!(err.contains("at least 4"), "{err}");
    let mut bad = pix.clone();
    bad[4].x = f64::NAN;
    let err = pnp_ransac(&pts, &bad, &cam, &PnpParams::default())
        .unwrap_err()
        .to_string();
    assert!(err.contains("NaN"), "{err}");
    let err = pnp_ransac(
        &pts,
        &pix,
        &cam,
        &PnpParams {
            confidence: 1.0,
            ..Default::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("invalid PnP parameters"), "{err}");
    // Pure noise: no consistent pose (an error, not a panic).
    let mut rng = Rng::new(1);
    let noise: Vec<Vector2<f64>> = (0..50)
        .map(|_| Vector2::new(rng.uniform() * 640.0, rng.uniform() * 480.0))
        .collect();
    if let Ok(r) = pnp_ransac(
        &pts[..50],
        &noise,
        &cam,
        &PnpParams {
            reprojection_threshold_px: 1.0,
            ..Default::default()
        },
    ) {
        assert!(r.num_inliers < 15, "{} inliers in noise", r.num_inliers);
    }
}
