//! The scalar trait and the series-safe trigonometric coefficients shared by
//! the closed-form exponentials and Jacobians.
//!
//! Every coefficient below has a removable singularity at angle 0. Each is
//! evaluated in closed form away from 0 and by its Taylor series below
//! [`series_threshold`], where the closed form would lose digits to
//! cancellation. The threshold and the number of series terms are chosen so
//! that the truncation error and the cancellation error of the closed form
//! are both below a few ulps of the result in f64 (and in f32).

use nalgebra::RealField;

/// Scalar type of every group: `f32` or `f64` (any `nalgebra::RealField` that
/// is `Copy`).
pub trait Real: RealField + Copy {}

impl<T: RealField + Copy> Real for T {}

/// Converts an `f64` literal into `T`.
#[inline]
pub(crate) fn c<T: Real>(x: f64) -> T {
    nalgebra::convert(x)
}

/// Converts `T` into `f64` for error messages (NaN if it cannot).
#[inline]
pub(crate) fn to_f64<T: Real>(x: T) -> f64 {
    x.to_subset().unwrap_or(f64::NAN)
}

/// Converts between scalar types through f64 (exact for f32 <-> f64).
#[inline]
pub(crate) fn convert<T: Real, U: Real>(x: T) -> U {
    c(to_f64(x))
}

/// Angle below which the Taylor series of the coefficients is used.
///
/// In f64 this is 0.25: the six-term series (through theta^10) has
/// truncation error below 1e-16 relative there, and the closed forms lose at
/// most ~1e-11 relative to cancellation just above it (on terms that are
/// themselves scaled by theta^2 to theta^4). In f32 it is 1.0, for the same
/// balance at single precision.
#[inline]
pub(crate) fn series_threshold<T: Real>() -> T {
    if T::default_epsilon() < c(1e-10) {
        c(0.25)
    } else {
        c(1.0)
    }
}

/// `sum_k coeffs[k] * t2^k` by Horner's rule.
#[inline]
fn poly<T: Real>(t2: T, coeffs: &[f64]) -> T {
    coeffs
        .iter()
        .rev()
        .fold(T::zero(), |acc, &k| acc * t2 + c(k))
}

/// sin(theta) / theta. The closed form has no cancellation, so the series
/// is needed only near 0 (below eps^(1/4), where two terms are exact).
#[inline]
pub(crate) fn sinc<T: Real>(theta: T) -> T {
    if theta.abs() < T::default_epsilon().sqrt().sqrt() {
        T::one() - theta * theta / c(6.0)
    } else {
        theta.sin() / theta
    }
}

/// (1 - cos(theta)) / theta^2, evaluated as 2 sin^2(theta/2) / theta^2
/// (no cancellation at any angle).
#[inline]
pub(crate) fn one_minus_cos_over_t2<T: Real>(theta: T) -> T {
    let s = sinc(theta * c(0.5));
    c::<T>(0.5) * s * s
}

/// (theta - sin(theta)) / theta^3.
#[inline]
pub(crate) fn t_minus_sin_over_t3<T: Real>(theta: T) -> T {
    if theta.abs() < series_threshold() {
        poly(
            theta * theta,
            &[
                1.0 / 6.0,
                -1.0 / 120.0,
                1.0 / 5040.0,
                -1.0 / 362880.0,
                1.0 / 39916800.0,
                -1.0 / 6227020800.0,
            ],
        )
    } else {
        (theta - theta.sin()) / (theta * theta * theta)
    }
}

/// 1/theta^2 - (1 + cos(theta)) / (2 theta sin(theta)), the coefficient of
/// the inverse SO(3) Jacobians, written with cot(theta/2) so that it stays
/// accurate up to theta = pi.
#[inline]
pub(crate) fn inv_jacobian_coeff<T: Real>(theta: T) -> T {
    if theta.abs() < series_threshold() {
        poly(
            theta * theta,
            &[
                1.0 / 12.0,
                1.0 / 720.0,
                1.0 / 30240.0,
                1.0 / 1209600.0,
                1.0 / 47900160.0,
                691.0 / 1307674368000.0,
            ],
        )
    } else {
        let half = theta * c(0.5);
        T::one() / (theta * theta) - half.cos() / (half.sin() * c(2.0) * theta)
    }
}

/// (theta^2 + 2 cos(theta) - 2) / (2 theta^4), a coefficient of the SE(3)
/// Jacobian's Q block.
#[inline]
pub(crate) fn se3_q_coeff2<T: Real>(theta: T) -> T {
    if theta.abs() < series_threshold() {
        poly(
            theta * theta,
            &[
                1.0 / 24.0,
                -1.0 / 720.0,
                1.0 / 40320.0,
                -1.0 / 3628800.0,
                1.0 / 479001600.0,
                -1.0 / 87178291200.0,
            ],
        )
    } else {
        (c::<T>(0.5) - one_minus_cos_over_t2(theta)) / (theta * theta)
    }
}

/// (2 theta - 3 sin(theta) + theta cos(theta)) / (2 theta^5), a coefficient
/// of the SE(3) Jacobian's Q block.
#[inline]
pub(crate) fn se3_q_coeff3<T: Real>(theta: T) -> T {
    if theta.abs() < series_threshold() {
        poly(
            theta * theta,
            &[
                1.0 / 120.0,
                -1.0 / 2520.0,
                1.0 / 120960.0,
                -1.0 / 9979200.0,
                1.0 / 1245404160.0,
                -1.0 / 217945728000.0,
            ],
        )
    } else {
        let t5 = theta * theta * theta * theta * theta;
        (theta * c(2.0) - theta.sin() * c(3.0) + theta * theta.cos()) / (t5 * c(2.0))
    }
}

/// `integral_0^1 tau^k e^(sigma tau) d tau`: by its power series for
/// |sigma| < 2 (25 terms, truncation below 1e-18), and by the stable upward
/// recurrence `M_k = (e^sigma - k M_{k-1}) / sigma` otherwise.
pub(crate) fn moment<T: Real>(sigma: T, k: usize) -> T {
    if sigma.abs() < c(2.0) {
        // sum_n sigma^n / (n! (n + k + 1))
        let mut term = T::one(); // sigma^n / n!
        let mut sum = T::zero();
        for n in 0..25usize {
            sum += term / c((n + k + 1) as f64);
            term = term * sigma / c((n + 1) as f64);
        }
        sum
    } else {
        let es = sigma.exp();
        let mut m = (es - T::one()) / sigma;
        for j in 1..=k {
            m = (es - c::<T>(j as f64) * m) / sigma;
        }
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each coefficient against an independent evaluation: the plain closed
    /// form where it is accurate (theta >= 0.3), and just above the
    /// threshold (where the code uses the closed form) against the series
    /// reference below, so both branches are checked at the switch.
    #[test]
    fn coefficients_match_references_on_both_sides_of_the_threshold() {
        let thr: f64 = series_threshold();
        // Exact series through theta^12 (sympy), for theta <= 0.3.
        let series = |t: f64, k: [f64; 7]| k.iter().rev().fold(0.0, |a, &c| a * t * t + c);
        let b = [
            1.0 / 6.0,
            -1.0 / 120.0,
            1.0 / 5040.0,
            -1.0 / 362880.0,
            1.0 / 39916800.0,
            -1.0 / 6227020800.0,
            1.0 / 1307674368000.0,
        ];
        for &theta in &[1e-9, 1e-3, thr * 0.999_999, thr * 1.000_001, 0.29] {
            let got = t_minus_sin_over_t3(theta);
            let want = series(theta, b);
            assert!(
                (got - want).abs() < 1e-13 * want,
                "b({theta}): {got} vs {want}"
            );
        }
        for &theta in &[0.3, 1.0, 2.5, 3.1, std::f64::consts::PI] {
            let (s, co) = (f64::sin(theta), f64::cos(theta));
            let t2 = theta * theta;
            let reference = [
                (sinc(theta), s / theta),
                (one_minus_cos_over_t2(theta), (1.0 - co) / t2),
                (t_minus_sin_over_t3(theta), (theta - s) / (t2 * theta)),
                (se3_q_coeff2(theta), (t2 + 2.0 * co - 2.0) / (2.0 * t2 * t2)),
                (
                    se3_q_coeff3(theta),
                    (2.0 * theta - 3.0 * s + theta * co) / (2.0 * t2 * t2 * theta),
                ),
            ];
            for (i, (got, want)) in reference.iter().enumerate() {
                assert!(
                    (got - want).abs() < 1e-11 * want.abs(),
                    "coefficient {i} at theta={theta}: {got} vs {want}"
                );
            }
            if theta < 3.0 {
                let want = 1.0 / t2 - (1.0 + co) / (2.0 * theta * s);
                let got = inv_jacobian_coeff(theta);
                assert!(
                    (got - want).abs() < 1e-11 * want,
                    "c({theta}): {got} vs {want}"
                );
            }
        }
        // Continuity at the switch, for every coefficient.
        let (lo, hi) = (thr * (1.0 - 1e-12), thr * (1.0 + 1e-12));
        for f in [
            t_minus_sin_over_t3::<f64> as fn(f64) -> f64,
            inv_jacobian_coeff,
            se3_q_coeff2,
            se3_q_coeff3,
        ] {
            assert!(
                (f(lo) - f(hi)).abs() < 1e-11 * f(lo).abs(),
                "{} vs {}",
                f(lo),
                f(hi)
            );
        }
    }

    #[test]
    fn moments_match_quadrature() {
        for &sigma in &[-3.0f64, -1.9, -0.3, 0.0, 1e-9, 0.7, 1.99, 2.01, 4.0] {
            for k in 0..7 {
                // Composite Simpson with 2000 panels.
                let n = 2000;
                let h = 1.0 / n as f64;
                let f = |t: f64| t.powi(k as i32) * (sigma * t).exp();
                let mut s = f(0.0) + f(1.0);
                for i in 1..n {
                    s += f(i as f64 * h) * if i % 2 == 1 { 4.0 } else { 2.0 };
                }
                let quad = s * h / 3.0;
                let m = moment(sigma, k);
                assert!(
                    (m - quad).abs() < 1e-11 * quad.abs().max(1.0),
                    "M_{k}({sigma}) = {m}, quadrature {quad}"
                );
            }
        }
    }

    #[test]
    fn f32_coefficients_are_accurate() {
        for &theta in &[1e-4f32, 0.1, 0.49, 0.51, 1.0, 3.0] {
            let t = theta as f64;
            let want = (t - t.sin()) / (t * t * t);
            let got = t_minus_sin_over_t3(theta) as f64;
            assert!((got - want).abs() < 1e-5 * want, "{theta}: {got} vs {want}");
            let want = 1.0 / (t * t) - (1.0 + t.cos()) / (2.0 * t * t.sin());
            let got = inv_jacobian_coeff(theta) as f64;
            assert!((got - want).abs() < 1e-5 * want, "{theta}: {got} vs {want}");
        }
    }
}
