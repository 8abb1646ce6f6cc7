//! Choosing a rasterizer at run time: `renderer = "cpu" | "wgpu" | "auto"`.

use crate::renderer::{Gradients, OutputGrads, RenderOutput, RenderSettings, Renderer, Tape};
use crate::{Camera, CpuRenderer, GaussianModel, SplatError};

/// Which rasterizer to use.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    /// [`CpuRenderer`], rayon over tiles.
    Cpu,
    /// `WgpuRenderer` on the preferred adapter; an error when there is none
    /// or the build lacks the `wgpu` feature.
    Wgpu,
    /// The GPU when wgpu finds a hardware adapter, otherwise the CPU
    /// (a software adapter such as lavapipe is slower than the CPU backend
    /// on the same cores).
    #[default]
    Auto,
}

impl std::str::FromStr for Backend {
    /// What was expected.
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "cpu" => Ok(Self::Cpu),
            "wgpu" => Ok(Self::Wgpu),
            "auto" => Ok(Self::Auto),
            other => Err(format!(
                "unknown renderer '{other}': expected cpu, wgpu or auto"
            )),
        }
    }
}

/// A renderer chosen by [`open`], with a line saying what was chosen and
/// why.
pub struct Opened {
    /// The renderer.
    pub renderer: Box<dyn Renderer + Send>,
    /// E.g. `wgpu (NVIDIA H100 (DiscreteGpu, Vulkan))`, or why the CPU
    /// was used.
    pub message: String,
}

/// Opens the renderer `backend` asks for.
pub fn open(backend: Backend) -> Result<Opened, SplatError> {
    let cpu = |why: String| {
        let renderer = CpuRenderer::new();
        let message = format!("{}{why}", renderer.name());
        Opened {
            renderer: Box::new(renderer),
            message,
        }
    };
    match backend {
        Backend::Cpu => Ok(cpu(String::new())),
        #[cfg(feature = "wgpu")]
        Backend::Wgpu => {
            let r = crate::WgpuRenderer::new()?;
            let message = r.name();
            Ok(Opened {
                renderer: Box::new(r),
                message,
            })
        }
        #[cfg(not(feature = "wgpu"))]
        Backend::Wgpu => Err(SplatError::Gpu(
            "this build has no wgpu backend (built without the `wgpu` feature of gsgtrack-splat)"
                .into(),
        )),
        #[cfg(feature = "wgpu")]
        Backend::Auto => match crate::WgpuRenderer::hardware()? {
            Ok(r) => {
                let message = format!("{} (auto)", r.name());
                Ok(Opened {
                    renderer: Box::new(r),
                    message,
                })
            }
            Err(why) => Ok(cpu(format!(" (auto: {why})"))),
        },
        #[cfg(not(feature = "wgpu"))]
        Backend::Auto => Ok(cpu(" (auto: built without the wgpu feature)".into())),
    }
}

impl<R: Renderer + ?Sized> Renderer for Box<R> {
    fn name(&self) -> String {
        (**self).name()
    }

    fn render(
        &mut self,
        model: &GaussianModel,
        camera: &Camera,
        settings: &RenderSettings,
    ) -> Result<RenderOutput, SplatError> {
        (**self).render(model, camera, settings)
    }

    fn backward(
        &mut self,
        tape: &Tape,
        model: &GaussianModel,
        grads: &OutputGrads<'_>,
    ) -> Result<Gradients, SplatError> {
        (**self).backward(tape, model, grads)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_and_the_cpu_opens_anywhere() {
        assert_eq!("cpu".parse::<Backend>().ok(), Some(Backend::Cpu));
        assert_eq!("wgpu".parse::<Backend>().ok(), Some(Backend::Wgpu));
        assert_eq!("auto".parse::<Backend>().ok(), Some(Backend::Auto));
        let e = "vulkan".parse::<Backend>().err();
        assert_eq!(
            e.as_deref(),
            Some("unknown renderer 'vulkan': expected cpu, wgpu or auto")
        );
        let cpu = open(Backend::Cpu).map(|o| o.message);
        assert!(
            cpu.as_ref().is_ok_and(|m| m.starts_with("cpu (")),
            "{cpu:?}"
        );
        // `auto` never fails: a GPU, or the CPU with the reason.
        let auto = open(Backend::Auto).map(|o| o.message);
        assert!(
            auto.as_ref()
                .is_ok_and(|m| m.starts_with("wgpu (") || m.contains("(auto: ")),
            "{auto:?}"
        );
    }

    #[cfg(not(feature = "wgpu"))]
    #[test]
    fn wgpu_without_the_feature_says_so() {
        let e = open(Backend::Wgpu).err().map(|e| e.to_string());
        assert!(
            e.as_deref()
                .is_some_and(|m| m.contains("without the `wgpu` feature")),
            "{e:?}"
        );
    }
}
