//! The group traits every type in this crate implements.

use nalgebra::{SMatrix, SVector};

use crate::matfun::phi;
use crate::real::Real;

/// A matrix Lie group with an `N`-dimensional tangent space.
///
/// Conventions (see the crate docs): tangent vectors put translation before
/// rotation (SE(3): `(rho, phi)`, Sim(3): `(rho, phi, sigma)`);
/// `exp`/`log` are the true group exponential and logarithm (not a
/// retraction); Jacobians are named by the side of the perturbation:
///
/// * right Jacobian `Jr(xi)`: `exp(xi + d) ~= exp(xi) * exp(Jr(xi) d)`;
/// * left Jacobian `Jl(xi)`: `exp(xi + d) ~= exp(Jl(xi) d) * exp(xi)`;
/// * adjoint `Ad(X)`: `X * exp(d) = exp(Ad(X) d) * X`.
pub trait LieGroup<const N: usize>: Copy + std::fmt::Debug + Sized {
    /// Scalar type (`f32` or `f64`).
    type Scalar: Real;
    /// Homogeneous matrix of the group element, and of `hat`.
    type Matrix;

    /// The identity element.
    fn identity() -> Self;

    /// Group exponential of a tangent vector.
    fn exp(xi: &SVector<Self::Scalar, N>) -> Self;

    /// Group logarithm, the inverse of [`exp`](Self::exp) with the rotation
    /// angle in `[0, pi]`.
    fn log(&self) -> SVector<Self::Scalar, N>;

    /// Group product `self * other`.
    fn compose(&self, other: &Self) -> Self;

    /// Group inverse.
    fn inverse(&self) -> Self;

    /// Adjoint matrix `Ad(self)`: `self * exp(d) = exp(Ad d) * self`.
    fn adjoint(&self) -> SMatrix<Self::Scalar, N, N>;

    /// Lie-algebra adjoint `ad(xi)`: `ad(a) b = vee([hat(a), hat(b)])`.
    fn ad(xi: &SVector<Self::Scalar, N>) -> SMatrix<Self::Scalar, N, N>;

    /// Matrix form of a tangent vector (the Lie algebra element).
    fn hat(xi: &SVector<Self::Scalar, N>) -> Self::Matrix;

    /// Inverse of [`hat`](Self::hat); entries outside the algebra's pattern
    /// are ignored.
    fn vee(m: &Self::Matrix) -> SVector<Self::Scalar, N>;

    /// Homogeneous matrix of the element.
    fn to_matrix(&self) -> Self::Matrix;

    /// Whether every stored number is finite.
    fn is_finite(&self) -> bool;

    /// Right Jacobian `Jr(xi)` (right perturbation):
    /// `exp(xi + d) ~= exp(xi) * exp(Jr(xi) d)`.
    ///
    /// The default is the series `sum_k (-ad xi)^k / (k+1)!`, evaluated by
    /// scaling and squaring to machine precision; groups override it with
    /// closed forms.
    fn right_jacobian(xi: &SVector<Self::Scalar, N>) -> SMatrix<Self::Scalar, N, N> {
        phi(&(-Self::ad(xi)))
    }

    /// Left Jacobian `Jl(xi) = Jr(-xi)` (left perturbation):
    /// `exp(xi + d) ~= exp(Jl(xi) d) * exp(xi)`.
    fn left_jacobian(xi: &SVector<Self::Scalar, N>) -> SMatrix<Self::Scalar, N, N> {
        Self::right_jacobian(&(-xi))
    }

    /// Inverse of the right Jacobian: `log(exp(xi) * exp(d)) ~= xi + Jr^-1(xi) d`.
    ///
    /// The default inverts [`right_jacobian`](Self::right_jacobian) by LU;
    /// it is invertible for every `xi` whose rotation angle is below `2 pi`.
    fn right_jacobian_inverse(xi: &SVector<Self::Scalar, N>) -> SMatrix<Self::Scalar, N, N> {
        Self::right_jacobian(xi).try_inverse().unwrap_or_else(|| {
            SMatrix::from_element(nalgebra::convert::<f64, Self::Scalar>(f64::NAN))
        })
    }

    /// Inverse of the left Jacobian: `log(exp(d) * exp(xi)) ~= xi + Jl^-1(xi) d`.
    fn left_jacobian_inverse(xi: &SVector<Self::Scalar, N>) -> SMatrix<Self::Scalar, N, N> {
        Self::right_jacobian_inverse(&(-xi))
    }

    /// Relative element `self^-1 * other`.
    fn between(&self, other: &Self) -> Self {
        self.inverse().compose(other)
    }

    /// Right retraction `self * exp(d)` (the solver's update rule).
    fn retract(&self, d: &SVector<Self::Scalar, N>) -> Self {
        self.compose(&Self::exp(d))
    }

    /// Right local coordinates `log(self^-1 * other)`, inverse of
    /// [`retract`](Self::retract).
    fn local(&self, other: &Self) -> SVector<Self::Scalar, N> {
        self.between(other).log()
    }

    /// Geodesic interpolation `self * exp(t * log(self^-1 * other))`:
    /// `t = 0` gives `self`, `t = 1` gives `other`.
    fn interpolate(&self, other: &Self, t: Self::Scalar) -> Self {
        self.compose(&Self::exp(&(self.local(other) * t)))
    }
}

/// A group acting on points of dimension `P` (rotation/rigid/similarity
/// transformations of 2D or 3D points).
pub trait Action<const N: usize, const P: usize>: LieGroup<N> {
    /// Transforms a point: `p_a = a_from_b.act(p_b)`.
    fn act(&self, p: &SVector<Self::Scalar, P>) -> SVector<Self::Scalar, P>;

    /// Jacobian of [`act`](Self::act) with respect to the point.
    fn act_jacobian_point(&self, p: &SVector<Self::Scalar, P>) -> SMatrix<Self::Scalar, P, P>;

    /// Jacobian of [`act`](Self::act) with respect to the group element under
    /// the right perturbation `self * exp(d)`, at `d = 0`.
    fn act_jacobian_right(&self, p: &SVector<Self::Scalar, P>) -> SMatrix<Self::Scalar, P, N>;

    /// Jacobian of [`act`](Self::act) with respect to the group element under
    /// the left perturbation `exp(d) * self`, at `d = 0`.
    fn act_jacobian_left(&self, p: &SVector<Self::Scalar, P>) -> SMatrix<Self::Scalar, P, N>;
}
