//! Relative measurement between two Lie-group variables.

use gsgtrack_lie::LieGroup;
use nalgebra::SVector;

use super::{Factor, FactorVars, Jacobians, Noise};
use crate::variable::Variable;
use crate::{GraphError, Key};

/// `r = log(z^-1 * x_i^-1 * x_j)`, GTSAM's `BetweenFactor` with the full
/// group logarithm (GTSAM 4.3's default for `Pose3`).
///
/// Jacobians (right perturbations `x <- x exp(d)`):
/// `dr/dx_j = Jr^-1(r)`, `dr/dx_i = -Jr^-1(r) Ad(x_j^-1 x_i)`.
#[derive(Clone, Debug)]
pub struct BetweenFactor<G, const N: usize> {
    keys: [Key; 2],
    measured_inverse: G,
    noise: Noise,
}

impl<G: LieGroup<N, Scalar = f64> + Variable, const N: usize> BetweenFactor<G, N> {
    /// A measurement `z` of `x_i^-1 x_j`; the noise dimension must be `N`.
    pub fn new(i: Key, j: Key, measured: G, noise: impl Into<Noise>) -> Result<Self, GraphError> {
        let noise = noise.into();
        super::check_noise_dim(&noise, N)?;
        Ok(Self {
            keys: [i, j],
            measured_inverse: measured.inverse(),
            noise,
        })
    }

    /// The measurement `z`.
    pub fn measured(&self) -> G {
        self.measured_inverse.inverse()
    }
}

impl<G: LieGroup<N, Scalar = f64> + Variable, const N: usize> Factor for BetweenFactor<G, N> {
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
        let xi: &G = vars.get(0)?;
        let xj: &G = vars.get(1)?;
        let rel = xi.between(xj);
        let r: SVector<f64, N> = self.measured_inverse.compose(&rel).log();
        residual.copy_from_slice(r.as_slice());
        if let Some(j) = jacobians {
            let jri = G::right_jacobian_inverse(&r);
            j.set(0, &(-jri * rel.inverse().adjoint()));
            j.set(1, &jri);
        }
        Ok(())
    }
}
