//! A pinhole camera in continuous pixel coordinates.

use nalgebra::{Matrix2x3, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// The centre of pixel `i` of a row-major image `width` pixels wide, in
/// continuous coordinates: `(i % width + 0.5, i / width + 0.5)`.
pub fn pixel_centre(i: usize, width: usize) -> Vector2<f64> {
    Vector2::new((i % width) as f64 + 0.5, (i / width) as f64 + 0.5)
}

/// A pointmap entry (`f32`, as priors and edges store them) as an `f64`
/// point for geometry.
pub fn point_f64(p: &[f32; 3]) -> Vector3<f64> {
    Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]))
}

/// Pinhole intrinsics in continuous pixel coordinates: pixel `(i, j)` has
/// its centre at `(i + 0.5, j + 0.5)` (OpenCV's `cx`, `cy` plus 0.5).
/// Projection: `u = fx x / z + cx`, `v = fy y / z + cy`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pinhole {
    /// Focal length in x, pixels.
    pub fx: f64,
    /// Focal length in y, pixels.
    pub fy: f64,
    /// Principal point x (continuous coordinates).
    pub cx: f64,
    /// Principal point y (continuous coordinates).
    pub cy: f64,
}

impl Pinhole {
    /// Intrinsics from focal lengths and principal point.
    pub fn new(fx: f64, fy: f64, cx: f64, cy: f64) -> Self {
        Self { fx, fy, cx, cy }
    }

    /// Checks that the focal lengths are positive and everything finite.
    pub fn validate(&self) -> Result<(), String> {
        if self.fx > 0.0
            && self.fy > 0.0
            && self.cx.is_finite()
            && self.cy.is_finite()
            && self.fx.is_finite()
            && self.fy.is_finite()
        {
            Ok(())
        } else {
            Err(format!(
                "invalid intrinsics {self:?}: focal lengths must be positive and finite"
            ))
        }
    }

    /// Projects a camera-frame point; `None` behind the camera (`z <= 0`).
    pub fn project(&self, p: &Vector3<f64>) -> Option<Vector2<f64>> {
        (p.z > 0.0)
            .then(|| Vector2::new(self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy))
    }

    /// Jacobian of [`project`](Self::project) with respect to the point.
    pub fn project_jacobian(&self, p: &Vector3<f64>) -> Matrix2x3<f64> {
        let iz = 1.0 / p.z;
        Matrix2x3::new(
            self.fx * iz,
            0.0,
            -self.fx * p.x * iz * iz,
            0.0,
            self.fy * iz,
            -self.fy * p.y * iz * iz,
        )
    }

    /// The point at depth `z` (along the optical axis) through pixel
    /// position `(u, v)`.
    pub fn unproject(&self, u: f64, v: f64, z: f64) -> Vector3<f64> {
        Vector3::new((u - self.cx) / self.fx * z, (v - self.cy) / self.fy * z, z)
    }

    /// The point at depth `z` through the centre of pixel `i` of a
    /// row-major image `width` pixels wide (see [`pixel_centre`]).
    pub fn unproject_pixel(&self, i: usize, width: usize, z: f64) -> Vector3<f64> {
        let c = pixel_centre(i, width);
        self.unproject(c.x, c.y, z)
    }

    /// The unit bearing through `(u, v)`.
    pub fn bearing(&self, u: f64, v: f64) -> Vector3<f64> {
        self.unproject(u, v, 1.0).normalize()
    }

    /// The intrinsics of the image resampled by `(sx, sy)` (e.g. 0.25 for
    /// a quarter resolution): continuous coordinates scale exactly.
    pub fn scaled(&self, sx: f64, sy: f64) -> Self {
        Self {
            fx: self.fx * sx,
            fy: self.fy * sy,
            cx: self.cx * sx,
            cy: self.cy * sy,
        }
    }
}
