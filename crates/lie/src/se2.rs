//! SE(2), rigid planar transformations. Tangent `(rho_x, rho_y, theta)`,
//! translation first (the same order as GTSAM's `Pose2`).

use nalgebra::{Matrix2, Matrix3, SMatrix, Vector2, Vector3};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::error::LieError;
use crate::real::{Real, one_minus_cos_over_t2, sinc, t_minus_sin_over_t3, to_f64};
use crate::so2::{SO2, generator};
use crate::traits::{Action, LieGroup};

/// A rigid planar transformation `p -> R p + t`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SE2<T: Real> {
    rotation: SO2<T>,
    translation: Vector2<T>,
}

/// `V(theta) = [[sin/t, -(1-cos)/t], [(1-cos)/t, sin/t]]`, with
/// `exp(rho, theta).t = V rho`.
fn v_matrix<T: Real>(theta: T) -> Matrix2<T> {
    let s = sinc(theta);
    let a = one_minus_cos_over_t2(theta) * theta;
    Matrix2::new(s, -a, a, s)
}

/// Assembles `[[a, b], [0, 1]]`.
fn blocks3<T: Real>(a: &Matrix2<T>, b: &Vector2<T>) -> Matrix3<T> {
    Matrix3::new(
        a[(0, 0)],
        a[(0, 1)],
        b.x,
        a[(1, 0)],
        a[(1, 1)],
        b.y,
        T::zero(),
        T::zero(),
        T::one(),
    )
}

/// Inverse of `[[a, b], [0, 1]]`: `[[a^-1, -a^-1 b], [0, 1]]`.
fn blocks3_inverse<T: Real>(a: &Matrix2<T>, b: &Vector2<T>) -> Matrix3<T> {
    let det = a.determinant();
    let ai = Matrix2::new(a[(1, 1)], -a[(0, 1)], -a[(1, 0)], a[(0, 0)]) / det;
    blocks3(&ai, &(-ai * b))
}

impl<T: Real> SE2<T> {
    /// From a rotation and a translation.
    pub fn from_parts(rotation: SO2<T>, translation: Vector2<T>) -> Self {
        Self {
            rotation,
            translation,
        }
    }

    /// From `x`, `y` and the heading `theta` (g2o's `VERTEX_SE2` order).
    pub fn new(x: T, y: T, theta: T) -> Self {
        Self::from_parts(SO2::from_angle(theta), Vector2::new(x, y))
    }

    /// The rotation part.
    pub fn rotation(&self) -> &SO2<T> {
        &self.rotation
    }

    /// The translation part.
    pub fn translation(&self) -> &Vector2<T> {
        &self.translation
    }

    /// Heading angle in `(-pi, pi]`.
    pub fn angle(&self) -> T {
        self.rotation.angle()
    }

    /// From a 3x3 homogeneous matrix, checked (rotation block orthonormal
    /// to 1e-5 with positive determinant, last row `[0 0 1]`).
    pub fn from_matrix3(m: &Matrix3<T>) -> Result<Self, LieError> {
        if !m.iter().all(|v| v.is_finite()) {
            return Err(LieError::NonFinite {
                what: "pose matrix",
            });
        }
        let row: Vec<f64> = (0..3).map(|j| to_f64(m[(2, j)])).collect();
        if row
            .iter()
            .zip([0.0, 0.0, 1.0])
            .any(|(a, b)| (a - b).abs() > 1e-9)
        {
            return Err(LieError::NotHomogeneous {
                row,
                expected: "[0, 0, 1]",
            });
        }
        let r: Matrix2<T> = m.fixed_view::<2, 2>(0, 0).into();
        let ortho = to_f64((r.transpose() * r - Matrix2::identity()).norm());
        let det = to_f64(r.determinant());
        let tolerance = crate::so3::ROTATION_TOLERANCE;
        if ortho > tolerance || det <= 0.0 {
            return Err(LieError::NotARotation {
                orthogonality_error: ortho,
                tolerance,
                determinant: det,
            });
        }
        Ok(Self::from_parts(
            SO2::from_cos_sin(r[(0, 0)], r[(1, 0)])?,
            m.fixed_view::<2, 1>(0, 2).into(),
        ))
    }

    /// 3x3 homogeneous matrix.
    pub fn to_matrix3(&self) -> Matrix3<T> {
        blocks3(&self.rotation.matrix(), &self.translation)
    }

    /// Converts the scalar type.
    pub fn cast<U: Real>(&self) -> SE2<U> {
        SE2::from_parts(
            self.rotation.cast(),
            self.translation.map(crate::real::convert),
        )
    }

    /// Right Jacobian (right perturbation), closed form:
    /// `[[sin/t, (1-cos)/t, (t - sin)/t^2 rho_x - (1-cos)/t^2 rho_y],
    ///   [-(1-cos)/t, sin/t, (1-cos)/t^2 rho_x + (t - sin)/t^2 rho_y], [0, 0, 1]]`.
    pub fn right_jacobian(xi: &Vector3<T>) -> Matrix3<T> {
        let (rho, theta) = (Vector2::new(xi.x, xi.y), xi.z);
        let (s, a, b) = coeffs(theta);
        blocks3(
            &Matrix2::new(s, a * theta, -a * theta, s),
            &Vector2::new(b * rho.x - a * rho.y, a * rho.x + b * rho.y),
        )
    }

    /// Left Jacobian (left perturbation): `Jl(xi) = Jr(-xi)`.
    pub fn left_jacobian(xi: &Vector3<T>) -> Matrix3<T> {
        Self::right_jacobian(&(-xi))
    }

    /// Inverse right Jacobian, by the 2x2 block inverse.
    pub fn right_jacobian_inverse(xi: &Vector3<T>) -> Matrix3<T> {
        let j = Self::right_jacobian(xi);
        blocks3_inverse(
            &j.fixed_view::<2, 2>(0, 0).into(),
            &j.fixed_view::<2, 1>(0, 2).into(),
        )
    }
}

/// `(sin t / t, (1 - cos t) / t^2, (t - sin t) / t^2)`.
fn coeffs<T: Real>(theta: T) -> (T, T, T) {
    (
        sinc(theta),
        one_minus_cos_over_t2(theta),
        t_minus_sin_over_t3(theta) * theta,
    )
}

impl<T: Real> LieGroup<3> for SE2<T> {
    type Scalar = T;
    type Matrix = Matrix3<T>;

    fn identity() -> Self {
        Self::from_parts(SO2::identity(), Vector2::zeros())
    }
    /// `exp(rho, theta) = (Exp(theta), V(theta) rho)`.
    fn exp(xi: &Vector3<T>) -> Self {
        Self::from_parts(
            SO2::from_angle(xi.z),
            v_matrix(xi.z) * Vector2::new(xi.x, xi.y),
        )
    }
    fn log(&self) -> Vector3<T> {
        let theta = self.rotation.angle();
        let v = v_matrix(theta);
        // V = [[s, -a], [a, s]] has inverse [[s, a], [-a, s]] / (s^2 + a^2).
        let (s, a) = (v[(0, 0)], v[(1, 0)]);
        let t = self.translation;
        let d = s * s + a * a;
        Vector3::new((s * t.x + a * t.y) / d, (-a * t.x + s * t.y) / d, theta)
    }
    fn compose(&self, other: &Self) -> Self {
        Self::from_parts(
            self.rotation * other.rotation,
            self.rotation.act(&other.translation) + self.translation,
        )
    }
    fn inverse(&self) -> Self {
        let r_inv = self.rotation.inverse();
        Self::from_parts(r_inv, -r_inv.act(&self.translation))
    }
    /// `[[R, (t_y, -t_x)], [0, 1]]`.
    fn adjoint(&self) -> Matrix3<T> {
        let t = self.translation;
        blocks3(&self.rotation.matrix(), &Vector2::new(t.y, -t.x))
    }
    /// `[[theta G, (rho_y, -rho_x)], [0, 0]]`.
    fn ad(xi: &Vector3<T>) -> Matrix3<T> {
        let mut m = blocks3(&(generator::<T>() * xi.z), &Vector2::new(xi.y, -xi.x));
        m[(2, 2)] = T::zero();
        m
    }
    fn hat(xi: &Vector3<T>) -> Matrix3<T> {
        let mut m = blocks3(&(generator::<T>() * xi.z), &Vector2::new(xi.x, xi.y));
        m[(2, 2)] = T::zero();
        m
    }
    fn vee(m: &Matrix3<T>) -> Vector3<T> {
        Vector3::new(m[(0, 2)], m[(1, 2)], m[(1, 0)])
    }
    fn to_matrix(&self) -> Matrix3<T> {
        self.to_matrix3()
    }
    fn is_finite(&self) -> bool {
        self.rotation.is_finite() && self.translation.iter().all(|v| v.is_finite())
    }
    fn right_jacobian(xi: &Vector3<T>) -> Matrix3<T> {
        SE2::right_jacobian(xi)
    }
    fn right_jacobian_inverse(xi: &Vector3<T>) -> Matrix3<T> {
        SE2::right_jacobian_inverse(xi)
    }
}

impl<T: Real> Action<3, 2> for SE2<T> {
    fn act(&self, p: &Vector2<T>) -> Vector2<T> {
        self.rotation.act(p) + self.translation
    }
    fn act_jacobian_point(&self, _p: &Vector2<T>) -> Matrix2<T> {
        self.rotation.matrix()
    }
    /// `[R, R G p]`.
    fn act_jacobian_right(&self, p: &Vector2<T>) -> SMatrix<T, 2, 3> {
        let r = self.rotation.matrix();
        let d = r * generator() * p;
        SMatrix::<T, 2, 3>::new(r[(0, 0)], r[(0, 1)], d.x, r[(1, 0)], r[(1, 1)], d.y)
    }
    /// `[I, G (R p + t)]`.
    fn act_jacobian_left(&self, p: &Vector2<T>) -> SMatrix<T, 2, 3> {
        let d = generator() * self.act(p);
        SMatrix::<T, 2, 3>::new(T::one(), T::zero(), d.x, T::zero(), T::one(), d.y)
    }
}

impl<T: Real> std::ops::Mul for SE2<T> {
    type Output = SE2<T>;
    fn mul(self, rhs: SE2<T>) -> SE2<T> {
        self.compose(&rhs)
    }
}

impl<T: Real> std::ops::Mul<Vector2<T>> for SE2<T> {
    type Output = Vector2<T>;
    fn mul(self, rhs: Vector2<T>) -> Vector2<T> {
        self.act(&rhs)
    }
}

/// Serialised as `{"x": .., "y": .., "theta": ..}`.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SE2Repr<T> {
    x: T,
    y: T,
    theta: T,
}

impl<T: Real + Serialize> Serialize for SE2<T> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        SE2Repr {
            x: self.translation.x,
            y: self.translation.y,
            theta: self.angle(),
        }
        .serialize(s)
    }
}

impl<'de, T: Real + Deserialize<'de>> Deserialize<'de> for SE2<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let r = SE2Repr::<T>::deserialize(d)?;
        if !(r.x.is_finite() && r.y.is_finite() && r.theta.is_finite()) {
            return Err(serde::de::Error::custom(LieError::NonFinite {
                what: "SE2 pose",
            }));
        }
        Ok(SE2::new(r.x, r.y, r.theta))
    }
}
