//! A linear factor over vector variables.

use nalgebra::{SMatrix, SVector};

use super::{Factor, FactorVars, Jacobians, Noise};
use crate::{GraphError, Key};

/// `r = sum_k A_k x_k - b` over `N`-vector variables (`SVector<f64, N>`),
/// GTSAM's `JacobianFactor`. Jacobians: the constant `A_k`.
#[derive(Clone, Debug)]
pub struct LinearFactor<const N: usize> {
    keys: Vec<Key>,
    a: Vec<SMatrix<f64, N, N>>,
    b: SVector<f64, N>,
    noise: Noise,
}

impl<const N: usize> LinearFactor<N> {
    /// `sum_k terms[k].1 * x[terms[k].0] - b`.
    pub fn new(
        terms: Vec<(Key, SMatrix<f64, N, N>)>,
        b: SVector<f64, N>,
        noise: impl Into<Noise>,
    ) -> Result<Self, GraphError> {
        let noise = noise.into();
        super::check_noise_dim(&noise, N)?;
        let (keys, a) = terms.into_iter().unzip();
        Ok(Self { keys, a, b, noise })
    }
}

impl<const N: usize> Factor for LinearFactor<N> {
    fn keys(&self) -> &[Key] {
        &self.keys
    }
    fn residual_dim(&self) -> usize {
        N
    }
    fn noise(&self) -> &Noise {
        &self.noise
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
