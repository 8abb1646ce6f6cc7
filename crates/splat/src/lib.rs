//! Differentiable 3D Gaussian splatting.
//!
//! * [`GaussianModel`]: means, rotations (quaternions `[w, x, y, z]`),
//!   log-scales, opacity logits, RGB colours and optional spherical
//!   harmonics up to degree 3.
//! * [`Camera`]: pinhole intrinsics in continuous pixel coordinates (pixel
//!   `(i, j)` has its centre at `(i + 0.5, j + 0.5)`), image size,
//!   `cam_from_world` and near plane.
//! * [`Renderer`]: `render` (RGB over a background, alpha, expected
//!   depth) and `backward` (gradients for every parameter and for the camera pose
//!   under the **left** perturbation `cam_from_world <- exp(xi) *
//!   cam_from_world`, `xi = (rho, phi)`). [`CpuRenderer`] is the reference
//!   backend, exact to gsplat's rules; `WgpuRenderer` (feature `wgpu`) runs
//!   the same rules as WGSL compute kernels on any wgpu adapter, and
//!   [`backend::open`] picks one at run time.

#![deny(missing_docs)]
// The kernels index several arrays with one loop variable.
#![allow(clippy::needless_range_loop)]

pub mod adam;
pub mod backend;
pub mod bench;
mod camera;
mod cpu;
pub mod density;
mod error;
#[cfg(feature = "wgpu")]
mod gpu;
pub mod loss;
mod model;
pub mod ply;
mod renderer;
/// The seeded generator, from `gsgtrack-lie` (re-exported for existing users).
pub use gsgtrack_lie::rng;
pub mod sh;
pub mod surface;

pub use adam::{Adam, LearningRates};
pub use backend::Backend;
pub use camera::{Camera, Intrinsics};
pub use cpu::CpuRenderer;
pub use error::SplatError;
#[cfg(feature = "wgpu")]
pub use gpu::{Schedule, WgpuRenderer};
pub use model::{GaussianModel, logit, sh_coeffs, sigmoid};
pub use renderer::{Gradients, OutputGrads, RenderOutput, RenderSettings, Renderer, Tape};
