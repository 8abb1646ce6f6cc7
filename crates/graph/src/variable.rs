//! Variables: the manifolds a factor graph optimises over.

use std::any::Any;
use std::fmt::Debug;

use gsgtrack_lie::{LieGroup, SE2, SE3, SO3, Sim3};
use nalgebra::SVector;

/// A manifold variable with a right retraction `oplus`, the solver's update
/// rule `x <- x (+) d` (GTSAM's convention: `x * exp(d)` for Lie groups,
/// `x + d` for vectors).
///
/// Implemented for `SE2<f64>`, `SE3<f64>`, `Sim3<f64>`, `SO3<f64>`, `f64`
/// and `nalgebra::SVector<f64, N>`; implement it for your own types to
/// optimise over them (the defaults of the hidden slot methods store them
/// boxed).
pub trait Variable: Clone + Debug + Send + Sync + 'static {
    /// Tangent dimension.
    const DIM: usize;

    /// The retraction `x (+) delta`, `delta.len() == DIM`.
    fn oplus(&self, delta: &[f64]) -> Self;

    /// Local coordinates `other (-) self`, the inverse of
    /// [`oplus`](Self::oplus), written into `out` (`out.len() == DIM`).
    fn ominus(&self, other: &Self, out: &mut [f64]);

    /// Name used in error messages.
    fn type_name() -> &'static str {
        std::any::type_name::<Self>()
    }

    /// Wraps the value for storage in [`Values`](crate::Values).
    #[doc(hidden)]
    fn into_slot(self) -> VariableSlot {
        VariableSlot::Custom(Box::new(self))
    }

    /// Borrows the value back from its storage.
    #[doc(hidden)]
    fn from_slot(slot: &VariableSlot) -> Option<&Self> {
        match slot {
            VariableSlot::Custom(b) => b.as_any().downcast_ref(),
            _ => None,
        }
    }
}

/// Object-safe twin of [`Variable`], for values stored boxed.
pub trait DynVariable: Debug + Send + Sync {
    /// Tangent dimension.
    fn dim(&self) -> usize;
    /// In-place retraction.
    fn retract_in_place(&mut self, delta: &[f64]);
    /// Clones into a new box.
    fn clone_box(&self) -> Box<dyn DynVariable>;
    /// For downcasting to the concrete type.
    fn as_any(&self) -> &dyn Any;
    /// Name used in error messages.
    fn name(&self) -> &'static str;
}

impl<V: Variable> DynVariable for V {
    fn dim(&self) -> usize {
        V::DIM
    }
    fn retract_in_place(&mut self, delta: &[f64]) {
        *self = self.oplus(delta);
    }
    fn clone_box(&self) -> Box<dyn DynVariable> {
        Box::new(self.clone())
    }
    fn as_any(&self) -> &dyn Any {
        self
    }
    fn name(&self) -> &'static str {
        V::type_name()
    }
}

/// Storage of one variable: the built-in types inline (cheap to copy when
/// the optimiser tries a step), other types boxed.
#[derive(Debug)]
pub enum VariableSlot {
    /// A scalar.
    Scalar(f64),
    /// An SO(3) rotation.
    SO3(SO3<f64>),
    /// An SE(2) pose.
    SE2(SE2<f64>),
    /// An SE(3) pose.
    SE3(SE3<f64>),
    /// A Sim(3) similarity.
    Sim3(Sim3<f64>),
    /// Any other [`Variable`].
    Custom(Box<dyn DynVariable>),
}

impl Clone for VariableSlot {
    fn clone(&self) -> Self {
        match self {
            Self::Scalar(v) => Self::Scalar(*v),
            Self::SO3(v) => Self::SO3(*v),
            Self::SE2(v) => Self::SE2(*v),
            Self::SE3(v) => Self::SE3(*v),
            Self::Sim3(v) => Self::Sim3(*v),
            Self::Custom(b) => Self::Custom(b.clone_box()),
        }
    }
}

impl VariableSlot {
    /// Tangent dimension.
    pub fn dim(&self) -> usize {
        match self {
            Self::Scalar(_) => 1,
            Self::SO3(_) => 3,
            Self::SE2(_) => 3,
            Self::SE3(_) => 6,
            Self::Sim3(_) => 7,
            Self::Custom(b) => b.dim(),
        }
    }

    /// In-place retraction by `delta` (`delta.len() == dim()`).
    pub fn retract_in_place(&mut self, delta: &[f64]) {
        match self {
            Self::Scalar(v) => *v += delta[0],
            Self::SO3(v) => *v = v.oplus(delta),
            Self::SE2(v) => *v = v.oplus(delta),
            Self::SE3(v) => *v = v.oplus(delta),
            Self::Sim3(v) => *v = v.oplus(delta),
            Self::Custom(b) => b.retract_in_place(delta),
        }
    }

    /// Name of the stored type, for error messages.
    pub fn type_name(&self) -> &'static str {
        match self {
            Self::Scalar(_) => <f64 as Variable>::type_name(),
            Self::SO3(_) => <SO3<f64> as Variable>::type_name(),
            Self::SE2(_) => <SE2<f64> as Variable>::type_name(),
            Self::SE3(_) => <SE3<f64> as Variable>::type_name(),
            Self::Sim3(_) => <Sim3<f64> as Variable>::type_name(),
            Self::Custom(b) => b.name(),
        }
    }
}

/// Variable impls for the Lie groups: right retraction `x * exp(d)`,
/// local coordinates `log(x^-1 y)`.
macro_rules! lie_variable {
    ($ty:ty, $n:expr, $slot:ident, $name:expr) => {
        impl Variable for $ty {
            const DIM: usize = $n;
            fn oplus(&self, delta: &[f64]) -> Self {
                LieGroup::retract(self, &SVector::<f64, $n>::from_column_slice(delta))
            }
            fn ominus(&self, other: &Self, out: &mut [f64]) {
                out.copy_from_slice(LieGroup::local(self, other).as_slice());
            }
            fn type_name() -> &'static str {
                $name
            }
            fn into_slot(self) -> VariableSlot {
                VariableSlot::$slot(self)
            }
            fn from_slot(slot: &VariableSlot) -> Option<&Self> {
                match slot {
                    VariableSlot::$slot(v) => Some(v),
                    _ => None,
                }
            }
        }
    };
}

lie_variable!(SO3<f64>, 3, SO3, "SO3");
lie_variable!(SE2<f64>, 3, SE2, "SE2");
lie_variable!(SE3<f64>, 6, SE3, "SE3");
lie_variable!(Sim3<f64>, 7, Sim3, "Sim3");

impl Variable for f64 {
    const DIM: usize = 1;
    fn oplus(&self, delta: &[f64]) -> Self {
        self + delta[0]
    }
    fn ominus(&self, other: &Self, out: &mut [f64]) {
        out[0] = other - self;
    }
    fn type_name() -> &'static str {
        "scalar"
    }
    fn into_slot(self) -> VariableSlot {
        VariableSlot::Scalar(self)
    }
    fn from_slot(slot: &VariableSlot) -> Option<&Self> {
        match slot {
            VariableSlot::Scalar(v) => Some(v),
            _ => None,
        }
    }
}

impl<const N: usize> Variable for SVector<f64, N> {
    const DIM: usize = N;
    fn oplus(&self, delta: &[f64]) -> Self {
        self + SVector::<f64, N>::from_column_slice(delta)
    }
    fn ominus(&self, other: &Self, out: &mut [f64]) {
        out.copy_from_slice((other - self).as_slice());
    }
    fn type_name() -> &'static str {
        "vector"
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Vector3, Vector6};

    #[test]
    fn retract_and_local_are_inverse() {
        let x = SE3::exp(&Vector6::new(0.1, 0.2, 0.3, 0.4, -0.5, 0.6));
        let d = [0.01, -0.02, 0.03, 0.2, 0.1, -0.3];
        let y = x.oplus(&d);
        let mut back = [0.0; 6];
        x.ominus(&y, &mut back);
        for (a, b) in back.iter().zip(d) {
            assert!((a - b).abs() < 1e-12);
        }
        let v = Vector3::new(1.0, 2.0, 3.0);
        let w = v.oplus(&[0.5, 0.5, 0.5]);
        assert_eq!(w, Vector3::new(1.5, 2.5, 3.5));
    }

    #[test]
    fn slots_store_and_return_the_value() {
        let x = SE2::new(1.0, 2.0, 0.3);
        let slot = x.into_slot();
        assert!(matches!(slot, VariableSlot::SE2(_)));
        assert_eq!(SE2::<f64>::from_slot(&slot), Some(&x));
        assert!(SE3::<f64>::from_slot(&slot).is_none());
        let v = Vector3::new(1.0, 2.0, 3.0);
        let mut s = v.into_slot();
        assert_eq!(s.dim(), 3);
        s.retract_in_place(&[1.0, 1.0, 1.0]);
        assert_eq!(
            Vector3::<f64>::from_slot(&s),
            Some(&Vector3::new(2.0, 3.0, 4.0))
        );
        assert_eq!(s.type_name(), "vector");
        let c = s.clone();
        assert_eq!(Vector3::<f64>::from_slot(&c), Vector3::<f64>::from_slot(&s));
    }
}
