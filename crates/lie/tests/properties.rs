//! Property tests: group axioms, exp/log round trips, adjoint identities
//! and every Jacobian against central finite differences, for all groups,
//! with rotation angles near 0 and near pi among the cases.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use std::f64::consts::PI;

use gsgtrack_lie::testing::{check_action, check_group, check_matrix_form};
use gsgtrack_lie::{LieGroup, SE2, SE3, SO2, SO3, Sim3};
use nalgebra::{SVector, Vector1, Vector2, Vector3, Vector6};
use proptest::prelude::*;

/// Rotation angles: uniform in [0, pi), within 1e-8 of 0, within 1e-8 of pi.
fn angle() -> impl Strategy<Value = f64> {
    prop_oneof![
        2 => 0.0..(PI - 1e-3),
        1 => 0.0..1e-8,
        1 => (PI - 1e-8)..(PI - 1e-12),
        1 => 1e-3..0.2,
    ]
}

/// A rotation vector with angle drawn from [`angle`].
fn rotation_vector() -> impl Strategy<Value = Vector3<f64>> {
    (angle(), -1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64).prop_map(|(a, x, y, z)| {
        let axis = Vector3::new(x, y, z);
        let n = axis.norm();
        if n < 1e-3 {
            Vector3::new(0.0, 0.0, a)
        } else {
            axis * (a / n)
        }
    })
}

fn vec3(scale: f64) -> impl Strategy<Value = Vector3<f64>> {
    (-scale..scale, -scale..scale, -scale..scale).prop_map(|(x, y, z)| Vector3::new(x, y, z))
}

fn se3_tangent() -> impl Strategy<Value = Vector6<f64>> {
    (vec3(2.0), rotation_vector()).prop_map(|(r, p)| Vector6::new(r.x, r.y, r.z, p.x, p.y, p.z))
}

fn sim3_tangent() -> impl Strategy<Value = SVector<f64, 7>> {
    (se3_tangent(), prop_oneof![-1.0..1.0f64, -1e-8..1e-8f64]).prop_map(|(x, s)| {
        let mut v = SVector::<f64, 7>::zeros();
        v.fixed_rows_mut::<6>(0).copy_from(&x);
        v[6] = s;
        v
    })
}

fn se2_tangent() -> impl Strategy<Value = Vector3<f64>> {
    (-2.0..2.0f64, -2.0..2.0f64, angle(), any::<bool>())
        .prop_map(|(x, y, a, neg)| Vector3::new(x, y, if neg { -a } else { a }))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn so3_properties(xi in rotation_vector(), g in rotation_vector(), p in vec3(3.0)) {
        let g = SO3::exp(&g);
        check_group(&g, &xi).map_err(TestCaseError::fail)?;
        check_matrix_form::<SO3<f64>, 3, 3>(&xi).map_err(TestCaseError::fail)?;
        check_action(&g, &p).map_err(TestCaseError::fail)?;
    }

    #[test]
    fn se3_properties(xi in se3_tangent(), g in se3_tangent(), p in vec3(3.0)) {
        let g = SE3::exp(&g);
        check_group(&g, &xi).map_err(TestCaseError::fail)?;
        check_matrix_form::<SE3<f64>, 6, 4>(&xi).map_err(TestCaseError::fail)?;
        check_action(&g, &p).map_err(TestCaseError::fail)?;
    }

    #[test]
    fn sim3_properties(xi in sim3_tangent(), g in sim3_tangent(), p in vec3(3.0)) {
        let g = Sim3::exp(&g);
        check_group(&g, &xi).map_err(TestCaseError::fail)?;
        check_matrix_form::<Sim3<f64>, 7, 4>(&xi).map_err(TestCaseError::fail)?;
        check_action(&g, &p).map_err(TestCaseError::fail)?;
    }

    #[test]
    fn se2_properties(xi in se2_tangent(), g in se2_tangent(), x in -3.0..3.0f64, y in -3.0..3.0f64) {
        let g = SE2::exp(&g);
        check_group(&g, &xi).map_err(TestCaseError::fail)?;
        check_matrix_form::<SE2<f64>, 3, 3>(&xi).map_err(TestCaseError::fail)?;
        check_action(&g, &Vector2::new(x, y)).map_err(TestCaseError::fail)?;
    }

    #[test]
    fn so2_properties(a in -3.1..3.1f64, b in -3.1..3.1f64, x in -3.0..3.0f64, y in -3.0..3.0f64) {
        let g = SO2::exp(&Vector1::new(b));
        check_group(&g, &Vector1::new(a)).map_err(TestCaseError::fail)?;
        check_matrix_form::<SO2<f64>, 1, 2>(&Vector1::new(a)).map_err(TestCaseError::fail)?;
        check_action(&g, &Vector2::new(x, y)).map_err(TestCaseError::fail)?;
    }

    /// f32 agrees with f64 to single precision.
    #[test]
    fn f32_matches_f64(xi in sim3_tangent()) {
        let g64 = Sim3::exp(&xi);
        let g32 = Sim3::<f32>::exp(&xi.map(|v| v as f32));
        let m = g32.to_matrix4().map(f64::from) - g64.to_matrix4();
        prop_assert!(m.amax() < 1e-5 * (1.0 + g64.to_matrix4().amax()), "{m}");
        let x6: Vector6<f64> = xi.fixed_rows::<6>(0).into();
        let j64 = SE3::right_jacobian(&x6);
        let j32 = SE3::<f32>::right_jacobian(&x6.map(|v| v as f32)).map(f64::from);
        prop_assert!((j32 - j64).amax() < 1e-5 * (1.0 + j64.amax()));
        let l32 = SE3::<f32>::exp(&x6.map(|v| v as f32)).log().map(f64::from);
        // Near pi the f32 log may land on the antipodal rotation vector.
        if x6.fixed_rows::<3>(3).norm() < PI - 1e-2 {
            prop_assert!((l32 - x6).amax() < 2e-4 * (1.0 + x6.amax()), "{l32} vs {x6}");
        }
    }
}

/// Elements at exactly the identity and at exactly pi are handled.
#[test]
fn exact_zero_and_pi() {
    let zero = Vector6::<f64>::zeros();
    check_group(&SE3::identity(), &zero).unwrap();
    let pi_x = Vector6::new(0.3, -0.2, 0.1, PI, 0.0, 0.0);
    let g = SE3::exp(&pi_x);
    assert!((g.rotation().angle() - PI).abs() < 1e-15);
    let back = g.log();
    // log at exactly pi returns angle pi about +-x.
    assert!((back.fixed_rows::<3>(3).norm() - PI).abs() < 1e-12);
    assert!((SE3::exp(&back).to_matrix4() - g.to_matrix4()).amax() < 1e-12);
    let mut s = SVector::<f64, 7>::zeros();
    check_group(&Sim3::identity(), &s).unwrap();
    s[6] = 0.5;
    check_group(&Sim3::exp(&s), &s).unwrap();
}
