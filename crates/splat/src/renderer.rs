//! The renderer interface shared by the CPU and GPU backends.

use crate::{Camera, GaussianModel, SplatError};

/// Options of a render.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenderSettings {
    /// Colour composited behind the Gaussians.
    pub background: [f32; 3],
    /// Dilation added to every 2D covariance (gsplat's `eps2d`, 0.3).
    pub eps2d: f32,
}

impl Default for RenderSettings {
    fn default() -> Self {
        Self {
            background: [0.0; 3],
            eps2d: 0.3,
        }
    }
}

/// Rendered images, row-major (`y * width + x`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RenderOutput {
    /// Image width.
    pub width: usize,
    /// Image height.
    pub height: usize,
    /// RGB over the background, `3 * width * height` values.
    pub rgb: Vec<f32>,
    /// Accumulated opacity `1 - T_final`.
    pub alpha: Vec<f32>,
    /// Expected depth `sum_i w_i z_i` (not normalised by alpha).
    pub depth: Vec<f32>,
    /// Gaussians that passed culling.
    pub visible: usize,
    /// Screen radius of each Gaussian in pixels (the larger axis of its
    /// 3-sigma box; 0 if culled), for density control.
    pub radii: Vec<f32>,
    /// The handle `backward` differentiates this render by.
    pub tape: Tape,
}

/// A handle on one render: [`Renderer::backward`] differentiates exactly
/// the render whose output carries it. The backend keeps that render's
/// intermediate data (projected splats, tile lists, transmittance, on the
/// device for wgpu) until its next render, so a tape of an earlier render,
/// or of another renderer, is refused rather than silently differentiating
/// the wrong images.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Tape {
    renderer: u64,
    render: u64,
}

impl Tape {
    /// The tape of no render (outputs made by hand, e.g. for density
    /// control in tests); every `backward` refuses it.
    pub fn detached() -> Self {
        Self::default()
    }
}

/// The tapes one renderer hands out: its own id (unique in the process)
/// and a count of its renders.
#[derive(Debug)]
pub(crate) struct Tapes {
    id: u64,
    renders: u64,
}

impl Default for Tapes {
    fn default() -> Self {
        static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
        Self {
            id: NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed),
            renders: 0,
        }
    }
}

impl Tapes {
    /// The tape of a new render.
    pub(crate) fn next(&mut self) -> Tape {
        self.renders += 1;
        Tape {
            renderer: self.id,
            render: self.renders,
        }
    }
}

/// Gradients of a scalar loss with respect to the rendered images (any may
/// be absent: zero).
#[derive(Clone, Copy, Debug, Default)]
pub struct OutputGrads<'a> {
    /// `dL/d rgb`, `3 * width * height`.
    pub rgb: Option<&'a [f32]>,
    /// `dL/d alpha`, `width * height`.
    pub alpha: Option<&'a [f32]>,
    /// `dL/d depth`, `width * height`.
    pub depth: Option<&'a [f32]>,
}

/// Gradients of the loss with respect to the model and the camera pose.
///
/// Quaternion gradients are with respect to the stored (unnormalised)
/// quaternion, scale gradients with respect to the **linear** scales,
/// opacity gradients with respect to the opacity **after** the sigmoid (use
/// [`log_scale`](Self::log_scale) and [`opacity_logit`](Self::opacity_logit)
/// for the stored parameters). The pose gradient is for the **left**
/// perturbation `cam_from_world <- exp(xi) * cam_from_world`,
/// `xi = (rho, phi)`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Gradients {
    /// `dL/d mean`.
    pub means: Vec<[f32; 3]>,
    /// `dL/d quaternion` (`[w, x, y, z]`).
    pub rotations: Vec<[f32; 4]>,
    /// `dL/d scale` (linear).
    pub scales: Vec<[f32; 3]>,
    /// `dL/d opacity` (after sigmoid).
    pub opacities: Vec<f32>,
    /// `dL/d colour`.
    pub colors: Vec<[f32; 3]>,
    /// `dL/d sh_rest`.
    pub sh_rest: Vec<f32>,
    /// `dL/d xi`, left perturbation of `cam_from_world`.
    pub pose: [f64; 6],
    /// Norm of `dL/d mean2d` in normalised device coordinates
    /// (pixels scaled by `(width / 2, height / 2)`, as gsplat and 3DGS
    /// accumulate for densification); 0 for culled Gaussians.
    pub mean2d_norm: Vec<f32>,
}

impl Gradients {
    /// `dL/d log_scale = dL/d scale * scale`.
    pub fn log_scale(&self, model: &GaussianModel, i: usize) -> [f32; 3] {
        let s = model.scale(i);
        [
            self.scales[i][0] * s[0],
            self.scales[i][1] * s[1],
            self.scales[i][2] * s[2],
        ]
    }

    /// `dL/d logit = dL/d opacity * o (1 - o)`.
    pub fn opacity_logit(&self, model: &GaussianModel, i: usize) -> f32 {
        let o = model.opacity(i);
        self.opacities[i] * o * (1.0 - o)
    }
}

/// A differentiable Gaussian rasterizer.
///
/// `render` composites the model front to back (gsplat's rules: EWA
/// projection with `eps2d` dilation, alpha `= min(0.999, o exp(-sigma))`,
/// skip alpha `< 1/255`, stop before transmittance would reach `1e-4`);
/// `backward` differentiates the last `render` of the same model and
/// camera.
pub trait Renderer {
    /// Backend name, for logs.
    fn name(&self) -> String;

    /// Renders `model` seen by `camera`.
    fn render(
        &mut self,
        model: &GaussianModel,
        camera: &Camera,
        settings: &RenderSettings,
    ) -> Result<RenderOutput, SplatError>;

    /// Gradients of a loss, given its gradients with respect to the images
    /// of the render that returned `tape` (its camera and settings are the
    /// render's; `model` must be the model it rendered). Only the newest
    /// render of this renderer can be differentiated: an older tape is an
    /// error.
    fn backward(
        &mut self,
        tape: &Tape,
        model: &GaussianModel,
        grads: &OutputGrads<'_>,
    ) -> Result<Gradients, SplatError>;
}

/// The checks every backend's `backward` makes: that there was a render
/// (`state`), that `tape` is its tape (`key` reads the tape, the model size
/// and the camera from the state), that it was of this model's size, and
/// that each image gradient has the image's size. Returns the state.
pub(crate) fn check_backward<'a, S>(
    state: Option<&'a S>,
    key: impl Fn(&S) -> (Tape, usize, &Camera),
    tape: &Tape,
    model: &GaussianModel,
    grads: &OutputGrads<'_>,
) -> Result<&'a S, SplatError> {
    let st = state.ok_or_else(|| SplatError::NoForward("no render has been done".into()))?;
    let (last, n, camera) = key(st);
    if *tape != last {
        return Err(SplatError::NoForward(if *tape == Tape::detached() {
            "the tape belongs to no render".into()
        } else if tape.renderer != last.renderer {
            "the tape is of another renderer's render".into()
        } else {
            format!(
                "the tape is of render {}, this renderer has rendered {} since; only the newest render can be differentiated",
                tape.render, last.render
            )
        }));
    }
    if n != model.len() {
        return Err(SplatError::NoForward(format!(
            "the render was of {n} Gaussians, the model has {}",
            model.len()
        )));
    }
    let np = camera.pixels();
    for (name, v, len) in [
        ("rgb", grads.rgb, 3 * np),
        ("alpha", grads.alpha, np),
        ("depth", grads.depth, np),
    ] {
        if let Some(v) = v
            && v.len() != len
        {
            return Err(SplatError::Size(format!(
                "{name} gradient has {} values, the image {len}",
                v.len()
            )));
        }
    }
    Ok(st)
}
