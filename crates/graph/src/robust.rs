//! Robust losses (M-estimators), applied as GTSAM's `noiseModel::Robust`.
//!
//! With `e = |R r|` the whitened residual norm, a robust factor's error is
//! `rho(e)` instead of `e^2 / 2`, and it is linearised by scaling its
//! whitened Jacobian and residual by `sqrt(w(e))` (iteratively reweighted
//! least squares), with the weight `w(e) = rho'(e) / e`.

use std::fmt::Debug;

/// An M-estimator: its loss `rho(e)` and weight `w(e) = rho'(e) / e`.
pub trait RobustLoss: Debug + Send + Sync {
    /// Loss of a whitened residual norm `e >= 0`.
    fn loss(&self, e: f64) -> f64;
    /// IRLS weight at `e >= 0`.
    fn weight(&self, e: f64) -> f64;

    /// The same M-estimator as a Python expression building GTSAM's
    /// (`gtsam.noiseModel.mEstimator.Huber.Create(1.5)`), for the
    /// cross-checks of [`crate::testing::gtsam`]; `None` when GTSAM has no
    /// equivalent.
    fn gtsam_estimator(&self) -> Option<String> {
        None
    }
}

/// Huber: quadratic up to `k`, linear beyond.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Huber(pub f64);

impl RobustLoss for Huber {
    fn gtsam_estimator(&self) -> Option<String> {
        Some(format!(
            "gtsam.noiseModel.mEstimator.Huber.Create({:?})",
            self.0
        ))
    }
    fn loss(&self, e: f64) -> f64 {
        let k = self.0;
        if e <= k {
            0.5 * e * e
        } else {
            k * e - 0.5 * k * k
        }
    }
    fn weight(&self, e: f64) -> f64 {
        if e <= self.0 { 1.0 } else { self.0 / e }
    }
}

/// Cauchy: `k^2 / 2 log(1 + e^2 / k^2)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cauchy(pub f64);

impl RobustLoss for Cauchy {
    fn gtsam_estimator(&self) -> Option<String> {
        Some(format!(
            "gtsam.noiseModel.mEstimator.Cauchy.Create({:?})",
            self.0
        ))
    }
    fn loss(&self, e: f64) -> f64 {
        let k2 = self.0 * self.0;
        0.5 * k2 * (e * e / k2).ln_1p()
    }
    fn weight(&self, e: f64) -> f64 {
        let k2 = self.0 * self.0;
        k2 / (k2 + e * e)
    }
}

/// Tukey's biweight: bounded loss `k^2 / 6` beyond `k`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tukey(pub f64);

impl RobustLoss for Tukey {
    fn gtsam_estimator(&self) -> Option<String> {
        Some(format!(
            "gtsam.noiseModel.mEstimator.Tukey.Create({:?})",
            self.0
        ))
    }
    fn loss(&self, e: f64) -> f64 {
        let k = self.0;
        let k2_6 = k * k / 6.0;
        if e <= k {
            let t = 1.0 - (e / k) * (e / k);
            k2_6 * (1.0 - t * t * t)
        } else {
            k2_6
        }
    }
    fn weight(&self, e: f64) -> f64 {
        if e <= self.0 {
            let t = 1.0 - (e / self.0) * (e / self.0);
            t * t
        } else {
            0.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// w(e) = rho'(e) / e by central differences, and rho ~ e^2/2 near 0.
    #[test]
    fn weights_are_the_loss_derivative_over_e() {
        let losses: [&dyn RobustLoss; 3] = [&Huber(1.345), &Cauchy(0.8), &Tukey(4.685)];
        for l in losses {
            for &e in &[0.01, 0.5, 1.0, 1.3, 2.0, 4.0, 7.0] {
                let h = 1e-6;
                let d = (l.loss(e + h) - l.loss(e - h)) / (2.0 * h);
                assert!((d / e - l.weight(e)).abs() < 1e-6, "{l:?} at {e}");
            }
            assert!((l.loss(1e-4) - 0.5e-8).abs() < 1e-12, "{l:?}");
        }
        assert_eq!(Tukey(2.0).loss(5.0), 4.0 / 6.0);
        assert_eq!(Huber(1.0).loss(3.0), 2.5);
    }
}
