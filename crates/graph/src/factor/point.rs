//! Point residuals for the structure graph: point-to-point and
//! point-to-transformed-point.

use gsgtrack_lie::Action;
use nalgebra::{Matrix3, SMatrix, Vector3};

use super::{FactorVars, Jacobians, Noise, NoiseModelFactor, Residual};
use crate::variable::Variable;
use crate::{GraphError, Key};

/// `r = p_a - p_b` between two 3D point variables (`Vector3<f64>`).
/// Jacobians: `I` and `-I`.
#[derive(Clone, Copy, Debug)]
pub struct PointToPoint;

/// The factor of [`PointToPoint`]: keys `[a, b]`.
pub type PointToPointFactor = NoiseModelFactor<PointToPoint>;

impl PointToPointFactor {
    /// A factor pulling the points `a` and `b` together.
    pub fn new(a: Key, b: Key, noise: impl Into<Noise>) -> Result<Self, GraphError> {
        Self::from_residual([a, b], PointToPoint, noise)
    }
}

impl Residual for PointToPoint {
    fn dim(&self) -> usize {
        3
    }
    fn evaluate(
        &self,
        vars: &FactorVars<'_>,
        residual: &mut [f64],
        jacobians: Option<&mut Jacobians<'_>>,
    ) -> Result<(), GraphError> {
        let a: &Vector3<f64> = vars.get(0)?;
        let b: &Vector3<f64> = vars.get(1)?;
        residual.copy_from_slice((a - b).as_slice());
        if let Some(j) = jacobians {
            j.set(0, &Matrix3::identity());
            j.set(1, &(-Matrix3::<f64>::identity()));
        }
        Ok(())
    }
}

/// Where a transformed point should land.
#[derive(Clone, Debug)]
pub enum PointTarget {
    /// A 3D point variable (`Vector3<f64>`).
    Variable(Key),
    /// A fixed point.
    Fixed(Vector3<f64>),
}

/// `r = target - T * source`: a transformation variable `T` (SE(3) or
/// Sim(3), any [`Action`] on 3D points) should map the fixed point
/// `source` onto `target`.
///
/// Jacobians: `dr/dT = -dact/d(right perturbation)` (e.g. SE(3):
/// `-[R, -R [p]x]`), `dr/dtarget = I`.
#[derive(Clone, Debug)]
pub struct PointToTransformedPoint<G, const N: usize> {
    source: Vector3<f64>,
    target: Option<Vector3<f64>>,
    _group: std::marker::PhantomData<G>,
}

/// The factor of [`PointToTransformedPoint`]: keys `[T]` or `[T, target]`.
pub type PointToTransformedPointFactor<G, const N: usize> =
    NoiseModelFactor<PointToTransformedPoint<G, N>>;

impl<G: Action<N, 3, Scalar = f64> + Variable, const N: usize> PointToTransformedPointFactor<G, N> {
    /// `target - transform * source`.
    pub fn new(
        transform: Key,
        source: Vector3<f64>,
        target: PointTarget,
        noise: impl Into<Noise>,
    ) -> Result<Self, GraphError> {
        let (keys, target) = match target {
            PointTarget::Variable(k) => (vec![transform, k], None),
            PointTarget::Fixed(p) => (vec![transform], Some(p)),
        };
        let residual = PointToTransformedPoint {
            source,
            target,
            _group: std::marker::PhantomData,
        };
        Self::from_residual(keys, residual, noise)
    }
}

impl<G: Action<N, 3, Scalar = f64> + Variable, const N: usize> Residual
    for PointToTransformedPoint<G, N>
{
    fn dim(&self) -> usize {
        3
    }
    fn evaluate(
        &self,
        vars: &FactorVars<'_>,
        residual: &mut [f64],
        jacobians: Option<&mut Jacobians<'_>>,
    ) -> Result<(), GraphError> {
        let t: &G = vars.get(0)?;
        let target = match self.target {
            Some(p) => p,
            None => *vars.get::<Vector3<f64>>(1)?,
        };
        residual.copy_from_slice((target - t.act(&self.source)).as_slice());
        if let Some(j) = jacobians {
            let jt: SMatrix<f64, 3, N> = -t.act_jacobian_right(&self.source);
            j.set(0, &jt);
            if self.target.is_none() {
                j.set(1, &Matrix3::identity());
            }
        }
        Ok(())
    }
}
