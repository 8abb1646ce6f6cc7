//! Conversions, serde, checked constructors and their error messages.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use std::f64::consts::PI;

use gsgtrack_lie::{Action, LieError, LieGroup, SE2, SE3, SO2, SO3, Sim3};
use nalgebra::{Matrix3, Matrix4, SVector, Vector3, Vector6};

fn sample_se3() -> SE3<f64> {
    SE3::exp(&Vector6::new(0.3, -1.2, 0.7, 0.4, -0.9, 1.7))
}

#[test]
fn quaternion_orders_are_explicit() {
    // 90 degrees about z: q = (cos 45, 0, 0, sin 45).
    let h = (0.5f64).sqrt();
    let r = SO3::from_quat_wxyz([h, 0.0, 0.0, h]).unwrap();
    assert!((r.act(&Vector3::x()) - Vector3::y()).norm() < 1e-15);
    let r2 = SO3::from_quat_xyzw([0.0, 0.0, h, h]).unwrap();
    assert!(r.geodesic_distance(&r2) < 1e-15);
    let q = r.to_quat_wxyz();
    assert!((q[0] - h).abs() < 1e-15 && (q[3] - h).abs() < 1e-15 && q[1] == 0.0 && q[2] == 0.0);
    let [x, y, z, w] = r.to_quat_xyzw();
    assert_eq!([w, x, y, z], r.to_quat_wxyz());
    // Canonical sign: w >= 0 even when built from -q.
    let neg = SO3::from_quat_wxyz([-h, 0.0, 0.0, -h]).unwrap();
    assert!(neg.to_quat_wxyz()[0] > 0.0);
    // Non-unit input is normalised.
    let big = SO3::from_quat_wxyz([2.0, 0.0, 0.0, 2.0]).unwrap();
    assert!(big.geodesic_distance(&r) < 1e-15);
}

#[test]
fn bad_quaternions_are_errors() {
    assert_eq!(
        SO3::<f64>::from_quat_wxyz([0.0; 4]).unwrap_err(),
        LieError::ZeroNorm { what: "quaternion" }
    );
    let e = SO3::from_quat_wxyz([f64::NAN, 0.0, 0.0, 1.0]).unwrap_err();
    assert!(e.to_string().contains("non-finite"), "{e}");
}

#[test]
fn matrix_round_trips() {
    let t = sample_se3();
    let back = SE3::from_matrix4(&t.to_matrix4()).unwrap();
    assert!((back.to_matrix4() - t.to_matrix4()).amax() < 1e-15);
    let s = Sim3::exp(&SVector::<f64, 7>::from_column_slice(&[
        0.1, 0.2, 0.3, 1.0, -0.5, 0.2, 0.7,
    ]));
    let sb = Sim3::from_matrix4(&s.to_matrix4()).unwrap();
    assert!((sb.to_matrix4() - s.to_matrix4()).amax() < 1e-14);
    assert!((sb.scale() - 0.7f64.exp()).abs() < 1e-14);
    let sg = Sim3::from_gtsam_matrix(&s.to_gtsam_matrix()).unwrap();
    assert!((sg.to_matrix4() - s.to_matrix4()).amax() < 1e-14);
    let e = SE2::new(1.0, -2.0, 2.5);
    let eb = SE2::from_matrix3(&e.to_matrix3()).unwrap();
    assert!((eb.to_matrix3() - e.to_matrix3()).amax() < 1e-15);
}

#[test]
fn non_rigid_matrices_are_rejected_with_a_reason() {
    let mut m = sample_se3().to_matrix4();
    m[(0, 0)] *= 1.01; // a scaled axis: not a rotation
    let e = SE3::from_matrix4(&m).unwrap_err();
    assert!(matches!(e, LieError::NotARotation { .. }), "{e}");
    assert!(e.to_string().contains("not a rotation"), "{e}");

    let mut m = sample_se3().to_matrix4();
    m[(3, 2)] = 0.5;
    let e = SE3::from_matrix4(&m).unwrap_err();
    assert!(e.to_string().contains("last row"), "{e}");

    let mut m = Matrix4::<f64>::identity();
    m[(1, 1)] = -1.0; // reflection
    let e = SE3::from_matrix4(&m).unwrap_err();
    assert!(e.to_string().contains("det R = -1"), "{e}");

    let mut m = Matrix4::<f64>::identity();
    m[(0, 3)] = f64::NAN;
    assert!(matches!(
        SE3::from_matrix4(&m),
        Err(LieError::NonFinite { .. })
    ));

    // Rounded to 7 digits, as a text file would hold it: accepted.
    let rounded = sample_se3().to_matrix4().map(|v| (v * 1e7).round() / 1e7);
    assert!(SE3::from_matrix4(&rounded).is_ok());

    let e = Sim3::new(SO3::identity(), Vector3::zeros(), -2.0).unwrap_err();
    assert_eq!(e, LieError::InvalidScale(-2.0));
    assert!(Sim3::new(SO3::identity(), Vector3::zeros(), f64::INFINITY).is_err());
    assert!(SO3::<f64>::from_matrix(&Matrix3::zeros()).is_err());
}

#[test]
fn serde_round_trips_and_validates() {
    let t = sample_se3();
    let json = serde_json::to_string(&t).unwrap();
    assert!(
        json.contains("quat_wxyz") && json.contains("translation"),
        "{json}"
    );
    let back: SE3<f64> = serde_json::from_str(&json).unwrap();
    assert!((back.to_matrix4() - t.to_matrix4()).amax() < 1e-15);

    let s = Sim3::exp(&SVector::<f64, 7>::from_column_slice(&[
        0.1, 0.2, 0.3, 1.0, -0.5, 0.2, 0.7,
    ]));
    let back: Sim3<f64> = serde_json::from_str(&serde_json::to_string(&s).unwrap()).unwrap();
    assert!((back.to_matrix4() - s.to_matrix4()).amax() < 1e-15);

    let e = SE2::new(1.0, 2.0, -0.5);
    let back: SE2<f64> = serde_json::from_str(&serde_json::to_string(&e).unwrap()).unwrap();
    assert!((back.to_matrix3() - e.to_matrix3()).amax() < 1e-15);
    let r = SO2::from_angle(0.25f32);
    let back: SO2<f32> = serde_json::from_str(&serde_json::to_string(&r).unwrap()).unwrap();
    assert!((back.angle() - 0.25).abs() < 1e-7);

    let err = serde_json::from_str::<SE3<f64>>(r#"{"quat_wxyz":[0,0,0,0],"translation":[0,0,0]}"#)
        .unwrap_err();
    assert!(err.to_string().contains("zero norm"), "{err}");
    let err = serde_json::from_str::<Sim3<f64>>(
        r#"{"quat_wxyz":[1,0,0,0],"translation":[0,0,0],"scale":0}"#,
    )
    .unwrap_err();
    assert!(err.to_string().contains("scale"), "{err}");
    let err = serde_json::from_str::<SE3<f64>>(
        r#"{"quat_wxyz":[1,0,0,0],"translation":[0,0,0],"extra":1}"#,
    )
    .unwrap_err();
    assert!(err.to_string().contains("unknown field"), "{err}");
}

#[test]
fn geodesic_distance_and_interpolation() {
    let a = SO3::<f64>::exp(&Vector3::new(0.2, -0.1, 0.4));
    let d = Vector3::new(0.0, 0.0, 3.0);
    let b = a * SO3::exp(&d);
    assert!((a.geodesic_distance(&b) - 3.0).abs() < 1e-12);
    assert!((b.geodesic_distance(&a) - 3.0).abs() < 1e-12);
    // Beyond pi the geodesic goes the short way round.
    let c = a * SO3::exp(&Vector3::new(0.0, 0.0, 4.0));
    assert!((a.geodesic_distance(&c) - (2.0 * PI - 4.0)).abs() < 1e-12);
    let t0 = sample_se3();
    let t1 = t0 * SE3::exp(&Vector6::new(0.4, 0.0, 0.0, 0.0, 0.0, 1.0));
    let mid = t0.interpolate(&t1, 0.5);
    assert!((t0.rotation_distance(&mid) - 0.5).abs() < 1e-12);
    assert!((t0.local(&mid) - Vector6::new(0.2, 0.0, 0.0, 0.0, 0.0, 0.5)).norm() < 1e-12);
}

#[test]
fn cast_between_precisions() {
    let t = sample_se3();
    let t32: SE3<f32> = t.cast();
    let back: SE3<f64> = t32.cast();
    assert!((back.to_matrix4() - t.to_matrix4()).amax() < 1e-6);
    let s = Sim3::exp(&SVector::<f64, 7>::from_column_slice(&[
        0.1, 0.2, 0.3, 1.0, -0.5, 0.2, 0.7,
    ]));
    assert!((s.cast::<f32>().scale() as f64 - s.scale()).abs() < 1e-6);
}

#[test]
fn operators_match_methods() {
    let a = sample_se3();
    let b = SE3::exp(&Vector6::new(-0.1, 0.2, 0.0, 0.3, 0.1, -0.2));
    assert_eq!((a * b).to_matrix4(), a.compose(&b).to_matrix4());
    let p = Vector3::new(1.0, 2.0, 3.0);
    assert_eq!(a * p, a.act(&p));
    // Sim3 composed with its inverse is the identity, scale included.
    let s = Sim3::exp(&SVector::<f64, 7>::from_column_slice(&[
        0.1, 0.2, 0.3, 1.0, -0.5, 0.2, 0.7,
    ]));
    let i = s * s.inverse();
    assert!((i.to_matrix4() - Matrix4::identity()).amax() < 1e-14);
    let e = SE2::new(1.0, 0.0, PI / 2.0);
    assert!(
        (e * nalgebra::Vector2::new(1.0, 0.0) - nalgebra::Vector2::new(1.0, 1.0)).norm() < 1e-15
    );
}

#[test]
fn serde_round_trips_are_bit_exact_for_either_quaternion_sign() {
    for q in [[-0.6, 0.48, 0.0, 0.64], [0.6, -0.48, 0.0, -0.64]] {
        let r = SO3::<f64>::from_quat_wxyz(q).unwrap();
        let t = SE3::from_parts(r, Vector3::new(0.1, -0.2, 0.3));
        let back: SE3<f64> = serde_json::from_str(&serde_json::to_string(&t).unwrap()).unwrap();
        assert_eq!(back, t);
        // The same rotation, its log unchanged to the last bit.
        assert_eq!(back.log(), t.log());
        let back: SO3<f64> = serde_json::from_str(&serde_json::to_string(&r).unwrap()).unwrap();
        assert_eq!(back, r);
        let s = Sim3::new(r, Vector3::new(1.0, 2.0, 3.0), 0.7).unwrap();
        let back: Sim3<f64> = serde_json::from_str(&serde_json::to_string(&s).unwrap()).unwrap();
        assert_eq!(back, s);
    }
    // A product of many rotations drifts off unit norm by more than
    // rounding; its state still reads back bit for bit.
    let q = nalgebra::Quaternion::new(0.6, 0.48, 0.0, 0.64) * (1.0 + 3e-12);
    let r = SO3::from_unit_quaternion(nalgebra::UnitQuaternion::new_unchecked(q));
    let back: SO3<f64> = serde_json::from_str(&serde_json::to_string(&r).unwrap()).unwrap();
    assert_eq!(back, r);
    // Far from unit (a hand-written file): normalised.
    let back: SO3<f64> = serde_json::from_str(r#"{"quat_wxyz":[2.0,0.0,0.0,0.0]}"#).unwrap();
    assert_eq!(back.to_quat_wxyz(), [1.0, 0.0, 0.0, 0.0]);
}
