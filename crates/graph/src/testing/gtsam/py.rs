//! Python expressions of values, noise models and robust losses, for
//! writing the GTSAM twin of a factor. Numbers are written in their
//! shortest round-trip form, so GTSAM sees exactly this crate's doubles.

use super::*;

/// One number as Python reads it back exactly.
pub fn num(x: f64) -> String {
    if x.is_finite() {
        format!("{x:?}")
    } else if x.is_nan() {
        "float('nan')".into()
    } else if x > 0.0 {
        "float('inf')".into()
    } else {
        "float('-inf')".into()
    }
}

/// A list `[a, b, ...]`.
pub fn list(xs: impl IntoIterator<Item = f64>) -> String {
    let items: Vec<String> = xs.into_iter().map(num).collect();
    format!("[{}]", items.join(", "))
}

/// A dense matrix as a numpy array.
pub fn matrix(m: &DMatrix<f64>) -> String {
    let rows: Vec<String> = (0..m.nrows())
        .map(|r| list((0..m.ncols()).map(|c| m[(r, c)])))
        .collect();
    format!("np.array([{}])", rows.join(", "))
}

/// A vector as a numpy array (GTSAM's `Point3` / `Vector`).
pub fn vector(v: &[f64]) -> String {
    format!("np.array({})", list(v.iter().copied()))
}

/// A 3D point.
pub fn point3(p: &Vector3<f64>) -> String {
    vector(p.as_slice())
}

/// `gtsam.Pose2(x, y, theta)`.
pub fn pose2(x: &SE2<f64>) -> String {
    let t = x.translation();
    format!(
        "gtsam.Pose2({}, {}, {})",
        num(t.x),
        num(t.y),
        num(x.angle())
    )
}

/// `gtsam.Rot3(R)`.
pub fn rot3(r: &SO3<f64>) -> String {
    let m = r.matrix();
    format!(
        "gtsam.Rot3({})",
        matrix(&DMatrix::from_fn(3, 3, |i, j| m[(i, j)]))
    )
}

/// `gtsam.Pose3(T)` from the 4x4 matrix.
pub fn pose3(x: &SE3<f64>) -> String {
    let m = x.to_matrix4();
    format!(
        "gtsam.Pose3({})",
        matrix(&DMatrix::from_fn(4, 4, |i, j| m[(i, j)]))
    )
}

/// `gtsam.Similarity3(Rot3, t, s)` (GTSAM acts as `s (R p + t)`; see
/// [`Sim3::to_gtsam_matrix`]).
pub fn sim3(x: &Sim3<f64>) -> String {
    let m = x.to_gtsam_matrix();
    let r = DMatrix::from_fn(3, 3, |i, j| m[(i, j)]);
    format!(
        "gtsam.Similarity3(gtsam.Rot3({}), {}, {})",
        matrix(&r),
        vector(&[m[(0, 3)], m[(1, 3)], m[(2, 3)]]),
        num(1.0 / m[(3, 3)])
    )
}

/// GTSAM's noise model for `noise` on a residual of order `residual`,
/// wrapped in `noiseModel.Robust` when it has a robust loss. A full
/// covariance goes as its (permuted) information matrix: GTSAM then
/// takes its own Cholesky factor, so the whitened rows may differ from
/// this crate's by an orthogonal factor ([`compare_factor`] compares
/// the normal equations there). A robust loss without
/// [`RobustLoss::gtsam_estimator`](crate::robust::RobustLoss::gtsam_estimator)
/// is an error.
pub fn noise(noise: &Noise, residual: Tangent) -> Result<String, String> {
    let dim = noise.model.dim();
    let p = residual.permutation(dim);
    let base = match &noise.model {
        NoiseModel::Unit { dim } => format!("gtsam.noiseModel.Unit.Create({dim})"),
        NoiseModel::Isotropic { dim, inv_sigma } => format!(
            "gtsam.noiseModel.Isotropic.Precision({dim}, {})",
            num(inv_sigma * inv_sigma)
        ),
        NoiseModel::Diagonal { inv_sigmas } => format!(
            "gtsam.noiseModel.Diagonal.Precisions({})",
            vector(
                &p.iter()
                    .map(|&i| inv_sigmas[i] * inv_sigmas[i])
                    .collect::<Vec<_>>()
            )
        ),
        NoiseModel::Gaussian(_) => {
            let info = noise.model.information();
            let g = DMatrix::from_fn(dim, dim, |i, j| info[(p[i], p[j])]);
            format!("gtsam.noiseModel.Gaussian.Information({})", matrix(&g))
        }
    };
    match &noise.robust {
        None => Ok(base),
        Some(loss) => {
            let est = loss
                .gtsam_estimator()
                .ok_or_else(|| format!("the robust loss {loss:?} has no GTSAM equivalent"))?;
            Ok(format!("gtsam.noiseModel.Robust.Create({est}, {base})"))
        }
    }
}
