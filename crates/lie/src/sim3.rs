//! Sim(3), 3D similarity transformations `p -> s R p + t`. Tangent
//! `(rho, phi, sigma)` with scale `s = exp(sigma)`.

use nalgebra::{Matrix3, Matrix4, SMatrix, SVector, Vector3};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::error::LieError;
use crate::real::{Real, c, moment, one_minus_cos_over_t2, to_f64};
use crate::so3::{ROTATION_TOLERANCE, SO3, skew};
use crate::traits::{Action, LieGroup};

/// 7-vector `(rho, phi, sigma)`.
pub type Sim3Tangent<T> = SVector<T, 7>;

/// A similarity transformation `p -> s R p + t` (`s > 0`).
///
/// The structure graph's per-edge `world_from_edge` is one of these: it
/// maps a pair prior's up-to-scale pointmap into the object frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sim3<T: Real> {
    rotation: SO3<T>,
    translation: Vector3<T>,
    scale: T,
}

/// Angle below which `W(phi, sigma)` uses its series in `theta`
/// (truncation `theta^6 / 40320` below 1e-16 in f64, 1e-7 in f32).
fn w_threshold<T: Real>() -> T {
    if T::default_epsilon() < c(1e-10) {
        c(0.01)
    } else {
        c(0.4)
    }
}

/// `W(phi, sigma) = integral_0^1 e^(sigma tau) Exp(tau phi) d tau`, the
/// matrix with `exp(rho, phi, sigma).t = W rho`. Written as
/// `A I + B [phi]x + C [phi]x^2`; robust as theta -> 0, sigma -> 0 and
/// both at once.
pub(crate) fn w_matrix<T: Real>(phi: &Vector3<T>, sigma: T) -> Matrix3<T> {
    let theta = phi.norm();
    let px = skew(phi);
    let a = moment(sigma, 0);
    let (b, cc) = if theta < w_threshold() {
        let t2 = theta * theta;
        (
            moment(sigma, 1) - t2 * moment(sigma, 3) / c(6.0)
                + t2 * t2 * moment(sigma, 5) / c(120.0),
            moment(sigma, 2) / c(2.0) - t2 * moment(sigma, 4) / c(24.0)
                + t2 * t2 * moment(sigma, 6) / c(720.0),
        )
    } else {
        // integral_0^1 e^((sigma + i theta) tau) d tau = (e^(sigma + i theta) - 1) / (sigma + i theta)
        let es = sigma.exp();
        let (s, _) = theta.sin_cos();
        // e^sigma cos(theta) - 1, without cancellation
        let ecm1 = sigma * a - es * one_minus_cos_over_t2(theta) * theta * theta;
        let den = sigma * sigma + theta * theta;
        let c_int = (ecm1 * sigma + es * s * theta) / den;
        let s_int = (es * s * sigma - ecm1 * theta) / den;
        (s_int / theta, (a - c_int) / (theta * theta))
    };
    Matrix3::identity() * a + px * b + px * px * cc
}

impl<T: Real> Sim3<T> {
    /// From rotation, translation and scale; the scale must be positive and
    /// finite.
    pub fn new(rotation: SO3<T>, translation: Vector3<T>, scale: T) -> Result<Self, LieError> {
        if !(scale.is_finite() && scale > T::zero()) {
            return Err(LieError::InvalidScale(to_f64(scale)));
        }
        Ok(Self {
            rotation,
            translation,
            scale,
        })
    }

    /// From a rigid transformation and a scale: `p -> s R p + t`.
    pub fn from_se3(pose: &crate::SE3<T>, scale: T) -> Result<Self, LieError> {
        Self::new(*pose.rotation(), *pose.translation(), scale)
    }

    /// The rotation part.
    pub fn rotation(&self) -> &SO3<T> {
        &self.rotation
    }

    /// The translation part `t`.
    pub fn translation(&self) -> &Vector3<T> {
        &self.translation
    }

    /// The scale `s`.
    pub fn scale(&self) -> T {
        self.scale
    }

    /// `sigma = ln s`.
    pub fn log_scale(&self) -> T {
        self.scale.ln()
    }

    /// 4x4 matrix `[[s R, t], [0, 1]]`.
    pub fn to_matrix4(&self) -> Matrix4<T> {
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(self.rotation.matrix() * self.scale));
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.translation);
        m
    }

    /// From `[[s R, t], [0, 1]]`: `s = det(sR)^(1/3)`, then `R` checked as
    /// in [`SO3::from_matrix`].
    pub fn from_matrix4(m: &Matrix4<T>) -> Result<Self, LieError> {
        if !m.iter().all(|v| v.is_finite()) {
            return Err(LieError::NonFinite {
                what: "similarity matrix",
            });
        }
        let row: Vec<f64> = (0..4).map(|j| to_f64(m[(3, j)])).collect();
        if row
            .iter()
            .zip([0.0, 0.0, 0.0, 1.0])
            .any(|(a, b)| (a - b).abs() > 1e-9)
        {
            return Err(LieError::NotHomogeneous {
                row,
                expected: "[0, 0, 0, 1]",
            });
        }
        let sr: Matrix3<T> = m.fixed_view::<3, 3>(0, 0).into();
        let det = sr.determinant();
        if det <= T::zero() {
            return Err(LieError::InvalidScale(to_f64(det)));
        }
        let s = det.cbrt();
        let r = SO3::from_matrix_with_tolerance(&(sr / s), ROTATION_TOLERANCE)?;
        Self::new(r, m.fixed_view::<3, 1>(0, 3).into(), s)
    }

    /// GTSAM's `Similarity3::matrix()` layout `[[R, t_g], [0, 1/s]]`, which
    /// acts as `p -> s (R p + t_g)`; hence `t_g = t / s`.
    pub fn to_gtsam_matrix(&self) -> Matrix4<T> {
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&self.rotation.matrix());
        m.fixed_view_mut::<3, 1>(0, 3)
            .copy_from(&(self.translation / self.scale));
        m[(3, 3)] = T::one() / self.scale;
        m
    }

    /// Inverse of [`to_gtsam_matrix`](Self::to_gtsam_matrix).
    pub fn from_gtsam_matrix(m: &Matrix4<T>) -> Result<Self, LieError> {
        if !m.iter().all(|v| v.is_finite()) {
            return Err(LieError::NonFinite {
                what: "similarity matrix",
            });
        }
        let row: Vec<f64> = (0..3).map(|j| to_f64(m[(3, j)])).collect();
        if row.iter().any(|a| a.abs() > 1e-9) {
            return Err(LieError::NotHomogeneous {
                row: (0..4).map(|j| to_f64(m[(3, j)])).collect(),
                expected: "[0, 0, 0, 1/s]",
            });
        }
        let inv_s = m[(3, 3)];
        if inv_s <= T::zero() {
            return Err(LieError::InvalidScale(1.0 / to_f64(inv_s)));
        }
        let s = T::one() / inv_s;
        let r: Matrix3<T> = m.fixed_view::<3, 3>(0, 0).into();
        let t: Vector3<T> = m.fixed_view::<3, 1>(0, 3).into();
        Self::new(SO3::from_matrix(&r)?, t * s, s)
    }

    /// Rotational geodesic distance to `other` in radians, `[0, pi]`.
    pub fn rotation_distance(&self, other: &Self) -> T {
        self.rotation.geodesic_distance(&other.rotation)
    }

    /// Converts the scalar type.
    pub fn cast<U: Real>(&self) -> Sim3<U> {
        Sim3 {
            rotation: self.rotation.cast(),
            translation: self.translation.map(crate::real::convert),
            scale: crate::real::convert(self.scale),
        }
    }
}

#[inline]
fn split<T: Real>(xi: &Sim3Tangent<T>) -> (Vector3<T>, Vector3<T>, T) {
    (
        xi.fixed_rows::<3>(0).into(),
        xi.fixed_rows::<3>(3).into(),
        xi[6],
    )
}

impl<T: Real> LieGroup<7> for Sim3<T> {
    type Scalar = T;
    type Matrix = Matrix4<T>;

    fn identity() -> Self {
        Self {
            rotation: SO3::identity(),
            translation: Vector3::zeros(),
            scale: T::one(),
        }
    }
    /// `exp(rho, phi, sigma) = (Exp(phi), W(phi, sigma) rho, e^sigma)`.
    fn exp(xi: &Sim3Tangent<T>) -> Self {
        let (rho, phi, sigma) = split(xi);
        Self {
            rotation: SO3::exp(&phi),
            translation: w_matrix(&phi, sigma) * rho,
            scale: sigma.exp(),
        }
    }
    fn log(&self) -> Sim3Tangent<T> {
        let phi = self.rotation.log();
        let sigma = self.scale.ln();
        let w = w_matrix(&phi, sigma);
        // W is invertible for rotation angles below 2 pi.
        let rho = w
            .lu()
            .solve(&self.translation)
            .unwrap_or_else(|| Vector3::from_element(c::<T>(f64::NAN)));
        let mut xi = Sim3Tangent::zeros();
        xi.fixed_rows_mut::<3>(0).copy_from(&rho);
        xi.fixed_rows_mut::<3>(3).copy_from(&phi);
        xi[6] = sigma;
        xi
    }
    fn compose(&self, other: &Self) -> Self {
        Self {
            rotation: self.rotation * other.rotation,
            translation: self.rotation.act(&other.translation) * self.scale + self.translation,
            scale: self.scale * other.scale,
        }
    }
    fn inverse(&self) -> Self {
        let r_inv = self.rotation.inverse();
        let inv_s = T::one() / self.scale;
        Self {
            rotation: r_inv,
            translation: -r_inv.act(&self.translation) * inv_s,
            scale: inv_s,
        }
    }
    /// `[[s R, [t]x R, -t], [0, R, 0], [0, 0, 1]]`.
    fn adjoint(&self) -> SMatrix<T, 7, 7> {
        let r = self.rotation.matrix();
        let mut m = SMatrix::<T, 7, 7>::zeros();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&(r * self.scale));
        m.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&(skew(&self.translation) * r));
        m.fixed_view_mut::<3, 1>(0, 6)
            .copy_from(&(-self.translation));
        m.fixed_view_mut::<3, 3>(3, 3).copy_from(&r);
        m[(6, 6)] = T::one();
        m
    }
    /// `[[[phi]x + sigma I, [rho]x, -rho], [0, [phi]x, 0], [0, 0, 0]]`.
    fn ad(xi: &Sim3Tangent<T>) -> SMatrix<T, 7, 7> {
        let (rho, phi, sigma) = split(xi);
        let px = skew(&phi);
        let mut m = SMatrix::<T, 7, 7>::zeros();
        m.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(px + Matrix3::identity() * sigma));
        m.fixed_view_mut::<3, 3>(0, 3).copy_from(&skew(&rho));
        m.fixed_view_mut::<3, 1>(0, 6).copy_from(&(-rho));
        m.fixed_view_mut::<3, 3>(3, 3).copy_from(&px);
        m
    }
    /// `[[sigma I + [phi]x, rho], [0, 0]]`.
    fn hat(xi: &Sim3Tangent<T>) -> Matrix4<T> {
        let (rho, phi, sigma) = split(xi);
        let mut m = Matrix4::zeros();
        m.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(skew(&phi) + Matrix3::identity() * sigma));
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&rho);
        m
    }
    fn vee(m: &Matrix4<T>) -> Sim3Tangent<T> {
        let half = c::<T>(0.5);
        let mut xi = Sim3Tangent::zeros();
        xi[0] = m[(0, 3)];
        xi[1] = m[(1, 3)];
        xi[2] = m[(2, 3)];
        xi[3] = (m[(2, 1)] - m[(1, 2)]) * half;
        xi[4] = (m[(0, 2)] - m[(2, 0)]) * half;
        xi[5] = (m[(1, 0)] - m[(0, 1)]) * half;
        xi[6] = (m[(0, 0)] + m[(1, 1)] + m[(2, 2)]) / c(3.0);
        xi
    }
    fn to_matrix(&self) -> Matrix4<T> {
        self.to_matrix4()
    }
    fn is_finite(&self) -> bool {
        self.rotation.is_finite()
            && self.translation.iter().all(|v| v.is_finite())
            && self.scale.is_finite()
    }
}

impl<T: Real> Action<7, 3> for Sim3<T> {
    fn act(&self, p: &Vector3<T>) -> Vector3<T> {
        self.rotation.act(p) * self.scale + self.translation
    }
    fn act_jacobian_point(&self, _p: &Vector3<T>) -> Matrix3<T> {
        self.rotation.matrix() * self.scale
    }
    /// `[s R, -s R [p]x, s R p]`.
    fn act_jacobian_right(&self, p: &Vector3<T>) -> SMatrix<T, 3, 7> {
        let sr = self.rotation.matrix() * self.scale;
        let mut j = SMatrix::<T, 3, 7>::zeros();
        j.fixed_view_mut::<3, 3>(0, 0).copy_from(&sr);
        j.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-sr * skew(p)));
        j.fixed_view_mut::<3, 1>(0, 6).copy_from(&(sr * p));
        j
    }
    /// `[I, -[y]x, y]` with `y = s R p + t`.
    fn act_jacobian_left(&self, p: &Vector3<T>) -> SMatrix<T, 3, 7> {
        let y = self.act(p);
        let mut j = SMatrix::<T, 3, 7>::zeros();
        j.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&Matrix3::identity());
        j.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-skew(&y)));
        j.fixed_view_mut::<3, 1>(0, 6).copy_from(&y);
        j
    }
}

impl<T: Real> std::ops::Mul for Sim3<T> {
    type Output = Sim3<T>;
    fn mul(self, rhs: Sim3<T>) -> Sim3<T> {
        self.compose(&rhs)
    }
}

impl<T: Real> std::ops::Mul<Vector3<T>> for Sim3<T> {
    type Output = Vector3<T>;
    fn mul(self, rhs: Vector3<T>) -> Vector3<T> {
        self.act(&rhs)
    }
}

/// Serialised as `{"quat_wxyz": [..], "translation": [..], "scale": s}`.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Sim3Repr<T> {
    quat_wxyz: [T; 4],
    translation: [T; 3],
    scale: T,
}

impl<T: Real + Serialize> Serialize for Sim3<T> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let t = self.translation;
        Sim3Repr {
            quat_wxyz: self.rotation.stored_wxyz(),
            translation: [t.x, t.y, t.z],
            scale: self.scale,
        }
        .serialize(s)
    }
}

impl<'de, T: Real + Deserialize<'de>> Deserialize<'de> for Sim3<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let r = Sim3Repr::<T>::deserialize(d)?;
        let rotation = SO3::from_stored_wxyz(r.quat_wxyz).map_err(serde::de::Error::custom)?;
        if !r.translation.iter().all(|v| v.is_finite()) {
            return Err(serde::de::Error::custom(LieError::NonFinite {
                what: "translation",
            }));
        }
        Sim3::new(rotation, Vector3::from(r.translation), r.scale).map_err(serde::de::Error::custom)
    }
}
