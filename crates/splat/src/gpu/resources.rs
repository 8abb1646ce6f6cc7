//! The wgpu backend's device resources: the compute pipelines (one per
//! WGSL kernel, each with `common.wgsl` prepended) and the buffers, which
//! grow to the largest size asked of them and are reused across calls.

use std::borrow::Cow;

macro_rules! shader {
    ($($file:literal),+) => {
        concat!(include_str!("shaders/common.wgsl"), $(include_str!(concat!("shaders/", $file))),+)
    };
}

/// The compute pipelines.
pub(super) struct Pipelines {
    pub(super) project: wgpu::ComputePipeline,
    pub(super) sort_count: wgpu::ComputePipeline,
    pub(super) sort_scatter: wgpu::ComputePipeline,
    pub(super) scan_block: wgpu::ComputePipeline,
    pub(super) scan_add: wgpu::ComputePipeline,
    pub(super) gather: wgpu::ComputePipeline,
    pub(super) emit: wgpu::ComputePipeline,
    pub(super) ranges: wgpu::ComputePipeline,
    pub(super) forward: wgpu::ComputePipeline,
    pub(super) forward_rows: wgpu::ComputePipeline,
    pub(super) backward: wgpu::ComputePipeline,
    pub(super) backward_rows: wgpu::ComputePipeline,
    pub(super) project_backward: wgpu::ComputePipeline,
}

impl Pipelines {
    pub(super) fn new(device: &wgpu::Device) -> Self {
        let make = |label: &str, src: &'static str| {
            let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(label),
                source: wgpu::ShaderSource::Wgsl(Cow::Borrowed(src)),
            });
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(label),
                layout: None,
                module: &module,
                entry_point: Some("main"),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        Self {
            project: make("project", shader!("sh.wgsl", "geom.wgsl", "project.wgsl")),
            sort_count: make("sort_count", shader!("sort_count.wgsl")),
            sort_scatter: make("sort_scatter", shader!("sort_scatter.wgsl")),
            scan_block: make("scan_block", shader!("scan_block.wgsl")),
            scan_add: make("scan_add", shader!("scan_add.wgsl")),
            gather: make("gather", shader!("gather.wgsl")),
            emit: make("emit", shader!("emit.wgsl")),
            ranges: make("ranges", shader!("ranges.wgsl")),
            forward: make("forward", shader!("forward_common.wgsl", "forward.wgsl")),
            forward_rows: make(
                "forward_rows",
                shader!("forward_common.wgsl", "forward_rows.wgsl"),
            ),
            backward: make("backward", shader!("backward_common.wgsl", "backward.wgsl")),
            backward_rows: make(
                "backward_rows",
                shader!("backward_common.wgsl", "backward_rows.wgsl"),
            ),
            project_backward: make(
                "project_backward",
                shader!("sh.wgsl", "geom.wgsl", "project_backward.wgsl"),
            ),
        }
    }
}

/// A device buffer that grows to the largest size asked of it.
#[derive(Default)]
pub(super) struct Slot {
    pub(super) buf: Option<wgpu::Buffer>,
}

impl Slot {
    /// The buffer, at least `words` 32-bit words long (and never empty).
    pub(super) fn get(
        &mut self,
        device: &wgpu::Device,
        label: &'static str,
        words: u64,
    ) -> wgpu::Buffer {
        let bytes = (words.max(4) * 4).next_multiple_of(16);
        match &self.buf {
            Some(b) if b.size() >= bytes => b.clone(),
            _ => {
                // Grow by half again, so a slowly growing model does not
                // reallocate every call.
                let size = (bytes + bytes / 2).next_multiple_of(256);
                let b = device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some(label),
                    size,
                    usage: wgpu::BufferUsages::STORAGE
                        | wgpu::BufferUsages::COPY_DST
                        | wgpu::BufferUsages::COPY_SRC,
                    mapped_at_creation: false,
                });
                self.buf = Some(b.clone());
                b
            }
        }
    }
}

/// The device buffers, named after the kernels' bindings.
#[derive(Default)]
pub(super) struct Buffers {
    pub(super) params: Slot,
    pub(super) sh: Slot,
    pub(super) splats: Slot,
    pub(super) keys: [Slot; 2],
    pub(super) vals: [Slot; 2],
    pub(super) counts: Slot,
    pub(super) radii: Slot,
    pub(super) sorted: Slot,
    pub(super) tcount: Slot,
    pub(super) info: Slot,
    pub(super) hist: Slot,
    pub(super) scan: [Slot; 4],
    pub(super) pair_keys: [Slot; 2],
    pub(super) pair_vals: [Slot; 2],
    pub(super) ranges: Slot,
    pub(super) image: Slot,
    pub(super) t_final: Slot,
    pub(super) last: Slot,
    pub(super) vgrad: Slot,
    pub(super) rgrad: Slot,
    pub(super) grads: Slot,
}
