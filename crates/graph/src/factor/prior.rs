//! Prior on a Lie-group variable.

use gsgtrack_lie::LieGroup;
use nalgebra::SVector;

use super::{FactorVars, Jacobians, Noise, NoiseModelFactor, Residual};
use crate::variable::Variable;
use crate::{GraphError, Key};

/// `r = log(prior^-1 x)`, as GTSAM's `PriorFactor` (its `Local` with the
/// exponential chart). Jacobian (right perturbation of `x`):
/// `Jr^-1(r)`.
#[derive(Clone, Debug)]
pub struct Prior<G, const N: usize> {
    prior: G,
}

/// The factor of [`Prior`]: key `[x]`.
pub type PriorFactor<G, const N: usize> = NoiseModelFactor<Prior<G, N>>;

impl<G: LieGroup<N, Scalar = f64> + Variable, const N: usize> PriorFactor<G, N> {
    /// A prior on `key` at `prior`; the noise dimension must be `N`.
    pub fn new(key: Key, prior: G, noise: impl Into<Noise>) -> Result<Self, GraphError> {
        Self::from_residual([key], Prior { prior }, noise)
    }

    /// The prior value.
    pub fn prior(&self) -> &G {
        &self.residual_fn().prior
    }
}

impl<G: LieGroup<N, Scalar = f64> + Variable, const N: usize> Residual for Prior<G, N> {
    fn dim(&self) -> usize {
        N
    }
    fn evaluate(
        &self,
        vars: &FactorVars<'_>,
        residual: &mut [f64],
        jacobians: Option<&mut Jacobians<'_>>,
    ) -> Result<(), GraphError> {
        let x: &G = vars.get(0)?;
        let r: SVector<f64, N> = LieGroup::local(&self.prior, x);
        residual.copy_from_slice(r.as_slice());
        if let Some(j) = jacobians {
            j.set(0, &G::right_jacobian_inverse(&r));
        }
        Ok(())
    }
}
