//! Explicit conversions between GTSAM's tangent order and ours.
//!
//! GTSAM orders tangent vectors rotation first: `Pose3` `(omega, v)`,
//! `Similarity3` `(omega, v, lambda)`. This crate orders them translation
//! first: `(rho, phi)` and `(rho, phi, sigma)`, with `rho = v`,
//! `phi = omega`, `sigma = lambda` (the exponentials agree: GTSAM's
//! `Pose3::Expmap(omega, v) == SE3::exp(v, omega)`). Matrices acting on
//! tangent vectors (adjoints, Jacobians, information matrices) convert by
//! the same block permutation on both sides. `Pose2` uses `(x, y, theta)`
//! in both, so it needs none.
//!
//! GTSAM's `Similarity3::matrix()` is `[[R, t_g], [0, 1/s]]` (acting as
//! `s (R p + t_g)`); see [`Sim3::to_gtsam_matrix`](crate::Sim3::to_gtsam_matrix).

use nalgebra::{SMatrix, SVector};

use crate::real::Real;

/// Index permutation taking our 6-vector order to GTSAM's:
/// `gtsam[i] = ours[SE3_TO_GTSAM[i]]`.
const SE3_TO_GTSAM: [usize; 6] = [3, 4, 5, 0, 1, 2];
/// `gtsam[i] = ours[SIM3_TO_GTSAM[i]]`.
const SIM3_TO_GTSAM: [usize; 7] = [3, 4, 5, 0, 1, 2, 6];

fn permute_vec<T: Real, const N: usize>(
    v: &SVector<T, N>,
    p: &[usize; N],
    forward: bool,
) -> SVector<T, N> {
    let mut out = SVector::<T, N>::zeros();
    for i in 0..N {
        if forward {
            out[i] = v[p[i]];
        } else {
            out[p[i]] = v[i];
        }
    }
    out
}

fn permute_mat<T: Real, const N: usize>(
    m: &SMatrix<T, N, N>,
    p: &[usize; N],
    forward: bool,
) -> SMatrix<T, N, N> {
    let mut out = SMatrix::<T, N, N>::zeros();
    for i in 0..N {
        for j in 0..N {
            if forward {
                out[(i, j)] = m[(p[i], p[j])];
            } else {
                out[(p[i], p[j])] = m[(i, j)];
            }
        }
    }
    out
}

/// `(omega, v)` -> `(rho, phi)`.
pub fn se3_tangent_from_gtsam<T: Real>(xi_wv: &SVector<T, 6>) -> SVector<T, 6> {
    permute_vec(xi_wv, &SE3_TO_GTSAM, false)
}

/// `(rho, phi)` -> `(omega, v)`.
pub fn se3_tangent_to_gtsam<T: Real>(xi: &SVector<T, 6>) -> SVector<T, 6> {
    permute_vec(xi, &SE3_TO_GTSAM, true)
}

/// A 6x6 matrix on GTSAM `Pose3` tangents (adjoint, Jacobian, information)
/// re-expressed on ours: `P M P^T`.
pub fn se3_matrix_from_gtsam<T: Real>(m: &SMatrix<T, 6, 6>) -> SMatrix<T, 6, 6> {
    permute_mat(m, &SE3_TO_GTSAM, false)
}

/// Inverse of [`se3_matrix_from_gtsam`].
pub fn se3_matrix_to_gtsam<T: Real>(m: &SMatrix<T, 6, 6>) -> SMatrix<T, 6, 6> {
    permute_mat(m, &SE3_TO_GTSAM, true)
}

/// `(omega, v, lambda)` -> `(rho, phi, sigma)`.
pub fn sim3_tangent_from_gtsam<T: Real>(xi: &SVector<T, 7>) -> SVector<T, 7> {
    permute_vec(xi, &SIM3_TO_GTSAM, false)
}

/// `(rho, phi, sigma)` -> `(omega, v, lambda)`.
pub fn sim3_tangent_to_gtsam<T: Real>(xi: &SVector<T, 7>) -> SVector<T, 7> {
    permute_vec(xi, &SIM3_TO_GTSAM, true)
}

/// A 7x7 matrix on GTSAM `Similarity3` tangents re-expressed on ours.
pub fn sim3_matrix_from_gtsam<T: Real>(m: &SMatrix<T, 7, 7>) -> SMatrix<T, 7, 7> {
    permute_mat(m, &SIM3_TO_GTSAM, false)
}

/// Inverse of [`sim3_matrix_from_gtsam`].
pub fn sim3_matrix_to_gtsam<T: Real>(m: &SMatrix<T, 7, 7>) -> SMatrix<T, 7, 7> {
    permute_mat(m, &SIM3_TO_GTSAM, true)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix6, Vector6};

    #[test]
    fn tangent_conversions_are_inverse_and_swap_blocks() {
        let ours = Vector6::new(1.0, 2.0, 3.0, 4.0, 5.0, 6.0);
        let g = se3_tangent_to_gtsam(&ours);
        assert_eq!(g, Vector6::new(4.0, 5.0, 6.0, 1.0, 2.0, 3.0));
        assert_eq!(se3_tangent_from_gtsam(&g), ours);
        let s = SVector::<f64, 7>::from_fn(|i, _| i as f64);
        let gs = sim3_tangent_to_gtsam(&s);
        assert_eq!(gs.as_slice(), &[3.0, 4.0, 5.0, 0.0, 1.0, 2.0, 6.0]);
        assert_eq!(sim3_tangent_from_gtsam(&gs), s);
    }

    #[test]
    fn matrix_conversion_commutes_with_vector_conversion() {
        let m = Matrix6::from_fn(|i, j| (i * 7 + j * 3) as f64 + 0.5 * (i == j) as u8 as f64);
        let v = Vector6::new(0.1, -0.2, 0.3, 0.7, -1.1, 2.0);
        // (P M P^T)(P v) = P (M v)
        let lhs = se3_matrix_to_gtsam(&m) * se3_tangent_to_gtsam(&v);
        let rhs = se3_tangent_to_gtsam(&(m * v));
        assert!((lhs - rhs).norm() < 1e-12);
        assert_eq!(se3_matrix_from_gtsam(&se3_matrix_to_gtsam(&m)), m);
        let m7 = SMatrix::<f64, 7, 7>::from_fn(|i, j| (i * 5 + j) as f64);
        assert_eq!(sim3_matrix_from_gtsam(&sim3_matrix_to_gtsam(&m7)), m7);
    }
}
