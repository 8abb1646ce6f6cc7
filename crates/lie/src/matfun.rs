//! Matrix functions by scaling and squaring: `exp(X)` and
//! `phi(X) = (exp(X) - I) X^-1 = sum_k X^k / (k+1)!`.
//!
//! `phi(-ad xi)` is the right Jacobian of any matrix Lie group, which makes
//! these functions the generic fallback for groups without a closed-form
//! Jacobian (Sim(3)) and an independent reference for the closed forms in
//! the tests.

use nalgebra::SMatrix;

use crate::real::{Real, c};

/// `(exp(X), phi(X))` by scaling and squaring.
///
/// `X` is scaled by `2^-s` until its Frobenius norm is at most 1/2, both
/// series are summed to 20 terms (truncation below 1e-25 there), and the
/// doubling formulas `phi(2Y) = phi(Y) (exp(Y) + I) / 2`,
/// `exp(2Y) = exp(Y)^2` are applied `s` times.
pub fn exp_and_phi<T: Real, const N: usize>(
    x: &SMatrix<T, N, N>,
) -> (SMatrix<T, N, N>, SMatrix<T, N, N>) {
    let norm = x.norm();
    let mut squarings = 0u32;
    let mut scale = T::one();
    while norm * scale > c(0.5) && squarings < 64 {
        scale *= c(0.5);
        squarings += 1;
    }
    let y = x * scale;
    let id = SMatrix::<T, N, N>::identity();
    // Horner: phi(Y) = I + Y/2! + Y^2/3! + ... ; exp(Y) = I + Y phi(Y).
    let mut p = id;
    for k in (1..=20u32).rev() {
        p = id + y * p / c::<T>(f64::from(k + 1));
    }
    let mut e = id + y * p;
    for _ in 0..squarings {
        p = p * (e + id) * c::<T>(0.5);
        e = e * e;
    }
    (e, p)
}

/// `phi(X) = sum_k X^k / (k+1)!`; see [`exp_and_phi`].
pub fn phi<T: Real, const N: usize>(x: &SMatrix<T, N, N>) -> SMatrix<T, N, N> {
    exp_and_phi(x).1
}

/// Matrix exponential; see [`exp_and_phi`].
pub fn expm<T: Real, const N: usize>(x: &SMatrix<T, N, N>) -> SMatrix<T, N, N> {
    exp_and_phi(x).0
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix2;

    #[test]
    fn exp_of_rotation_generator_is_rotation() {
        // exp([[0,-t],[t,0]]) = [[cos,-sin],[sin,cos]];
        // phi = [[sin/t, -(1-cos)/t],[(1-cos)/t, sin/t]].
        for &t in &[0.0f64, 1e-9, 0.3, 2.0, 3.1, 10.0] {
            let x = Matrix2::new(0.0, -t, t, 0.0);
            let (e, p) = exp_and_phi(&x);
            let want_e = Matrix2::new(t.cos(), -t.sin(), t.sin(), t.cos());
            assert!((e - want_e).norm() < 1e-13 * (1.0 + t), "exp at {t}");
            let (s, omc) = if t == 0.0 {
                (1.0, 0.0)
            } else {
                (t.sin() / t, 2.0 * (t / 2.0).sin().powi(2) / t)
            };
            let want_p = Matrix2::new(s, -omc, omc, s);
            assert!((p - want_p).norm() < 1e-13 * (1.0 + t), "phi at {t}");
        }
    }

    #[test]
    fn phi_of_diagonal_matches_scalar() {
        let x = Matrix2::new(-3.0f64, 0.0, 0.0, 1e-7);
        let p = phi(&x);
        assert!((p[(0, 0)] - (1.0 - (-3.0f64).exp()) / 3.0).abs() < 1e-15);
        assert!((p[(1, 1)] - (1e-7f64).exp_m1() / 1e-7).abs() < 1e-15);
    }
}
