//! Umeyama alignment: exact recovery, zero weights, input errors and
//! rank-deficient covariances. (The comparison with scikit-image's
//! `_umeyama` on the shared oracles is in the top-level `oracles` suite,
//! `tests/oracles/umeyama.rs`.)

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use gsgtrack_geom::align::{umeyama, umeyama_se3};
use gsgtrack_lie::{Action, LieGroup, SE3, Sim3};
use nalgebra::{Vector3, Vector6};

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
