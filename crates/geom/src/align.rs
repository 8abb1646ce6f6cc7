//! Weighted Umeyama alignment of corresponding point sets (Umeyama 1991):
//! the similarity or rigid transformation `dst ~= s R src + t` minimising
//! `sum_i w_i |dst_i - (s R src_i + t)|^2`.
//!
//! With unit weights this is `skimage.transform`'s `_umeyama` (checked to
//! 1e-9 against it); APE alignment of trajectories, the structure graph's
//! edge scale and the Chamfer pruner use it.

use nalgebra::{Matrix3, Vector3};

use gsgtrack_lie::{SE3, SO3, Sim3};

use crate::GeomError;

/// Why an alignment cannot be computed.
fn check(
    src: &[Vector3<f64>],
    dst: &[Vector3<f64>],
    weights: Option<&[f64]>,
) -> Result<(), GeomError> {
    if src.len() != dst.len() || weights.is_some_and(|w| w.len() != src.len()) {
        return Err(GeomError::Alignment(format!(
            "point sets differ in size: {} source, {} target, {} weights",
            src.len(),
            dst.len(),
            weights.map_or(src.len(), <[f64]>::len)
        )));
    }
    if src.len() < 3 {
        return Err(GeomError::Alignment(format!(
            "need at least 3 correspondences, got {}",
            src.len()
        )));
    }
    let finite = src
        .iter()
        .chain(dst)
        .all(|p| p.iter().all(|v| v.is_finite()))
        && weights.is_none_or(|w| w.iter().all(|v| v.is_finite() && *v >= 0.0));
    if !finite {
        return Err(GeomError::Alignment(
            "non-finite point or negative weight".into(),
        ));
    }
    Ok(())
}

/// The weighted least-squares similarity (`with_scale`) or rigid
/// transformation mapping `src` onto `dst`; returned as a [`Sim3`] (scale 1
/// without `with_scale`).
pub fn umeyama(
    src: &[Vector3<f64>],
    dst: &[Vector3<f64>],
    weights: Option<&[f64]>,
    with_scale: bool,
) -> Result<Sim3<f64>, GeomError> {
    check(src, dst, weights)?;
    let w = |i: usize| weights.map_or(1.0, |w| w[i]);
    let total: f64 = (0..src.len()).map(w).sum();
    if total <= 0.0 {
        return Err(GeomError::Alignment("weights sum to zero".into()));
    }
    let mut mu_s = Vector3::zeros();
    let mut mu_d = Vector3::zeros();
    for i in 0..src.len() {
        mu_s += src[i] * w(i);
        mu_d += dst[i] * w(i);
    }
    mu_s /= total;
    mu_d /= total;
    let mut cov = Matrix3::zeros();
    let mut var_s = 0.0;
    for i in 0..src.len() {
        let (a, b) = (src[i] - mu_s, dst[i] - mu_d);
        cov += b * a.transpose() * w(i);
        var_s += a.norm_squared() * w(i);
    }
    cov /= total;
    var_s /= total;
    if var_s <= f64::EPSILON * (1.0 + mu_s.norm_squared()) {
        return Err(GeomError::Alignment(
            "source points coincide: no rotation is determined".into(),
        ));
    }
    let svd = cov.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(GeomError::Alignment("SVD did not converge".into()));
    };
    // Flip the smallest singular direction exactly when U V^T would be a
    // reflection. (Testing det(cov) < 0 instead, as some implementations
    // do, is equivalent for full rank but picks a random sign when the
    // points are coplanar, e.g. the three points of P3P.)
    let mut d = Vector3::new(1.0, 1.0, 1.0);
    if u.determinant() * v_t.determinant() < 0.0 {
        d[2] = -1.0;
    }
    let r = u * Matrix3::from_diagonal(&d) * v_t;
    let scale = if with_scale {
        svd.singular_values.dot(&d) / var_s
    } else {
        1.0
    };
    let t = mu_d - r * mu_s * scale;
    Sim3::new(SO3::from_matrix_unchecked(&r), t, scale)
        .map_err(|e| GeomError::Alignment(e.to_string()))
}

/// [`umeyama`] without scale, as an [`SE3`].
pub fn umeyama_se3(
    src: &[Vector3<f64>],
    dst: &[Vector3<f64>],
    weights: Option<&[f64]>,
) -> Result<SE3<f64>, GeomError> {
    let s = umeyama(src, dst, weights, false)?;
    Ok(SE3::from_parts(*s.rotation(), *s.translation()))
}
