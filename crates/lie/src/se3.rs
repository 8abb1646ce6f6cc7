//! SE(3), rigid 3D transformations. Tangent `xi = (rho, phi)`, translation
//! first.

use nalgebra::{Matrix3, Matrix4, Matrix6, SMatrix, Vector3, Vector6};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::error::LieError;
use crate::real::{Real, c, se3_q_coeff2, se3_q_coeff3, t_minus_sin_over_t3, to_f64};
use crate::so3::{ROTATION_TOLERANCE, SO3, skew};
use crate::traits::{Action, LieGroup};

/// A rigid transformation `p -> R p + t`, named `a_from_b` by what it maps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SE3<T: Real> {
    rotation: SO3<T>,
    translation: Vector3<T>,
}

/// Assembles `[[a, b], [c, d]]` from 3x3 blocks.
pub(crate) fn blocks6<T: Real>(
    a: &Matrix3<T>,
    b: &Matrix3<T>,
    c: &Matrix3<T>,
    d: &Matrix3<T>,
) -> Matrix6<T> {
    let mut m = Matrix6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(a);
    m.fixed_view_mut::<3, 3>(0, 3).copy_from(b);
    m.fixed_view_mut::<3, 3>(3, 0).copy_from(c);
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(d);
    m
}

/// Splits `(rho, phi)`.
#[inline]
fn split<T: Real>(xi: &Vector6<T>) -> (Vector3<T>, Vector3<T>) {
    (xi.fixed_rows::<3>(0).into(), xi.fixed_rows::<3>(3).into())
}

/// Barfoot's `Q(rho, phi)`, the off-diagonal block of the SE(3) left
/// Jacobian `Jl = [[Jl(phi), Q], [0, Jl(phi)]]`:
///
/// `Q = [rho]x / 2 + b (P R + R P + P R P) + c (P P R + R P P - 3 P R P)
///      + e (P R P P + P P R P)`, `P = [phi]x`, `R = [rho]x`,
///
/// evaluated with `[a]x [b]x = b a^T - (a.b) I`, which reduces the products
/// to outer products: with `d = phi.rho` and `w = phi x rho`,
/// `P R + R P + P R P = rho phi^T + phi rho^T - 2 d I - d P`,
/// `P P R + R P P - 3 P R P = w phi^T - phi w^T + d P`,
/// `P R P P + P P R P = -2 d P^2`.
pub(crate) fn q_block<T: Real>(rho: &Vector3<T>, phi: &Vector3<T>) -> Matrix3<T> {
    let theta = phi.norm();
    let p = skew(phi);
    let d = phi.dot(rho);
    let w = phi.cross(rho);
    let id = Matrix3::<T>::identity();
    let t1 = rho * phi.transpose() + phi * rho.transpose() - id * (d * c::<T>(2.0)) - p * d;
    let t2 = w * phi.transpose() - phi * w.transpose() + p * d;
    let t3 = p * p * (-d * c::<T>(2.0));
    skew(rho) * c::<T>(0.5)
        + t1 * t_minus_sin_over_t3(theta)
        + t2 * se3_q_coeff2(theta)
        + t3 * se3_q_coeff3(theta)
}

impl<T: Real> SE3<T> {
    /// From a rotation and a translation.
    pub fn from_parts(rotation: SO3<T>, translation: Vector3<T>) -> Self {
        Self {
            rotation,
            translation,
        }
    }

    /// Pure translation.
    pub fn from_translation(translation: Vector3<T>) -> Self {
        Self::from_parts(SO3::identity(), translation)
    }

    /// Pure rotation.
    pub fn from_rotation(rotation: SO3<T>) -> Self {
        Self::from_parts(rotation, Vector3::zeros())
    }

    /// The rotation part.
    pub fn rotation(&self) -> &SO3<T> {
        &self.rotation
    }

    /// The translation part.
    pub fn translation(&self) -> &Vector3<T> {
        &self.translation
    }

    /// From a 4x4 homogeneous matrix, checked: the rotation block as in
    /// [`SO3::from_matrix`], the translation finite, the last row
    /// `[0 0 0 1]` (to 1e-9).
    pub fn from_matrix4(m: &Matrix4<T>) -> Result<Self, LieError> {
        Self::from_matrix4_with_tolerance(m, ROTATION_TOLERANCE)
    }

    /// [`from_matrix4`](Self::from_matrix4) with an explicit orthogonality
    /// tolerance for the rotation block.
    pub fn from_matrix4_with_tolerance(m: &Matrix4<T>, tolerance: f64) -> Result<Self, LieError> {
        if !m.iter().all(|v| v.is_finite()) {
            return Err(LieError::NonFinite {
                what: "pose matrix",
            });
        }
        let row: Vec<f64> = (0..4).map(|j| to_f64(m[(3, j)])).collect();
        let expect = [0.0, 0.0, 0.0, 1.0];
        if row.iter().zip(expect).any(|(a, b)| (a - b).abs() > 1e-9) {
            return Err(LieError::NotHomogeneous {
                row,
                expected: "[0, 0, 0, 1]",
            });
        }
        let r: Matrix3<T> = m.fixed_view::<3, 3>(0, 0).into();
        Ok(Self::from_parts(
            SO3::from_matrix_with_tolerance(&r, tolerance)?,
            m.fixed_view::<3, 1>(0, 3).into(),
        ))
    }

    /// 4x4 homogeneous matrix `[[R, t], [0, 1]]`.
    pub fn to_matrix4(&self) -> Matrix4<T> {
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&self.rotation.matrix());
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.translation);
        m
    }

    /// Rotational geodesic distance to `other` in radians, `[0, pi]`.
    pub fn rotation_distance(&self, other: &Self) -> T {
        self.rotation.geodesic_distance(&other.rotation)
    }

    /// Converts the scalar type.
    pub fn cast<U: Real>(&self) -> SE3<U> {
        SE3::from_parts(
            self.rotation.cast(),
            self.translation.map(crate::real::convert),
        )
    }

    /// Right Jacobian (right perturbation), closed form:
    /// `Jr(xi) = [[Jr(phi), Q(-rho, -phi)], [0, Jr(phi)]]`.
    pub fn right_jacobian(xi: &Vector6<T>) -> Matrix6<T> {
        Self::left_jacobian(&(-xi))
    }

    /// Left Jacobian (left perturbation), closed form (Barfoot):
    /// `Jl(xi) = [[Jl(phi), Q(rho, phi)], [0, Jl(phi)]]`.
    pub fn left_jacobian(xi: &Vector6<T>) -> Matrix6<T> {
        let (rho, phi) = split(xi);
        let j = SO3::left_jacobian(&phi);
        blocks6(&j, &q_block(&rho, &phi), &Matrix3::zeros(), &j)
    }

    /// Inverse right Jacobian: `Jr^-1(xi) = Jl^-1(-xi)`.
    pub fn right_jacobian_inverse(xi: &Vector6<T>) -> Matrix6<T> {
        Self::left_jacobian_inverse(&(-xi))
    }

    /// Inverse left Jacobian, closed form:
    /// `[[Jl^-1(phi), -Jl^-1 Q Jl^-1], [0, Jl^-1(phi)]]`.
    pub fn left_jacobian_inverse(xi: &Vector6<T>) -> Matrix6<T> {
        let (rho, phi) = split(xi);
        let ji = SO3::left_jacobian_inverse(&phi);
        let q = q_block(&rho, &phi);
        blocks6(&ji, &(-ji * q * ji), &Matrix3::zeros(), &ji)
    }
}

impl<T: Real> LieGroup<6> for SE3<T> {
    type Scalar = T;
    type Matrix = Matrix4<T>;

    fn identity() -> Self {
        Self::from_parts(SO3::identity(), Vector3::zeros())
    }
    /// `exp(rho, phi) = (Exp(phi), Jl(phi) rho)`.
    fn exp(xi: &Vector6<T>) -> Self {
        let (rho, phi) = split(xi);
        Self::from_parts(SO3::exp(&phi), SO3::left_jacobian(&phi) * rho)
    }
    fn log(&self) -> Vector6<T> {
        let phi = self.rotation.log();
        let rho = SO3::left_jacobian_inverse(&phi) * self.translation;
        Vector6::new(rho.x, rho.y, rho.z, phi.x, phi.y, phi.z)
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
    /// `[[R, [t]x R], [0, R]]`.
    fn adjoint(&self) -> Matrix6<T> {
        let r = self.rotation.matrix();
        blocks6(&r, &(skew(&self.translation) * r), &Matrix3::zeros(), &r)
    }
    /// `[[[phi]x, [rho]x], [0, [phi]x]]`.
    fn ad(xi: &Vector6<T>) -> Matrix6<T> {
        let (rho, phi) = split(xi);
        let px = skew(&phi);
        blocks6(&px, &skew(&rho), &Matrix3::zeros(), &px)
    }
    fn hat(xi: &Vector6<T>) -> Matrix4<T> {
        let (rho, phi) = split(xi);
        let mut m = Matrix4::zeros();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&skew(&phi));
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&rho);
        m
    }
    fn vee(m: &Matrix4<T>) -> Vector6<T> {
        Vector6::new(
            m[(0, 3)],
            m[(1, 3)],
            m[(2, 3)],
            m[(2, 1)],
            m[(0, 2)],
            m[(1, 0)],
        )
    }
    fn to_matrix(&self) -> Matrix4<T> {
        self.to_matrix4()
    }
    fn is_finite(&self) -> bool {
        self.rotation.is_finite() && self.translation.iter().all(|v| v.is_finite())
    }
    fn right_jacobian(xi: &Vector6<T>) -> Matrix6<T> {
        SE3::right_jacobian(xi)
    }
    fn left_jacobian(xi: &Vector6<T>) -> Matrix6<T> {
        SE3::left_jacobian(xi)
    }
    fn right_jacobian_inverse(xi: &Vector6<T>) -> Matrix6<T> {
        SE3::right_jacobian_inverse(xi)
    }
    fn left_jacobian_inverse(xi: &Vector6<T>) -> Matrix6<T> {
        SE3::left_jacobian_inverse(xi)
    }
}

impl<T: Real> Action<6, 3> for SE3<T> {
    fn act(&self, p: &Vector3<T>) -> Vector3<T> {
        self.rotation.act(p) + self.translation
    }
    fn act_jacobian_point(&self, _p: &Vector3<T>) -> Matrix3<T> {
        self.rotation.matrix()
    }
    /// `[R, -R [p]x]`.
    fn act_jacobian_right(&self, p: &Vector3<T>) -> SMatrix<T, 3, 6> {
        let r = self.rotation.matrix();
        let mut j = SMatrix::<T, 3, 6>::zeros();
        j.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
        j.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-r * skew(p)));
        j
    }
    /// `[I, -[R p + t]x]`.
    fn act_jacobian_left(&self, p: &Vector3<T>) -> SMatrix<T, 3, 6> {
        let mut j = SMatrix::<T, 3, 6>::zeros();
        j.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&Matrix3::identity());
        j.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&(-skew(&self.act(p))));
        j
    }
}

impl<T: Real> std::ops::Mul for SE3<T> {
    type Output = SE3<T>;
    fn mul(self, rhs: SE3<T>) -> SE3<T> {
        self.compose(&rhs)
    }
}

impl<T: Real> std::ops::Mul<Vector3<T>> for SE3<T> {
    type Output = Vector3<T>;
    fn mul(self, rhs: Vector3<T>) -> Vector3<T> {
        self.act(&rhs)
    }
}

/// Serialised (the quaternion's sign as stored, for bit-exact round
/// trips) as `{"quat_wxyz": [w, x, y, z], "translation": [x, y, z]}`.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SE3Repr<T> {
    quat_wxyz: [T; 4],
    translation: [T; 3],
}

impl<T: Real + Serialize> Serialize for SE3<T> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let t = self.translation;
        SE3Repr {
            quat_wxyz: self.rotation.stored_wxyz(),
            translation: [t.x, t.y, t.z],
        }
        .serialize(s)
    }
}

impl<'de, T: Real + Deserialize<'de>> Deserialize<'de> for SE3<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let r = SE3Repr::<T>::deserialize(d)?;
        let rotation = SO3::from_stored_wxyz(r.quat_wxyz).map_err(serde::de::Error::custom)?;
        if !r.translation.iter().all(|v| v.is_finite()) {
            return Err(serde::de::Error::custom(LieError::NonFinite {
                what: "translation",
            }));
        }
        Ok(SE3::from_parts(rotation, Vector3::from(r.translation)))
    }
}
