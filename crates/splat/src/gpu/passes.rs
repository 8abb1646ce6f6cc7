//! The wgpu backend's passes: dispatching a kernel over its bindings, the
//! multi-level scan, the stable radix sort, and reading results back.

use super::*;

impl WgpuRenderer {
    /// Refuses buffers the device cannot bind.
    pub(super) fn check_size(&self, what: &str, words: u64) -> Result<(), SplatError> {
        let max = self
            .limits
            .max_storage_buffer_binding_size
            .min(self.limits.max_buffer_size);
        if words * 4 > max {
            return Err(SplatError::Gpu(format!(
                "{}: {what} needs {} MiB, more than the {} MiB a buffer may have",
                self.info.name,
                (words * 4) >> 20,
                max >> 20
            )));
        }
        Ok(())
    }

    /// Records one compute dispatch: `uniform` at binding 0, `bufs` at
    /// bindings 1.. in order.
    pub(super) fn dispatch(
        &self,
        enc: &mut wgpu::CommandEncoder,
        pipe: &wgpu::ComputePipeline,
        uniform: &[u32; UWORDS],
        bufs: &[&wgpu::Buffer],
        groups: (u32, u32),
    ) {
        if groups.0 == 0 || groups.1 == 0 {
            return;
        }
        let ubuf = self
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("uniform"),
                contents: bytemuck::cast_slice(uniform),
                usage: wgpu::BufferUsages::UNIFORM,
            });
        let mut entries = vec![wgpu::BindGroupEntry {
            binding: 0,
            resource: ubuf.as_entire_binding(),
        }];
        for (i, b) in bufs.iter().enumerate() {
            entries.push(wgpu::BindGroupEntry {
                binding: i as u32 + 1,
                resource: b.as_entire_binding(),
            });
        }
        let bg = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout: &pipe.get_bind_group_layout(0),
            entries: &entries,
        });
        let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor::default());
        pass.set_pipeline(pipe);
        pass.set_bind_group(0, &bg, &[]);
        pass.dispatch_workgroups(groups.0, groups.1, 1);
    }

    /// Workgroups of 256 covering `n` threads, folded into two dimensions.
    pub(super) fn groups_1d(&self, n: u32) -> (u32, u32) {
        let g = n.div_ceil(256);
        let max = self.limits.max_compute_workgroups_per_dimension.max(1);
        if g <= max {
            (g, 1)
        } else {
            (max, g.div_ceil(max))
        }
    }

    /// Exclusive prefix sum of the first `n` words of `data`, in place.
    pub(super) fn scan(
        &mut self,
        enc: &mut wgpu::CommandEncoder,
        data: &wgpu::Buffer,
        n: u32,
        level: usize,
    ) {
        let groups = n.div_ceil(256);
        let sums = self.bufs.scan[level].get(&self.device, "scan", u64::from(groups) + 1);
        let mut u = [0u32; UWORDS];
        u[U_N] = n;
        self.dispatch(
            enc,
            &self.pipes.scan_block,
            &u,
            &[data, &sums],
            self.groups_1d(n),
        );
        if groups > 1 {
            // Four levels cover 256^4 = 2^32 values, more than any u32
            // count can hold.
            self.scan(enc, &sums, groups, level + 1);
            self.dispatch(
                enc,
                &self.pipes.scan_add,
                &u,
                &[data, &sums],
                self.groups_1d(n),
            );
        }
    }

    /// Stable radix sort of `n` (key, value) pairs on the low `bits` bits;
    /// returns which of the two buffer pairs holds the result.
    pub(super) fn sort(
        &mut self,
        enc: &mut wgpu::CommandEncoder,
        keys: &[wgpu::Buffer; 2],
        vals: &[wgpu::Buffer; 2],
        n: u32,
        bits: u32,
    ) -> usize {
        let blocks = n.div_ceil(CHUNK);
        let hist = self
            .bufs
            .hist
            .get(&self.device, "hist", 16 * u64::from(blocks) + 1);
        let mut cur = 0;
        for pass in 0..bits.div_ceil(4) {
            let mut u = [0u32; UWORDS];
            u[U_N] = n;
            u[U_SHIFT] = 4 * pass;
            u[U_BLOCKS] = blocks;
            let g = self.groups_1d(blocks);
            self.dispatch(enc, &self.pipes.sort_count, &u, &[&keys[cur], &hist], g);
            self.scan(enc, &hist, 16 * blocks, 0);
            self.dispatch(
                enc,
                &self.pipes.sort_scatter,
                &u,
                &[
                    &keys[cur],
                    &vals[cur],
                    &hist,
                    &keys[1 - cur],
                    &vals[1 - cur],
                ],
                g,
            );
            cur = 1 - cur;
        }
        cur
    }

    /// Submits `enc` after copying `words` words from each `(buffer,
    /// offset in words)` into one staging buffer, and returns them.
    pub(super) fn read(
        &self,
        mut enc: wgpu::CommandEncoder,
        parts: &[(&wgpu::Buffer, u64, u64)],
    ) -> Result<Vec<Vec<u32>>, SplatError> {
        let total: u64 = parts.iter().map(|p| p.2).sum::<u64>().max(1);
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("staging"),
            size: total * 4,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut at = 0;
        for &(b, off, words) in parts {
            if words > 0 {
                enc.copy_buffer_to_buffer(b, off * 4, &staging, at * 4, words * 4);
            }
            at += words;
        }
        self.queue.submit([enc.finish()]);
        let (tx, rx) = std::sync::mpsc::channel();
        staging.map_async(wgpu::MapMode::Read, .., move |r| {
            let _ = tx.send(r);
        });
        let gpu_err = |e: String| SplatError::Gpu(format!("{}: {e}", self.info.name));
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| gpu_err(e.to_string()))?;
        rx.recv()
            .map_err(|e| gpu_err(e.to_string()))?
            .map_err(|e| gpu_err(e.to_string()))?;
        let data = staging
            .get_mapped_range(..)
            .map_err(|e| gpu_err(e.to_string()))?;
        let words: &[u32] = bytemuck::cast_slice(&data);
        let mut out = Vec::with_capacity(parts.len());
        let mut at = 0usize;
        for &(_, _, n) in parts {
            out.push(words[at..at + n as usize].to_vec());
            at += n as usize;
        }
        Ok(out)
    }

    pub(super) fn encoder(&self) -> wgpu::CommandEncoder {
        self.device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None })
    }
}
