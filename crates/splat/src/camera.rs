//! Pinhole cameras in continuous pixel coordinates.

use gsgtrack_lie::SE3;

use crate::SplatError;

/// Pinhole intrinsics in **continuous** pixel coordinates: the centre of
/// pixel `(i, j)` is at `(i + 0.5, j + 0.5)` (gsplat's convention). An
/// OpenCV calibration (centre of pixel 0 at 0) converts with
/// [`from_opencv`](Self::from_opencv).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Intrinsics {
    /// Focal length in pixels along x.
    pub fx: f32,
    /// Focal length in pixels along y.
    pub fy: f32,
    /// Principal point x.
    pub cx: f32,
    /// Principal point y.
    pub cy: f32,
}

impl Intrinsics {
    /// From OpenCV-style values (pixel centres at integers): `c += 0.5`.
    pub fn from_opencv(fx: f32, fy: f32, cx: f32, cy: f32) -> Self {
        Self {
            fx,
            fy,
            cx: cx + 0.5,
            cy: cy + 0.5,
        }
    }

    /// Projects a camera-frame point to continuous pixel coordinates.
    pub fn project(&self, p: [f32; 3]) -> [f32; 2] {
        [
            self.fx * p[0] / p[2] + self.cx,
            self.fy * p[1] / p[2] + self.cy,
        ]
    }
}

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
