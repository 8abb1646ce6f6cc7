//! The pinhole camera, in continuous pixel coordinates.

use nalgebra::{Matrix2x3, RealField, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use crate::GeomError;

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

/// Pinhole intrinsics in **continuous** pixel coordinates: pixel `(i, j)`
/// has its centre at `(i + 0.5, j + 0.5)` (gsplat's convention; OpenCV's
/// `cx`, `cy` plus 0.5, see [`from_opencv`](Self::from_opencv)).
/// Projection: `u = fx x / z + cx`, `v = fy y / z + cy`.
///
/// Generic over the scalar like the Lie groups: `Pinhole` is
/// `Pinhole<f64>` (geometry, the solver, the tracker), `Pinhole<f32>` the
/// renderers' view ([`Pinhole::to_f32`] and [`Pinhole::to_f64`] convert).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pinhole<T = f64> {
    /// Focal length in x, pixels.
    pub fx: T,
    /// Focal length in y, pixels.
    pub fy: T,
    /// Principal point x (continuous coordinates).
    pub cx: T,
    /// Principal point y (continuous coordinates).
    pub cy: T,
}

impl<T: RealField + Copy> Pinhole<T> {
    /// Intrinsics from focal lengths and principal point (continuous
    /// coordinates).
    pub fn new(fx: T, fy: T, cx: T, cy: T) -> Self {
        Self { fx, fy, cx, cy }
    }

    /// From OpenCV-style values (pixel centres at integers): `c += 0.5`.
    pub fn from_opencv(fx: T, fy: T, cx: T, cy: T) -> Self {
        let half = nalgebra::convert::<f64, T>(0.5);
        Self::new(fx, fy, cx + half, cy + half)
    }

    /// Checks that the focal lengths are positive and everything finite.
    pub fn validate(&self) -> Result<(), GeomError> {
        let finite = |v: T| v.is_finite();
        if self.fx > T::zero()
            && self.fy > T::zero()
            && finite(self.fx)
            && finite(self.fy)
            && finite(self.cx)
            && finite(self.cy)
        {
            Ok(())
        } else {
            Err(GeomError::Invalid(format!(
                "invalid intrinsics fx = {:?}, fy = {:?}, cx = {:?}, cy = {:?}: focal \
                 lengths must be positive and every value finite",
                self.fx, self.fy, self.cx, self.cy
            )))
        }
    }

    /// Projects a camera-frame point; `None` behind the camera (`z <= 0`).
    pub fn project(&self, p: &Vector3<T>) -> Option<Vector2<T>> {
        (p.z > T::zero())
            .then(|| Vector2::new(self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy))
    }

    /// Jacobian of [`project`](Self::project) with respect to the point.
    pub fn project_jacobian(&self, p: &Vector3<T>) -> Matrix2x3<T> {
        let iz = T::one() / p.z;
        Matrix2x3::new(
            self.fx * iz,
            T::zero(),
            -self.fx * p.x * iz * iz,
            T::zero(),
            self.fy * iz,
            -self.fy * p.y * iz * iz,
        )
    }

    /// The point at depth `z` (along the optical axis) through pixel
    /// position `(u, v)`.
    pub fn unproject(&self, u: T, v: T, z: T) -> Vector3<T> {
        Vector3::new((u - self.cx) / self.fx * z, (v - self.cy) / self.fy * z, z)
    }

    /// The unit bearing through `(u, v)`.
    pub fn bearing(&self, u: T, v: T) -> Vector3<T> {
        self.unproject(u, v, T::one()).normalize()
    }

    /// The intrinsics of the image resampled by `(sx, sy)` (e.g. 0.25 for
    /// a quarter resolution): continuous coordinates scale exactly.
    pub fn scaled(&self, sx: T, sy: T) -> Self {
        Self::new(self.fx * sx, self.fy * sy, self.cx * sx, self.cy * sy)
    }
}

impl Pinhole<f64> {
    /// The renderers' `f32` view of this camera (rounded to nearest).
    pub fn to_f32(&self) -> Pinhole<f32> {
        Pinhole::new(
            self.fx as f32,
            self.fy as f32,
            self.cx as f32,
            self.cy as f32,
        )
    }

    /// The point at depth `z` through the centre of pixel `i` of a
    /// row-major image `width` pixels wide (see [`pixel_centre`]).
    pub fn unproject_pixel(&self, i: usize, width: usize, z: f64) -> Vector3<f64> {
        let c = pixel_centre(i, width);
        self.unproject(c.x, c.y, z)
    }
}

impl Pinhole<f32> {
    /// This camera in `f64` (exact).
    pub fn to_f64(&self) -> Pinhole<f64> {
        Pinhole::new(
            f64::from(self.fx),
            f64::from(self.fy),
            f64::from(self.cx),
            f64::from(self.cy),
        )
    }
}
