//! Prior on a Lie-group variable.

use gsgtrack_lie::LieGroup;
use nalgebra::SVector;

use super::{Factor, FactorVars, Jacobians, Noise};
use crate::variable::Variable;
use crate::{GraphError, Key};

/// `r = log(prior^-1 x)`, as GTSAM's `PriorFactor` (its `Local` with the
/// exponential chart). Jacobian (right perturbation of `x`):
/// `Jr^-1(r)`.
#[derive(Clone, Debug)]
pub struct PriorFactor<G, const N: usize> {
    key: [Key; 1],
    prior: G,
    noise: Noise,
}

impl<G: LieGroup<N, Scalar = f64> + Variable, const N: usize> PriorFactor<G, N> {
    /// A prior on `key` at `prior`; the noise dimension must be `N`.
    pub fn new(key: Key, prior: G, noise: impl Into<Noise>) -> Result<Self, GraphError> {
        let noise = noise.into();
        super::check_noise_dim(&noise, N)?;
        Ok(Self {
            key: [key],
            prior,
            noise,
        })
    }

    /// The prior value.
    pub fn prior(&self) -> &G {
        &self.prior
    }
}

impl<G: LieGroup<N, Scalar = f64> + Variable, const N: usize> Factor for PriorFactor<G, N> {
    fn keys(&self) -> &[Key] {
        &self.key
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
        let x: &G = vars.get(0)?;
        let r: SVector<f64, N> = LieGroup::local(&self.prior, x);
        residual.copy_from_slice(r.as_slice());
        if let Some(j) = jacobians {
            j.set(0, &G::right_jacobian_inverse(&r));
        }
        Ok(())
    }
}
