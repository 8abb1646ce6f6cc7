//! A linear factor over vector variables.

use nalgebra::{SMatrix, SVector};

use super::{FactorVars, Jacobians, Noise, NoiseModelFactor, Residual};
use crate::{GraphError, Key};

/// `r = sum_k A_k x_k - b` over `N`-vector variables (`SVector<f64, N>`),
/// GTSAM's `JacobianFactor`. Jacobians: the constant `A_k`.
#[derive(Clone, Debug)]
pub struct Linear<const N: usize> {
    a: Vec<SMatrix<f64, N, N>>,
    b: SVector<f64, N>,
}

/// The factor of [`Linear`]: one key per term.
pub type LinearFactor<const N: usize> = NoiseModelFactor<Linear<N>>;

impl<const N: usize> LinearFactor<N> {
    /// `sum_k terms[k].1 * x[terms[k].0] - b`.
    pub fn new(
        terms: Vec<(Key, SMatrix<f64, N, N>)>,
        b: SVector<f64, N>,
        noise: impl Into<Noise>,
    ) -> Result<Self, GraphError> {
        let (keys, a): (Vec<Key>, _) = terms.into_iter().unzip();
        Self::from_residual(keys, Linear { a, b }, noise)
    }
}

impl<const N: usize> Residual for Linear<N> {
    fn dim(&self) -> usize {
        N
    }
    fn evaluate(
        &self,
        vars: &FactorVars<'_>,
        residual: &mut [f64],
        jacobians: Option<&mut Jacobians<'_>>,
    ) -> Result<(), GraphError> {
        let mut r = -self.b;
        for (k, a) in self.a.iter().enumerate() {
            r += a * vars.get::<SVector<f64, N>>(k)?;
        }
        residual.copy_from_slice(r.as_slice());
        if let Some(j) = jacobians {
            for (k, a) in self.a.iter().enumerate() {
                j.set(k, a);
            }
        }
        Ok(())
    }
}
