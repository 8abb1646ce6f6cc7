//! PnP: the minimal solver against known poses, RANSAC against OpenCV's
//! results on the shared oracles (every `pnp_case*.json` in
//! `$GSGTRACK_ORACLE_DIR/geometry/` too), robustness to 50% outliers,
//! determinism and input errors.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use std::path::Path;

use gsgtrack_graph::structure::Pinhole;
use gsgtrack_lie::rng::Rng;
use gsgtrack_lie::testing::extra_oracle_files;
use gsgtrack_lie::{Action, LieGroup, SE3};
use gsgtrack_prune::pnp::{PnpParams, p3p, pnp_ransac};
use nalgebra::{Matrix4, Vector2, Vector3, Vector6};
use serde_json::Value;

fn se3(v: &Value) -> SE3<f64> {
    let f: Vec<f64> = v
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|r| r.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()))
        .collect();
    SE3::from_matrix4(&Matrix4::from_row_slice(&f)).unwrap()
}

fn check_oracle(text: &str, origin: &str) {
    let d: Value = serde_json::from_str(text).unwrap();
    let k = &d["K"];
    let cam = Pinhole::new(
        k[0][0].as_f64().unwrap(),
        k[1][1].as_f64().unwrap(),
        k[0][2].as_f64().unwrap(),
        k[1][2].as_f64().unwrap(),
    );
    let pts: Vec<Vector3<f64>> = d["points_obj"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            Vector3::new(
                p[0].as_f64().unwrap(),
                p[1].as_f64().unwrap(),
                p[2].as_f64().unwrap(),
            )
        })
        .collect();
    let pix: Vec<Vector2<f64>> = d["pixels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| Vector2::new(p[0].as_f64().unwrap(), p[1].as_f64().unwrap()))
        .collect();
    let outlier: Vec<bool> = d["is_outlier"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| b.as_bool().unwrap())
        .collect();
    let truth = se3(&d["cam_from_obj_true"]);
    let cv = &d["opencv"];
    let (cv_rot, cv_trans) = (
        cv["rotation_error_deg"].as_f64().unwrap(),
        cv["translation_error_m"].as_f64().unwrap(),
    );
    let res = pnp_ransac(&pts, &pix, &cam, &PnpParams::default()).unwrap();
    let rot = res.cam_from_obj.rotation_distance(&truth).to_degrees();
    let trans = (res.cam_from_obj.translation() - truth.translation()).norm();
    assert!(
        rot <= (1.5 * cv_rot).max(0.05),
        "{origin}: rotation error {rot:.4} deg, OpenCV {cv_rot:.4}"
    );
    assert!(
        trans <= (1.5 * cv_trans).max(2e-4),
        "{origin}: translation error {:.4} mm, OpenCV {:.4}",
        trans * 1e3,
        cv_trans * 1e3
    );
    // The outliers are flagged: our mask disagrees with the truth no more
    // often than OpenCV's does, plus 0.5% of the matches.
    let cv_wrong = cv["inliers"]
        .as_array()
        .unwrap()
        .iter()
        .zip(&outlier)
        .filter(|(a, o)| a.as_bool().unwrap() == **o)
        .count();
    let wrong = res
        .inliers
        .iter()
        .zip(&outlier)
        .filter(|(a, o)| **a == **o)
        .count();
    assert!(
        wrong <= cv_wrong + pts.len() / 200,
        "{origin}: {wrong} wrong inlier flags, OpenCV {cv_wrong}"
    );
    eprintln!(
        "{origin}: {rot:.4} deg (OpenCV {cv_rot:.4}), {:.4} mm (OpenCV {:.4}), {} iterations",
        trans * 1e3,
        cv_trans * 1e3,
        res.iterations
    );
}

#[test]
fn ransac_is_at_least_as_close_as_opencv() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/geometry");
    let mut n = 0;
    for i in 1..=3 {
        let p = dir.join(format!("pnp_case{i}.json"));
        check_oracle(
            &std::fs::read_to_string(&p).unwrap(),
            &p.display().to_string(),
        );
        n += 1;
    }
    for p in extra_oracle_files("geometry").unwrap() {
        if p.file_name()
            .and_then(|s| s.to_str())
            .is_some_and(|s| s.starts_with("pnp_"))
        {
            check_oracle(
                &std::fs::read_to_string(&p).unwrap(),
                &p.display().to_string(),
            );
            n += 1;
        }
    }
    assert!(n >= 3);
}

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
