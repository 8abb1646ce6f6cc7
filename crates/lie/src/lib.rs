//! Lie groups for pose estimation: [`SO2`], [`SE2`], [`SO3`], [`SE3`] and
//! [`Sim3`], generic over `f32` and `f64`.
//!
//! Each group implements [`LieGroup`] (exp, log, compose, inverse, adjoint,
//! hat/vee, left and right Jacobians and their inverses, interpolation) and
//! [`Action`] (acting on points, with Jacobians with respect to the point
//! and to left or right perturbations of the element).
//!
//! # Conventions
//!
//! * **Tangent order, translation first.** SE(2) `(rho_x, rho_y, theta)`,
//!   SE(3) `(rho, phi)`, Sim(3) `(rho, phi, sigma)` with scale
//!   `s = exp(sigma)`. GTSAM puts rotation first; [`gtsam`] converts
//!   explicitly.
//! * **True exponentials.** `exp`/`log` are the group exponential and
//!   logarithm (SE(3) translation `t = Jl(phi) rho`), as GTSAM 4.3's
//!   `Pose3::Expmap`, not the decoupled retraction.
//! * **Jacobians are named by perturbation side.** Right:
//!   `exp(xi + d) ~= exp(xi) exp(Jr d)`; left:
//!   `exp(xi + d) ~= exp(Jl d) exp(xi)`; adjoint:
//!   `X exp(d) = exp(Ad(X) d) X`. The factor-graph solver perturbs on the
//!   right (`X <- X exp(d)`), the renderer and tracker on the left
//!   (`T <- exp(xi) T`).
//! * **Names.** A transformation mapping points of frame `b` into frame `a`
//!   is named `a_from_b`: `p_a = a_from_b * p_b`.
//! * **Quaternions** are Hamilton, with explicit order in every name:
//!   [`SO3::from_quat_wxyz`], [`SO3::to_quat_xyzw`].
//!
//! Numbers from outside (files, users) enter through checked constructors
//! ([`SO3::from_matrix`], [`SE3::from_matrix4`], [`Sim3::new`]) that return
//! a [`LieError`] instead of panicking.
//!
//! # Example
//!
//! ```
//! use gsgtrack_lie::{LieGroup, Action, SE3};
//! use nalgebra::{Vector3, Vector6};
//!
//! let cam_from_obj = SE3::<f64>::exp(&Vector6::new(0.1, 0.0, 0.5, 0.0, 0.3, 0.0));
//! let p_obj = Vector3::new(0.01, 0.02, 0.03);
//! let p_cam = cam_from_obj.act(&p_obj);
//! assert!((cam_from_obj.inverse().act(&p_cam) - p_obj).norm() < 1e-12);
//! // Rotation angle between two poses, in radians.
//! let other = cam_from_obj * SE3::exp(&Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.2));
//! assert!((cam_from_obj.rotation_distance(&other) - 0.2).abs() < 1e-12);
//! ```

#![deny(missing_docs)]

mod error;
pub mod gtsam;
pub mod matfun;
mod real;
pub mod rng;
mod se2;
mod se3;
mod sim3;
mod so2;
mod so3;
pub mod testing;
mod traits;

pub use error::LieError;
pub use real::Real;
pub use se2::SE2;
pub use se3::SE3;
pub use sim3::{Sim3, Sim3Tangent};
pub use so2::SO2;
pub use so3::{ROTATION_TOLERANCE, SO3, skew};
pub use traits::{Action, LieGroup};
