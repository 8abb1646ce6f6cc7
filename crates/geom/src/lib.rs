//! The geometry layer every other gsgtrack crate stands on:
//!
//! - [`Pinhole`]: the one pinhole camera type, in continuous pixel
//!   coordinates, generic over the scalar like the Lie groups:
//!   `Pinhole<f64>` (the default) for geometry and the solver,
//!   `Pinhole<f32>` for renderers (`gsgtrack_splat::Intrinsics` is that
//!   alias), converted with [`Pinhole::to_f32`] / [`Pinhole::to_f64`];
//! - [`align`]: weighted Umeyama alignment (similarity or rigid);
//! - [`pnp`]: Kneip's P3P, PnP-RANSAC and Levenberg-Marquardt refinement;
//! - [`io`]: the atomic file write (temporary sibling, then rename) that
//!   every writer of the workspace uses.
//!
//! ```
//! use gsgtrack_geom::Pinhole;
//! use nalgebra::Vector3;
//! let k = Pinhole::new(500.0, 500.0, 320.0, 240.0);
//! let p = Vector3::new(0.1, -0.05, 0.5);
//! let uv = k.project(&p).unwrap();
//! assert!((k.unproject(uv.x, uv.y, 0.5) - p).norm() < 1e-12);
//! // The renderer's view of the same camera.
//! let k32: Pinhole<f32> = k.to_f32();
//! assert_eq!(k32.fx, 500.0);
//! ```

#![deny(missing_docs)]

pub mod align;
mod camera;
pub mod io;
pub mod pnp;

pub use camera::{Pinhole, pixel_centre, point_f64};

/// Why a geometric computation could not be done.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GeomError {
    /// Inputs that do not fit together or are not finite.
    #[error("{0}")]
    Invalid(String),
    /// A solver found no solution.
    #[error("{0}")]
    NoSolution(String),
    /// Points that do not determine an alignment.
    #[error("cannot align point sets: {0}")]
    Alignment(String),
}
