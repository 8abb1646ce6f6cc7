//! Checks one reference case in the format of `fixtures/lie_gtsam.json`
//! (GTSAM's tangent order, converted explicitly).

use gsgtrack_lie::gtsam::{se3_matrix_from_gtsam, se3_tangent_from_gtsam, sim3_tangent_from_gtsam};
use gsgtrack_lie::testing::expect_close;
use gsgtrack_lie::{Action, LieGroup, SE2, SE3, SO3, Sim3};
use nalgebra::{Matrix3, Matrix4, Matrix6, SMatrix, SVector, Vector3, Vector6};
use serde_json::Value;

/// Tolerance of the oracle comparison (f64).
pub const TOL: f64 = 1e-9;

fn numbers(v: &Value, key: &str) -> Result<Vec<f64>, String> {
    let arr = v.get(key).ok_or_else(|| format!("missing key {key}"))?;
    let flat: Vec<&Value> = match arr {
        Value::Array(rows) if rows.first().is_some_and(Value::is_array) => rows
            .iter()
            .flat_map(|r| r.as_array().into_iter().flatten())
            .collect(),
        Value::Array(items) => items.iter().collect(),
        other => vec![other],
    };
    flat.iter()
        .map(|x| {
            x.as_f64()
                .ok_or_else(|| format!("{key}: not a number: {x}"))
        })
        .collect()
}

fn vector<const N: usize>(v: &Value, key: &str) -> Result<SVector<f64, N>, String> {
    let n = numbers(v, key)?;
    if n.len() != N {
        return Err(format!("{key}: expected {N} numbers, got {}", n.len()));
    }
    Ok(SVector::from_column_slice(&n))
}

fn matrix<const N: usize>(v: &Value, key: &str) -> Result<SMatrix<f64, N, N>, String> {
    let n = numbers(v, key)?;
    if n.len() != N * N {
        return Err(format!("{key}: expected {N}x{N}, got {} numbers", n.len()));
    }
    Ok(SMatrix::from_row_slice(&n))
}

/// Checks every quantity of one case; keys beyond the fixture's
/// (`pose2_*`, from the live script) are checked when present.
pub fn check_case(case: &Value) -> Result<(), String> {
    let w: Vector3<f64> = vector(case, "w")?;
    let v: Vector3<f64> = vector(case, "v")?;
    let lambda = numbers(case, "lambda")?[0];
    let p: Vector3<f64> = vector(case, "point")?;

    // Rot3.
    let r = SO3::exp(&w);
    expect_close(
        "rot3_exp",
        &r.matrix(),
        &matrix::<3>(case, "rot3_exp")?,
        TOL,
    )?;
    let r_g = SO3::from_matrix(&matrix::<3>(case, "rot3_exp")?).map_err(|e| e.to_string())?;
    expect_close("rot3_log", &r_g.log(), &vector(case, "rot3_log")?, TOL)?;
    expect_close(
        "rot3_exp_derivative (right Jacobian)",
        &SO3::right_jacobian(&w),
        &matrix::<3>(case, "rot3_exp_derivative")?,
        TOL,
    )?;
    expect_close(
        "rot3_log_derivative (inverse right Jacobian)",
        &SO3::right_jacobian_inverse(&w),
        &matrix::<3>(case, "rot3_log_derivative")?,
        TOL,
    )?;

    // Pose3: GTSAM's xi = (w, v) is our (rho, phi) = (v, w).
    let xi_g: Vector6<f64> = vector(case, "xi_wv")?;
    let xi = se3_tangent_from_gtsam(&xi_g);
    expect_close(
        "xi_wv vs (v, w)",
        &xi,
        &Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z),
        0.0,
    )?;
    let t = SE3::exp(&xi);
    let t_mat: Matrix4<f64> = matrix::<4>(case, "pose3_exp")?;
    expect_close("pose3_exp", &t.to_matrix4(), &t_mat, TOL)?;
    let t_g = SE3::from_matrix4(&t_mat).map_err(|e| e.to_string())?;
    expect_close(
        "pose3_log",
        &t_g.log(),
        &se3_tangent_from_gtsam(&vector(case, "pose3_log")?),
        TOL,
    )?;
    expect_close(
        "pose3_exp_derivative (right Jacobian)",
        &SE3::right_jacobian(&xi),
        &se3_matrix_from_gtsam(&matrix::<6>(case, "pose3_exp_derivative")?),
        TOL,
    )?;
    let jri: Matrix6<f64> = SE3::right_jacobian_inverse(&t_g.log());
    expect_close(
        "pose3_log_derivative (inverse right Jacobian at log T)",
        &jri,
        &se3_matrix_from_gtsam(&matrix::<6>(case, "pose3_log_derivative")?),
        TOL,
    )?;
    expect_close(
        "pose3_adjoint",
        &t.adjoint(),
        &se3_matrix_from_gtsam(&matrix::<6>(case, "pose3_adjoint")?),
        TOL,
    )?;
    expect_close(
        "pose3_inverse",
        &t.inverse().to_matrix4(),
        &matrix::<4>(case, "pose3_inverse")?,
        TOL,
    )?;
    let t2 = SE3::exp(&se3_tangent_from_gtsam(&vector(case, "xi2_wv")?));
    expect_close(
        "pose3_compose_T_T2",
        &(t * t2).to_matrix4(),
        &matrix::<4>(case, "pose3_compose_T_T2")?,
        TOL,
    )?;
    expect_close(
        "pose3_between_T_T2",
        &t.between(&t2).to_matrix4(),
        &matrix::<4>(case, "pose3_between_T_T2")?,
        TOL,
    )?;
    expect_close(
        "pose3_transform_from",
        &t.act(&p),
        &vector(case, "pose3_transform_from")?,
        TOL,
    )?;
    expect_close(
        "pose3_transform_to",
        &t.inverse().act(&p),
        &vector(case, "pose3_transform_to")?,
        TOL,
    )?;

    // Similarity3: (w, v, lambda) is our (rho, phi, sigma) = (v, w, lambda).
    let mut xs_g = SVector::<f64, 7>::zeros();
    xs_g.fixed_rows_mut::<6>(0).copy_from(&xi_g);
    xs_g[6] = lambda;
    let xs = sim3_tangent_from_gtsam(&xs_g);
    let s = Sim3::exp(&xs);
    let s_mat: Matrix4<f64> = matrix::<4>(case, "sim3_exp")?;
    expect_close("sim3_exp (GTSAM layout)", &s.to_gtsam_matrix(), &s_mat, TOL)?;
    let s_g = Sim3::from_gtsam_matrix(&s_mat).map_err(|e| e.to_string())?;
    let mut log_g: SVector<f64, 7> = vector(case, "sim3_log")?;
    log_g = sim3_tangent_from_gtsam(&log_g);
    expect_close("sim3_log", &s_g.log(), &log_g, TOL)?;
    expect_close(
        "sim3_transform_from",
        &s.act(&p),
        &vector(case, "sim3_transform_from")?,
        TOL,
    )?;

    // Pose2 (live script only): GTSAM's (x, y, theta) is ours too.
    if case.get("pose2_xi").is_some() {
        let x2: Vector3<f64> = vector(case, "pose2_xi")?;
        let e2 = SE2::exp(&x2);
        let m2: Matrix3<f64> = matrix::<3>(case, "pose2_exp")?;
        expect_close("pose2_exp", &e2.to_matrix3(), &m2, TOL)?;
        let g2 = SE2::from_matrix3(&m2).map_err(|e| e.to_string())?;
        expect_close("pose2_log", &g2.log(), &vector(case, "pose2_log")?, TOL)?;
        expect_close(
            "pose2_adjoint",
            &e2.adjoint(),
            &matrix::<3>(case, "pose2_adjoint")?,
            TOL,
        )?;
        // GTSAM 4.3's Pose2 ExpmapDerivative / LogmapDerivative are
        // approximations at small angles (a zeroth-order form below
        // |theta| ~ 1e-5 that drops the theta/2 terms, and a truncated
        // series above it: 1.7e-6 off at theta = 2.4e-4, where ours agrees
        // with a 40-digit mpmath evaluation to 1e-16). They are compared
        // where GTSAM is exact; ours are checked at every angle by finite
        // differences in properties.rs.
        if x2.z.abs() >= 1e-2 {
            expect_close(
                "pose2_exp_derivative (right Jacobian)",
                &SE2::right_jacobian(&x2),
                &matrix::<3>(case, "pose2_exp_derivative")?,
                TOL,
            )?;
            expect_close(
                "pose2_log_derivative (inverse right Jacobian)",
                &SE2::right_jacobian_inverse(&g2.log()),
                &matrix::<3>(case, "pose2_log_derivative")?,
                TOL,
            )?;
        }
    }
    Ok(())
}

/// Checks every case of a file's JSON text; the error names the case.
pub fn check_file(text: &str, origin: &str) -> Result<usize, String> {
    let doc: Value = serde_json::from_str(text).map_err(|e| format!("{origin}: {e}"))?;
    let cases = doc
        .get("cases")
        .and_then(Value::as_array)
        .ok_or_else(|| format!("{origin}: no \"cases\" array"))?;
    if cases.is_empty() {
        return Err(format!("{origin}: \"cases\" is empty"));
    }
    let mut failures = Vec::new();
    for (i, case) in cases.iter().enumerate() {
        if let Err(e) = check_case(case) {
            failures.push(format!("{origin} case {i}: {e}"));
        }
    }
    if failures.is_empty() {
        Ok(cases.len())
    } else {
        Err(failures.join("\n"))
    }
}
