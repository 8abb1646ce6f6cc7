//! SO(2), planar rotations, stored as a unit complex number.

use nalgebra::{Matrix1, Matrix2, SMatrix, UnitComplex, Vector1, Vector2};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::error::LieError;
use crate::real::Real;
use crate::traits::{Action, LieGroup};

/// A planar rotation. Tangent: the angle (a 1-vector).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SO2<T: Real> {
    z: UnitComplex<T>,
}

/// `[[0, -1], [1, 0]]`, the generator of SO(2).
#[inline]
pub(crate) fn generator<T: Real>() -> Matrix2<T> {
    Matrix2::new(T::zero(), -T::one(), T::one(), T::zero())
}

impl<T: Real> SO2<T> {
    /// Rotation by `angle` radians.
    pub fn from_angle(angle: T) -> Self {
        Self {
            z: UnitComplex::new(angle),
        }
    }

    /// From `(cos, sin)` of an angle (normalised); a zero or non-finite pair
    /// is an error.
    pub fn from_cos_sin(cos: T, sin: T) -> Result<Self, LieError> {
        if !(cos.is_finite() && sin.is_finite()) {
            return Err(LieError::NonFinite {
                what: "rotation (cos, sin)",
            });
        }
        let n = (cos * cos + sin * sin).sqrt();
        if n <= T::default_epsilon() {
            return Err(LieError::ZeroNorm {
                what: "rotation (cos, sin)",
            });
        }
        Ok(Self {
            z: UnitComplex::from_cos_sin_unchecked(cos / n, sin / n),
        })
    }

    /// Angle in `(-pi, pi]`.
    pub fn angle(&self) -> T {
        self.z.angle()
    }

    /// `(cos, sin)` of the angle.
    pub fn cos_sin(&self) -> (T, T) {
        (self.z.cos_angle(), self.z.sin_angle())
    }

    /// Rotation matrix.
    pub fn matrix(&self) -> Matrix2<T> {
        self.z.to_rotation_matrix().into_inner()
    }

    /// Converts the scalar type.
    pub fn cast<U: Real>(&self) -> SO2<U> {
        SO2::from_angle(crate::real::convert(self.angle()))
    }
}

impl<T: Real> LieGroup<1> for SO2<T> {
    type Scalar = T;
    type Matrix = Matrix2<T>;

    fn identity() -> Self {
        Self {
            z: UnitComplex::identity(),
        }
    }
    fn exp(xi: &Vector1<T>) -> Self {
        Self::from_angle(xi[0])
    }
    fn log(&self) -> Vector1<T> {
        Vector1::new(self.angle())
    }
    fn compose(&self, other: &Self) -> Self {
        Self {
            z: self.z * other.z,
        }
    }
    fn inverse(&self) -> Self {
        Self {
            z: self.z.inverse(),
        }
    }
    fn adjoint(&self) -> Matrix1<T> {
        Matrix1::identity()
    }
    fn ad(_xi: &Vector1<T>) -> Matrix1<T> {
        Matrix1::zeros()
    }
    fn hat(xi: &Vector1<T>) -> Matrix2<T> {
        generator::<T>() * xi[0]
    }
    fn vee(m: &Matrix2<T>) -> Vector1<T> {
        Vector1::new(m[(1, 0)])
    }
    fn to_matrix(&self) -> Matrix2<T> {
        self.matrix()
    }
    fn is_finite(&self) -> bool {
        self.z.re.is_finite() && self.z.im.is_finite()
    }
    fn right_jacobian(_xi: &Vector1<T>) -> Matrix1<T> {
        Matrix1::identity()
    }
    fn right_jacobian_inverse(_xi: &Vector1<T>) -> Matrix1<T> {
        Matrix1::identity()
    }
}

impl<T: Real> Action<1, 2> for SO2<T> {
    fn act(&self, p: &Vector2<T>) -> Vector2<T> {
        self.z.transform_vector(p)
    }
    fn act_jacobian_point(&self, _p: &Vector2<T>) -> Matrix2<T> {
        self.matrix()
    }
    /// `R G p` with `G` the generator.
    fn act_jacobian_right(&self, p: &Vector2<T>) -> SMatrix<T, 2, 1> {
        self.matrix() * generator() * p
    }
    /// `G R p`.
    fn act_jacobian_left(&self, p: &Vector2<T>) -> SMatrix<T, 2, 1> {
        generator() * self.act(p)
    }
}

impl<T: Real> std::ops::Mul for SO2<T> {
    type Output = SO2<T>;
    fn mul(self, rhs: SO2<T>) -> SO2<T> {
        self.compose(&rhs)
    }
}

/// Serialised as `{"angle": theta}`.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SO2Repr<T> {
    angle: T,
}

impl<T: Real + Serialize> Serialize for SO2<T> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        SO2Repr {
            angle: self.angle(),
        }
        .serialize(s)
    }
}

impl<'de, T: Real + Deserialize<'de>> Deserialize<'de> for SO2<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let r = SO2Repr::<T>::deserialize(d)?;
        if !r.angle.is_finite() {
            return Err(serde::de::Error::custom(LieError::NonFinite {
                what: "angle",
            }));
        }
        Ok(SO2::from_angle(r.angle))
    }
}
