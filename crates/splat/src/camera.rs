//! Pinhole cameras in continuous pixel coordinates.

use gsgtrack_lie::SE3;

use crate::SplatError;

/// Pinhole intrinsics in **continuous** pixel coordinates (the centre of
/// pixel `(i, j)` is at `(i + 0.5, j + 0.5)`, gsplat's convention): the
/// workspace's one camera type, `gsgtrack_geom::Pinhole`, in the
/// renderer's `f32`. An OpenCV calibration converts with
/// `Intrinsics::from_opencv`; the tracker's `f64` camera with
/// `Pinhole::to_f32`.
pub type Intrinsics = gsgtrack_geom::Pinhole<f32>;

/// A camera: intrinsics, image size, pose and near plane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// Intrinsics (continuous pixel coordinates).
    pub intrinsics: Intrinsics,
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
    /// World-to-camera transform (OpenCV axes: x right, y down, z forward).
    pub cam_from_world: SE3<f32>,
    /// Gaussians at depth `<= near` are culled (0.01).
    pub near: f32,
}

impl Camera {
    /// A camera with the default near plane 0.01; intrinsics and size are
    /// checked.
    pub fn new(
        intrinsics: Intrinsics,
        width: usize,
        height: usize,
        cam_from_world: SE3<f32>,
    ) -> Result<Self, SplatError> {
        let c = Self {
            intrinsics,
            width,
            height,
            cam_from_world,
            near: 0.01,
        };
        c.validate()?;
        Ok(c)
    }

    /// Checks the numbers: positive finite focal lengths, finite principal
    /// point and pose, a non-empty image.
    pub fn validate(&self) -> Result<(), SplatError> {
        let k = &self.intrinsics;
        if !(k.fx.is_finite() && k.fy.is_finite() && k.fx > 0.0 && k.fy > 0.0) {
            return Err(SplatError::Camera(format!(
                "focal lengths must be positive and finite, got fx = {}, fy = {}",
                k.fx, k.fy
            )));
        }
        if !(k.cx.is_finite() && k.cy.is_finite()) {
            return Err(SplatError::Camera("principal point is not finite".into()));
        }
        if self.width == 0 || self.height == 0 {
            return Err(SplatError::Camera(format!(
                "image size {}x{} is empty",
                self.width, self.height
            )));
        }
        use gsgtrack_lie::LieGroup;
        if !self.cam_from_world.is_finite() {
            return Err(SplatError::Camera("pose is not finite".into()));
        }
        if !(self.near.is_finite() && self.near > 0.0) {
            return Err(SplatError::Camera(format!(
                "near plane must be positive, got {}",
                self.near
            )));
        }
        Ok(())
    }

    /// Number of pixels.
    pub fn pixels(&self) -> usize {
        self.width * self.height
    }
}
