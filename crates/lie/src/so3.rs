//! SO(3), 3D rotations, stored as a unit quaternion.

use nalgebra::{Matrix3, Quaternion, SMatrix, UnitQuaternion, Vector3};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::error::LieError;
use crate::real::{
    Real, c, inv_jacobian_coeff, one_minus_cos_over_t2, t_minus_sin_over_t3, to_f64,
};
use crate::traits::{Action, LieGroup};

/// Default tolerance on `|R^T R - I|` (Frobenius) when a matrix is read as a
/// rotation; matrices printed with 6-7 significant digits pass.
pub const ROTATION_TOLERANCE: f64 = 1e-5;

/// Skew-symmetric matrix `[v]x` with `[v]x w = v x w`.
#[inline]
pub fn skew<T: Real>(v: &Vector3<T>) -> Matrix3<T> {
    Matrix3::new(
        T::zero(),
        -v.z,
        v.y,
        v.z,
        T::zero(),
        -v.x,
        -v.y,
        v.x,
        T::zero(),
    )
}

/// A 3D rotation. Tangent: the rotation vector `phi` (axis times angle).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SO3<T: Real> {
    q: UnitQuaternion<T>,
}

impl<T: Real> SO3<T> {
    /// Wraps a unit quaternion.
    pub fn from_unit_quaternion(q: UnitQuaternion<T>) -> Self {
        Self { q }
    }

    /// The unit quaternion (sign as stored; `q` and `-q` are the same rotation).
    pub fn unit_quaternion(&self) -> &UnitQuaternion<T> {
        &self.q
    }

    /// From a quaternion in `[w, x, y, z]` order (Hamilton convention, as
    /// Eigen, GTSAM and gsplat). It is normalised; a zero or non-finite
    /// quaternion is an error.
    pub fn from_quat_wxyz(q: [T; 4]) -> Result<Self, LieError> {
        let quat = Quaternion::new(q[0], q[1], q[2], q[3]);
        if !q.iter().all(|v| v.is_finite()) {
            return Err(LieError::NonFinite { what: "quaternion" });
        }
        let norm2 = quat.norm_squared();
        if norm2.sqrt() <= T::default_epsilon() {
            return Err(LieError::ZeroNorm { what: "quaternion" });
        }
        // A quaternion that is unit to rounding is kept bit for bit, so that
        // write-then-read round trips are exact.
        let q = if (norm2 - T::one()).abs() <= c::<T>(4.0) * T::default_epsilon() {
            quat
        } else {
            quat / norm2.sqrt()
        };
        Ok(Self {
            q: UnitQuaternion::new_unchecked(q),
        })
    }

    /// From a quaternion in `[x, y, z, w]` order (ROS, scipy, TUM files).
    pub fn from_quat_xyzw(q: [T; 4]) -> Result<Self, LieError> {
        Self::from_quat_wxyz([q[3], q[0], q[1], q[2]])
    }

    /// Quaternion in `[w, x, y, z]` order with `w >= 0`.
    pub fn to_quat_wxyz(&self) -> [T; 4] {
        let q = self.canonical();
        [q.w, q.i, q.j, q.k]
    }

    /// Quaternion in `[x, y, z, w]` order with `w >= 0`.
    pub fn to_quat_xyzw(&self) -> [T; 4] {
        let [w, x, y, z] = self.to_quat_wxyz();
        [x, y, z, w]
    }

    /// From a rotation matrix, checked: non-finite entries, `|R^T R - I| >`
    /// [`ROTATION_TOLERANCE`] or `det R < 0` are errors. The result is the
    /// nearest rotation (Shepperd's quaternion extraction, normalised).
    pub fn from_matrix(m: &Matrix3<T>) -> Result<Self, LieError> {
        Self::from_matrix_with_tolerance(m, ROTATION_TOLERANCE)
    }

    /// [`from_matrix`](Self::from_matrix) with an explicit orthogonality tolerance.
    pub fn from_matrix_with_tolerance(m: &Matrix3<T>, tolerance: f64) -> Result<Self, LieError> {
        if !m.iter().all(|v| v.is_finite()) {
            return Err(LieError::NonFinite {
                what: "rotation matrix",
            });
        }
        let ortho = to_f64((m.transpose() * m - Matrix3::identity()).norm());
        let det = to_f64(m.determinant());
        if ortho > tolerance || det <= 0.0 {
            return Err(LieError::NotARotation {
                orthogonality_error: ortho,
                tolerance,
                determinant: det,
            });
        }
        Ok(Self::from_matrix_unchecked(m))
    }

    /// From a matrix assumed to be a rotation (no checks).
    pub fn from_matrix_unchecked(m: &Matrix3<T>) -> Self {
        let rot = nalgebra::Rotation3::from_matrix_unchecked(*m);
        let q = UnitQuaternion::from_rotation_matrix(&rot);
        Self {
            q: UnitQuaternion::new_normalize(q.into_inner()),
        }
    }

    /// Rotation matrix.
    pub fn matrix(&self) -> Matrix3<T> {
        self.q.to_rotation_matrix().into_inner()
    }

    /// Rotation angle in `[0, pi]`, computed as `2 atan2(|v|, |w|)` (accurate
    /// at every angle).
    pub fn angle(&self) -> T {
        let q = self.q.quaternion();
        c::<T>(2.0) * q.imag().norm().atan2(q.w.abs())
    }

    /// Rotational geodesic distance `|log(self^-1 other)|` in radians, in
    /// `[0, pi]` (keyframe selection uses it).
    pub fn geodesic_distance(&self, other: &Self) -> T {
        SO3 {
            q: self.q.inverse() * other.q,
        }
        .angle()
    }

    /// Converts the scalar type.
    pub fn cast<U: Real>(&self) -> SO3<U> {
        let [w, x, y, z] = self.to_quat_wxyz();
        SO3 {
            q: UnitQuaternion::new_normalize(Quaternion::new(
                crate::real::convert(w),
                crate::real::convert(x),
                crate::real::convert(y),
                crate::real::convert(z),
            )),
        }
    }

    /// The quaternion `[w, x, y, z]` with the sign as stored: what serde
    /// writes, so that a write-then-read round trip is bit-exact (reading
    /// either sign gives the same rotation).
    pub(crate) fn stored_wxyz(&self) -> [T; 4] {
        let q = self.q.quaternion();
        [q.w, q.i, q.j, q.k]
    }

    /// Reads back what [`stored_wxyz`](Self::stored_wxyz) wrote: a
    /// quaternion within 1e-9 of unit norm (products of many rotations
    /// drift by more than rounding) is kept bit for bit, so that a
    /// checkpoint resumes exactly; anything else goes through
    /// [`from_quat_wxyz`](Self::from_quat_wxyz).
    pub(crate) fn from_stored_wxyz(q: [T; 4]) -> Result<Self, LieError> {
        let quat = Quaternion::new(q[0], q[1], q[2], q[3]);
        if q.iter().all(|v| v.is_finite())
            && (quat.norm_squared() - T::one()).abs()
                <= c::<T>(1e-9).max(c::<T>(8.0) * T::default_epsilon())
        {
            return Ok(Self {
                q: UnitQuaternion::new_unchecked(quat),
            });
        }
        Self::from_quat_wxyz(q)
    }

    /// The quaternion with `w >= 0`.
    fn canonical(&self) -> Quaternion<T> {
        let q = *self.q.quaternion();
        if q.w < T::zero() { -q } else { q }
    }

    /// Exponential map.
    pub fn exp(phi: &Vector3<T>) -> Self {
        let theta = phi.norm();
        let half = theta * c(0.5);
        // sin(theta/2)/theta = sinc(theta/2)/2
        let k = crate::real::sinc(half) * c(0.5);
        Self {
            q: UnitQuaternion::new_unchecked(Quaternion::new(
                half.cos(),
                phi.x * k,
                phi.y * k,
                phi.z * k,
            )),
        }
    }

    /// Logarithm, angle in `[0, pi]`.
    pub fn log(&self) -> Vector3<T> {
        let q = self.canonical();
        let v = q.imag();
        let n = v.norm();
        let w = q.w;
        // atan2 has no cancellation, so 2 atan2(n, w) / n is accurate for
        // every n > 0; below sqrt(eps) its series 2/w (1 - (n/w)^2/3) is
        // exact to rounding and avoids 0/0.
        let factor = if n < T::default_epsilon().sqrt() {
            c::<T>(2.0) / w * (T::one() - n * n / (w * w * c(3.0)))
        } else {
            c::<T>(2.0) * n.atan2(w) / n
        };
        v * factor
    }

    /// Right Jacobian (right perturbation):
    /// `Jr = I - (1-cos)/t^2 [phi]x + (t - sin)/t^3 [phi]x^2`.
    pub fn right_jacobian(phi: &Vector3<T>) -> Matrix3<T> {
        let theta = phi.norm();
        let k = skew(phi);
        Matrix3::identity() - k * one_minus_cos_over_t2(theta) + k * k * t_minus_sin_over_t3(theta)
    }

    /// Left Jacobian (left perturbation): `Jl(phi) = Jr(-phi)`.
    pub fn left_jacobian(phi: &Vector3<T>) -> Matrix3<T> {
        Self::right_jacobian(&(-phi))
    }

    /// Inverse right Jacobian:
    /// `Jr^-1 = I + [phi]x / 2 + (1/t^2 - (1+cos)/(2 t sin)) [phi]x^2`.
    pub fn right_jacobian_inverse(phi: &Vector3<T>) -> Matrix3<T> {
        let theta = phi.norm();
        let k = skew(phi);
        Matrix3::identity() + k * c::<T>(0.5) + k * k * inv_jacobian_coeff(theta)
    }

    /// Inverse left Jacobian: `Jl^-1(phi) = Jr^-1(-phi)`.
    pub fn left_jacobian_inverse(phi: &Vector3<T>) -> Matrix3<T> {
        Self::right_jacobian_inverse(&(-phi))
    }
}

impl<T: Real> LieGroup<3> for SO3<T> {
    type Scalar = T;
    type Matrix = Matrix3<T>;

    fn identity() -> Self {
        Self {
            q: UnitQuaternion::identity(),
        }
    }
    fn exp(xi: &Vector3<T>) -> Self {
        SO3::exp(xi)
    }
    fn log(&self) -> Vector3<T> {
        SO3::log(self)
    }
    fn compose(&self, other: &Self) -> Self {
        Self {
            q: self.q * other.q,
        }
    }
    fn inverse(&self) -> Self {
        Self {
            q: self.q.inverse(),
        }
    }
    fn adjoint(&self) -> Matrix3<T> {
        self.matrix()
    }
    fn ad(xi: &Vector3<T>) -> Matrix3<T> {
        skew(xi)
    }
    fn hat(xi: &Vector3<T>) -> Matrix3<T> {
        skew(xi)
    }
    fn vee(m: &Matrix3<T>) -> Vector3<T> {
        Vector3::new(m[(2, 1)], m[(0, 2)], m[(1, 0)])
    }
    fn to_matrix(&self) -> Matrix3<T> {
        self.matrix()
    }
    fn is_finite(&self) -> bool {
        self.q.coords.iter().all(|v| v.is_finite())
    }
    fn right_jacobian(xi: &Vector3<T>) -> Matrix3<T> {
        SO3::right_jacobian(xi)
    }
    fn right_jacobian_inverse(xi: &Vector3<T>) -> Matrix3<T> {
        SO3::right_jacobian_inverse(xi)
    }
}

impl<T: Real> Action<3, 3> for SO3<T> {
    fn act(&self, p: &Vector3<T>) -> Vector3<T> {
        self.q.transform_vector(p)
    }
    fn act_jacobian_point(&self, _p: &Vector3<T>) -> Matrix3<T> {
        self.matrix()
    }
    /// `d(R exp(d) p)/dd = -R [p]x`.
    fn act_jacobian_right(&self, p: &Vector3<T>) -> SMatrix<T, 3, 3> {
        -self.matrix() * skew(p)
    }
    /// `d(exp(d) R p)/dd = -[R p]x`.
    fn act_jacobian_left(&self, p: &Vector3<T>) -> SMatrix<T, 3, 3> {
        -skew(&self.act(p))
    }
}

impl<T: Real> std::ops::Mul for SO3<T> {
    type Output = SO3<T>;
    fn mul(self, rhs: SO3<T>) -> SO3<T> {
        self.compose(&rhs)
    }
}

impl<T: Real> std::ops::Mul<Vector3<T>> for SO3<T> {
    type Output = Vector3<T>;
    fn mul(self, rhs: Vector3<T>) -> Vector3<T> {
        self.act(&rhs)
    }
}

/// Serialised as `{"quat_wxyz": [w, x, y, z]}`, the sign as stored (`w`
/// may be negative), so that round trips are bit-exact.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct SO3Repr<T> {
    pub quat_wxyz: [T; 4],
}

impl<T: Real + Serialize> Serialize for SO3<T> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        SO3Repr {
            quat_wxyz: self.stored_wxyz(),
        }
        .serialize(s)
    }
}

impl<'de, T: Real + Deserialize<'de>> Deserialize<'de> for SO3<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let r = SO3Repr::<T>::deserialize(d)?;
        SO3::from_stored_wxyz(r.quat_wxyz).map_err(serde::de::Error::custom)
    }
}
