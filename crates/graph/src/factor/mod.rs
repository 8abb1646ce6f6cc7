//! Factors: residuals over a few variables with their Jacobians.
//!
//! A factor returns its *unwhitened* residual `r(x)` and the Jacobians of
//! `r` with respect to the **right retraction** of each of its variables
//! (`x_k <- retract(x_k, d)`, i.e. `x_k * exp(d)` for Lie groups), the
//! solver's convention. The graph whitens with the factor's
//! [`NoiseModel`] and applies its robust loss. Users add factor types by
//! implementing [`Residual`] (wrapped in a [`NoiseModelFactor`]) or [`Factor`]
//! itself; [`crate::testing::check_factor_jacobians`]
//! checks their Jacobians against central differences.

mod between;
mod linear;
mod point;
mod prior;

use std::fmt::Debug;
use std::sync::Arc;

use nalgebra::{DMatrixViewMut, SMatrix};

pub use between::{Between, BetweenFactor};
pub use linear::{Linear, LinearFactor};
pub use point::{
    PointTarget, PointToPoint, PointToPointFactor, PointToTransformedPoint,
    PointToTransformedPointFactor,
};
pub use prior::{Prior, PriorFactor};

use crate::robust::RobustLoss;
use crate::variable::{Variable, VariableSlot};
use crate::{GraphError, Key, NoiseModel};

/// A factor's noise: a Gaussian model and an optional robust loss.
#[derive(Clone, Debug)]
pub struct Noise {
    /// The Gaussian model used for whitening.
    pub model: NoiseModel,
    /// The robust loss applied to the whitened residual norm, if any.
    pub robust: Option<Arc<dyn RobustLoss>>,
}

impl Noise {
    /// Adds a robust loss.
    pub fn with_robust(mut self, loss: impl RobustLoss + 'static) -> Self {
        self.robust = Some(Arc::new(loss));
        self
    }

    /// Error of an unwhitened residual: `rho(|R r|)`, or `|R r|^2 / 2`
    /// without a robust loss (GTSAM's `NoiseModelFactor::error`).
    pub fn error(&self, residual: &[f64]) -> f64 {
        self.error_in_place(&mut residual.to_vec())
    }

    /// [`error`](Self::error) without allocating; whitens `residual` in place.
    pub fn error_in_place(&self, residual: &mut [f64]) -> f64 {
        let d2 = self.model.whiten_squared_norm(residual);
        match &self.robust {
            Some(l) => l.loss(d2.sqrt()),
            None => 0.5 * d2,
        }
    }
}

impl From<NoiseModel> for Noise {
    fn from(model: NoiseModel) -> Self {
        Noise {
            model,
            robust: None,
        }
    }
}

/// The variables of one factor, in the order of its keys.
pub struct FactorVars<'a> {
    keys: &'a [Key],
    slots: &'a [VariableSlot],
    indices: &'a [usize],
}

impl<'a> FactorVars<'a> {
    /// Views `slots[indices[k]]` as the value of `keys[k]`.
    pub fn new(keys: &'a [Key], slots: &'a [VariableSlot], indices: &'a [usize]) -> Self {
        debug_assert_eq!(keys.len(), indices.len());
        Self {
            keys,
            slots,
            indices,
        }
    }

    /// The `k`-th variable as a `V`; a type mismatch is an error naming the key.
    pub fn get<V: Variable>(&self, k: usize) -> Result<&V, GraphError> {
        let slot = &self.slots[self.indices[k]];
        V::from_slot(slot).ok_or_else(|| GraphError::WrongType {
            key: self.keys[k],
            expected: V::type_name(),
            found: slot.type_name(),
        })
    }

    /// The `k`-th stored slot.
    pub fn slot(&self, k: usize) -> &VariableSlot {
        &self.slots[self.indices[k]]
    }

    /// Number of variables.
    pub fn len(&self) -> usize {
        self.indices.len()
    }

    /// Whether the factor has no variables.
    pub fn is_empty(&self) -> bool {
        self.indices.is_empty()
    }
}

/// Output buffer for a factor's Jacobians: one column-major
/// `residual_dim x sum(dims)` matrix `[J_0 | J_1 | ...]`.
pub struct Jacobians<'a> {
    buf: &'a mut [f64],
    rows: usize,
    col_offsets: &'a [usize],
}

impl<'a> Jacobians<'a> {
    /// Wraps a buffer; `col_offsets` has one entry per key plus the end.
    pub fn new(buf: &'a mut [f64], rows: usize, col_offsets: &'a [usize]) -> Self {
        debug_assert_eq!(buf.len(), rows * col_offsets[col_offsets.len() - 1]);
        Self {
            buf,
            rows,
            col_offsets,
        }
    }

    /// The block of key `k` as a matrix view.
    pub fn block_mut(&mut self, k: usize) -> DMatrixViewMut<'_, f64> {
        let (a, b) = (self.col_offsets[k], self.col_offsets[k + 1]);
        DMatrixViewMut::from_slice(
            &mut self.buf[a * self.rows..b * self.rows],
            self.rows,
            b - a,
        )
    }

    /// Writes the block of key `k`.
    pub fn set<const R: usize, const C: usize>(&mut self, k: usize, m: &SMatrix<f64, R, C>) {
        let (a, b) = (self.col_offsets[k], self.col_offsets[k + 1]);
        debug_assert_eq!((R, C), (self.rows, b - a));
        self.buf[a * self.rows..b * self.rows].copy_from_slice(m.as_slice());
    }

    /// The whole buffer (column-major).
    pub fn as_mut_slice(&mut self) -> &mut [f64] {
        self.buf
    }
}

/// A factor of the graph.
pub trait Factor: Debug + Send + Sync {
    /// Keys of the variables, in the order `evaluate` reads them.
    fn keys(&self) -> &[Key];

    /// Dimension of the residual (equal to the noise model's).
    fn residual_dim(&self) -> usize;

    /// Noise model and robust loss.
    fn noise(&self) -> &Noise;

    /// Writes the unwhitened residual into `residual` and, if asked, the
    /// Jacobians with respect to right retractions of each variable.
    fn evaluate(
        &self,
        vars: &FactorVars<'_>,
        residual: &mut [f64],
        jacobians: Option<&mut Jacobians<'_>>,
    ) -> Result<(), GraphError>;
}

/// A residual function `r(x)` of a few variables: its dimension and its
/// unwhitened value, with the Jacobians with respect to right retractions
/// of each variable when asked. It holds the measurement, not the keys or
/// the noise: [`NoiseModelFactor`] adds those (factrs's `Residual` /
/// GTSAM's `NoiseModelFactor` split), so a new factor type is only this.
pub trait Residual: Debug + Send + Sync {
    /// Dimension of the residual.
    fn dim(&self) -> usize;

    /// Writes `r(x)` into `residual` (length [`dim`](Self::dim)) and, if
    /// asked, the Jacobians (right perturbations `x <- x exp(d)`), reading
    /// the variables in the factor's key order.
    fn evaluate(
        &self,
        vars: &FactorVars<'_>,
        residual: &mut [f64],
        jacobians: Option<&mut Jacobians<'_>>,
    ) -> Result<(), GraphError>;
}

/// A factor made of its keys, a noise model (with an optional robust loss)
/// and a [`Residual`]: every factor type of this crate is one
/// (`BetweenFactor<G, N>` is `NoiseModelFactor<Between<G, N>>`, ...).
#[derive(Clone, Debug)]
pub struct NoiseModelFactor<R> {
    keys: Vec<Key>,
    noise: Noise,
    residual: R,
}

impl<R: Residual> NoiseModelFactor<R> {
    /// The factor `residual` over `keys` (in the order it reads them)
    /// with `noise`, whose dimension must be the residual's.
    pub fn from_residual(
        keys: impl Into<Vec<Key>>,
        residual: R,
        noise: impl Into<Noise>,
    ) -> Result<Self, GraphError> {
        let noise = noise.into();
        check_noise_dim(&noise, residual.dim())?;
        Ok(Self {
            keys: keys.into(),
            noise,
            residual,
        })
    }

    /// The residual function.
    pub fn residual_fn(&self) -> &R {
        &self.residual
    }
}

impl<R: Residual> Factor for NoiseModelFactor<R> {
    fn keys(&self) -> &[Key] {
        &self.keys
    }
    fn residual_dim(&self) -> usize {
        self.residual.dim()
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
        self.residual.evaluate(vars, residual, jacobians)
    }
}

/// Checks that a noise model has the residual's dimension.
pub(crate) fn check_noise_dim(noise: &Noise, dim: usize) -> Result<(), GraphError> {
    if noise.model.dim() == dim {
        Ok(())
    } else {
        Err(GraphError::InvalidNoise(format!(
            "noise model has dimension {}, the residual {dim}",
            noise.model.dim()
        )))
    }
}
