//! Relative measurement between two Lie-group variables.

use gsgtrack_lie::LieGroup;
use nalgebra::SVector;

use super::{FactorVars, Jacobians, Noise, NoiseModelFactor, Residual};
use crate::variable::Variable;
use crate::{GraphError, Key};

/// `r = log(z^-1 * x_i^-1 * x_j)`, GTSAM's `BetweenFactor` with the full
/// group logarithm (GTSAM 4.3's default for `Pose3`).
///
/// Jacobians (right perturbations `x <- x exp(d)`):
/// `dr/dx_j = Jr^-1(r)`, `dr/dx_i = -Jr^-1(r) Ad(x_j^-1 x_i)`.
#[derive(Clone, Debug)]
pub struct Between<G, const N: usize> {
    measured_inverse: G,
}

/// The factor of [`Between`]: keys `[x_i, x_j]`.
pub type BetweenFactor<G, const N: usize> = NoiseModelFactor<Between<G, N>>;

impl<G: LieGroup<N, Scalar = f64> + Variable, const N: usize> BetweenFactor<G, N> {
    /// A measurement `z` of `x_i^-1 x_j`; the noise dimension must be `N`.
    pub fn new(i: Key, j: Key, measured: G, noise: impl Into<Noise>) -> Result<Self, GraphError> {
        let residual = Between {
            measured_inverse: measured.inverse(),
        };
        Self::from_residual([i, j], residual, noise)
    }

    /// The measurement `z`.
    pub fn measured(&self) -> G {
        self.residual_fn().measured_inverse.inverse()
    }
}

impl<G: LieGroup<N, Scalar = f64> + Variable, const N: usize> Residual for Between<G, N> {
    fn dim(&self) -> usize {
        N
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
