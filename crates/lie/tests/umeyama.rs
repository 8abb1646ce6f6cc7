//! Umeyama alignment against scikit-image's `_umeyama` (to 1e-9), with and
//! without scale; every `umeyama_case*.json` in
//! `$GSGTRACK_ORACLE_DIR/geometry/` too.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use gsgtrack_lie::align::{umeyama, umeyama_se3};
use gsgtrack_lie::testing::extra_oracle_files;
use gsgtrack_lie::{Action, LieGroup, SE3, Sim3};
use nalgebra::{Matrix4, Vector3, Vector6};
use serde_json::Value;

fn points(v: &Value) -> Vec<Vector3<f64>> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|p| {
            Vector3::new(
                p[0].as_f64().unwrap(),
                p[1].as_f64().unwrap(),
                p[2].as_f64().unwrap(),
            )
        })
        .collect()
}

fn mat4(v: &Value) -> Matrix4<f64> {
    let f: Vec<f64> = v
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|r| r.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()))
        .collect();
    Matrix4::from_row_slice(&f)
}

fn check(text: &str, origin: &str) {
    let d: Value = serde_json::from_str(text).unwrap();
    let (src, dst) = (points(&d["src"]), points(&d["dst"]));
    let s = umeyama(&src, &dst, None, true).unwrap();
    let e = (s.to_matrix4() - mat4(&d["expected_sim3"])).amax();
    assert!(e < 1e-9, "{origin}: Sim3 differs by {e:e}");
    let r = umeyama_se3(&src, &dst, None).unwrap();
    let e = (r.to_matrix4() - mat4(&d["expected_se3"])).amax();
    assert!(e < 1e-9, "{origin}: SE3 differs by {e:e}");
}

#[test]
fn matches_scikit_image() {
    for (n, t) in [
        (
            "umeyama_case1",
            include_str!("fixtures/geometry/umeyama_case1.json"),
        ),
        (
            "umeyama_case2",
            include_str!("fixtures/geometry/umeyama_case2.json"),
        ),
        (
            "umeyama_case3",
            include_str!("fixtures/geometry/umeyama_case3.json"),
        ),
    ] {
        check(t, n);
    }
    for f in extra_oracle_files("geometry").unwrap_or_else(|e| panic!("{e}")) {
        if f.file_name()
            .is_some_and(|n| n.to_string_lossy().starts_with("umeyama"))
        {
            check(
                &std::fs::read_to_string(&f).unwrap(),
                &f.display().to_string(),
            );
        }
    }
}

#[test]
fn weights_exact_recovery_and_errors() {
    let truth = Sim3::from_se3(
        &SE3::exp(&Vector6::new(0.3, -0.2, 0.5, 0.4, -1.0, 0.7)),
        2.5,
    )
    .unwrap();
    let src: Vec<Vector3<f64>> = (0..20)
        .map(|i| Vector3::new((i as f64).sin(), (i as f64 * 0.7).cos(), i as f64 * 0.05))
        .collect();
    let mut dst: Vec<Vector3<f64>> = src.iter().map(|p| truth.act(p)).collect();
    let s = umeyama(&src, &dst, None, true).unwrap();
    assert!((s.to_matrix4() - truth.to_matrix4()).amax() < 1e-12);
    // An outlier with zero weight does not move the estimate.
    dst[3] += Vector3::new(5.0, 0.0, 0.0);
    let mut w = vec![1.0; 20];
    w[3] = 0.0;
    let s = umeyama(&src, &dst, Some(&w), true).unwrap();
    assert!((s.to_matrix4() - truth.to_matrix4()).amax() < 1e-12);
    assert!(umeyama(&src[..2], &dst[..2], None, true).is_err());
    assert!(
        umeyama(&src, &dst[..5], None, true)
            .unwrap_err()
            .to_string()
            .contains("differ in size")
    );
    let same = vec![Vector3::new(1.0, 1.0, 1.0); 5];
    assert!(
        umeyama(&same, &same, None, true)
            .unwrap_err()
            .to_string()
            .contains("coincide")
    );
}

/// Three points (always coplanar, so the covariance has rank 2): the
/// rotation is still exact, never a reflection, whatever sign rounding
/// gives the covariance's vanishing determinant.
#[test]
fn rank_deficient_covariance_gives_a_rotation() {
    let mut rng = gsgtrack_lie::rng::Rng::new(5);
    for case in 0..500 {
        let xi = Vector6::from_fn(|_, _| rng.normal());
        let t = SE3::exp(&xi);
        let src: Vec<Vector3<f64>> = (0..3)
            .map(|_| Vector3::from_fn(|_, _| rng.normal()))
            .collect();
        let dst: Vec<Vector3<f64>> = src.iter().map(|p| t.act(p)).collect();
        let est = umeyama_se3(&src, &dst, None).unwrap();
        assert!(
            est.rotation().to_matrix().determinant() > 0.0,
            "case {case}: a reflection"
        );
        let err = est.rotation_distance(&t) + (est.translation() - t.translation()).norm();
        assert!(err < 1e-6, "case {case}: off by {err:e}"); // nearly collinear draws lose digits
    }
}
