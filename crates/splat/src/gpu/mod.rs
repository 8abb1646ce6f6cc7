//! The wgpu backend: the CPU rasterizer's rules as WGSL compute kernels.
//!
//! One render is two submissions:
//!
//! 1. `project` (one thread per Gaussian: the splat record, a depth key,
//!    its tile count), a stable radix sort of the depth keys (ties stay in
//!    index order, as on the CPU), `gather` (records in depth order, their
//!    tile counts, the visible count) and an exclusive scan of the counts.
//!    The total number of (tile, splat) pairs and the visible count come
//!    back (8 bytes): they size the pair buffers.
//! 2. `emit` (the pairs, in depth order), a stable radix sort of the pairs
//!    by tile (so each tile's list stays in depth order), `ranges` (each
//!    tile's slice) and the compositing, front to back.
//!
//! `backward` walks the tile lists back to front, adding the raster
//! gradients per splat with a compare-exchange loop (WGSL has no float
//! atomics), then `project_backward` turns them into parameter and pose
//! gradients (one thread per visible Gaussian). The compositing kernels
//! come in two [`Schedule`]s: one thread per pixel with a workgroup
//! reduction before the atomics (GPUs), and one thread per pixel row
//! without barriers (software adapters).
//!
//! Every intermediate buffer stays on the device between `render` and
//! `backward` and is reused (grown, never shrunk) across calls; what comes
//! back is the images, the radii and the gradients, which the optimiser on
//! the host needs. The sort is a 4-bit LSD radix sort in which each thread
//! counts and scatters a chunk of 32 consecutive keys (stable by
//! construction, no workgroup shuffles), with a multi-level 256-wide scan.

mod passes;
mod resources;

use wgpu::util::DeviceExt;

use resources::{Buffers, Pipelines};

use crate::renderer::{
    Gradients, OutputGrads, RenderOutput, RenderSettings, Renderer, Tape, Tapes,
};
use crate::{Camera, GaussianModel, SplatError};

/// Words of the uniform block (`struct U` in `common.wgsl`).
const UWORDS: usize = 44;
/// Word offsets of the uniform block's integer fields (`struct U`): the
/// element count of a 1-D kernel, the SH degree and coefficients per
/// Gaussian, the tile grid, the image size, a radix pass's shift and chunk
/// count, and the gradient record's stride.
const U_N: usize = 32;
const U_SH_DEGREE: usize = 33;
const U_K: usize = 34;
const U_TILES_X: usize = 35;
const U_TILES_Y: usize = 36;
const U_W_PX: usize = 37;
const U_H_PX: usize = 38;
const U_SHIFT: usize = 40;
const U_BLOCKS: usize = 41;
const U_STRIDE: usize = 43;
/// Words of a projected splat (`struct Splat`).
const SPLAT_WORDS: u64 = 16;
/// Raster gradients per visible splat.
const RGRAD: u64 = 10;
/// Words of a per-Gaussian gradient record before its SH coefficients.
const GRAD_HEAD: usize = 21;
/// Keys per radix-sort chunk (`CHUNK` in the sort kernels).
const CHUNK: u32 = 32;
/// Tile edge (`TILE`).
const TILE: usize = 16;

/// How the compositing kernels map threads to pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Schedule {
    /// One thread per pixel row of a 16x16 tile. Forward skips a Gaussian
    /// whose pixel box misses the row with one comparison; backward sums
    /// the row's contributions and adds them with one atomic per value
    /// (compare-exchange loops). No barriers: the default on software
    /// adapters (lavapipe), where barriers are expensive and atomics do
    /// not contend.
    Rows,
    /// One thread per pixel, a workgroup per tile (gsplat's layout).
    /// Backward walks the tile's list in step and sums each Gaussian's
    /// contributions in workgroup memory before one atomic per value. The
    /// default on GPUs, where 256 threads adding to one address would
    /// serialise.
    Tiles,
}

/// What `backward` needs from the last `render`.
struct State {
    tape: Tape,
    n: usize,
    camera: Camera,
    visible: u32,
    uniform: [u32; UWORDS],
    /// The last render's buffers that `backward` reads: the model, the
    /// depth order, the splats in it, the tile lists and ranges, and each
    /// pixel's final transmittance and last Gaussian.
    params: wgpu::Buffer,
    sh: wgpu::Buffer,
    ids: wgpu::Buffer,
    sorted: wgpu::Buffer,
    pair_vals: wgpu::Buffer,
    ranges: wgpu::Buffer,
    t_final: wgpu::Buffer,
    last: wgpu::Buffer,
}

/// The GPU rasterizer, on any adapter wgpu finds (Vulkan, Metal, DX12;
/// Mesa's lavapipe on a machine without a GPU).
///
/// Same rules and outputs as [`CpuRenderer`](crate::CpuRenderer): images
/// agree to float rounding (the GPU compiler may fuse multiply-adds, which
/// can flip a threshold decision on a rare pixel), gradients to 1e-3
/// relative. Gradient accumulation uses atomics, so the last bits of a
/// gradient can differ between runs.
pub struct WgpuRenderer {
    device: wgpu::Device,
    queue: wgpu::Queue,
    info: wgpu::AdapterInfo,
    limits: wgpu::Limits,
    pipes: Pipelines,
    bufs: Buffers,
    state: Option<State>,
    tapes: Tapes,
    schedule: Schedule,
}

impl WgpuRenderer {
    /// Opens the preferred adapter (a discrete GPU first, a software one
    /// last); the error says why none could be used.
    pub fn new() -> Result<Self, SplatError> {
        Self::on(probe()?)
    }

    /// Opens a device on `adapter` and compiles the kernels.
    fn on(adapter: wgpu::Adapter) -> Result<Self, SplatError> {
        let info = adapter.get_info();
        let limits = adapter.limits();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("gsgtrack"),
            required_features: wgpu::Features::empty(),
            required_limits: limits.clone(),
            ..Default::default()
        }))
        .map_err(|e| SplatError::Gpu(format!("{}: cannot open the device: {e}", info.name)))?;
        let pipes = Pipelines::new(&device);
        let schedule = if info.device_type == wgpu::DeviceType::Cpu {
            Schedule::Rows
        } else {
            Schedule::Tiles
        };
        Ok(Self {
            device,
            queue,
            info,
            limits,
            pipes,
            bufs: Buffers::default(),
            state: None,
            tapes: Tapes::default(),
            schedule,
        })
    }

    /// Opens the preferred adapter if it is a hardware one; otherwise says
    /// which adapter there is (a software one) or why there is none. Cheaper
    /// than [`new`](Self::new) when the answer is no: no device is opened
    /// and no kernel compiled.
    pub fn hardware() -> Result<Result<Self, String>, SplatError> {
        let adapter = match probe() {
            Ok(a) => a,
            Err(e) => return Ok(Err(e.to_string())),
        };
        let info = adapter.get_info();
        if info.device_type == wgpu::DeviceType::Cpu {
            return Ok(Err(format!(
                "the only adapter, {}, is a software one",
                describe(&info)
            )));
        }
        Self::on(adapter).map(Ok)
    }

    /// The adapter in use: name, type and backend.
    pub fn adapter(&self) -> String {
        describe(&self.info)
    }

    /// The compositing kernels' schedule (chosen from the adapter type).
    pub fn schedule(&self) -> Schedule {
        self.schedule
    }

    /// Overrides the schedule. Both give the same images and the same
    /// gradients up to the order of float additions.
    pub fn set_schedule(&mut self, s: Schedule) {
        self.schedule = s;
    }
}

/// The preferred adapter.
fn probe() -> Result<wgpu::Adapter, SplatError> {
    let instance =
        wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
        power_preference: wgpu::PowerPreference::HighPerformance,
        ..Default::default()
    }))
    .map_err(|e| {
        SplatError::Gpu(format!(
            "no GPU adapter found ({e}); on Debian or Ubuntu `apt-get install \
             mesa-vulkan-drivers libvulkan1` gives a software one (lavapipe)"
        ))
    })
}

/// Name, type and backend of an adapter.
fn describe(info: &wgpu::AdapterInfo) -> String {
    format!("{} ({:?}, {:?})", info.name, info.device_type, info.backend)
}

/// The uniform block for a camera, settings and model.
fn uniform(camera: &Camera, settings: &RenderSettings, model: &GaussianModel) -> [u32; UWORDS] {
    let cam = crate::cpu::CamParams::new(camera, settings.eps2d);
    let mut f = [0f32; UWORDS];
    for i in 0..3 {
        for j in 0..3 {
            f[4 * i + j] = cam.r[i][j];
        }
        f[4 * i + 3] = cam.t[i];
    }
    f[12..20].copy_from_slice(&[
        cam.fx, cam.fy, cam.cx, cam.cy, cam.width, cam.height, cam.eps2d, cam.near,
    ]);
    f[20..23].copy_from_slice(&cam.center);
    f[24..28].copy_from_slice(&[cam.lim_x.0, cam.lim_x.1, cam.lim_y.0, cam.lim_y.1]);
    f[28..31].copy_from_slice(&settings.background);
    let mut u = f.map(f32::to_bits);
    let k = model.sh_rest_len() as u32;
    u[U_N] = model.len() as u32;
    u[U_SH_DEGREE] = model.sh_degree as u32;
    u[U_K] = k;
    u[U_TILES_X] = camera.width.div_ceil(TILE) as u32;
    u[U_TILES_Y] = camera.height.div_ceil(TILE) as u32;
    u[U_W_PX] = camera.width as u32;
    u[U_H_PX] = camera.height as u32;
    u[U_STRIDE] = GRAD_HEAD as u32 + k;
    u
}

impl Renderer for WgpuRenderer {
    fn name(&self) -> String {
        format!("wgpu ({})", self.adapter())
    }

    fn render(
        &mut self,
        model: &GaussianModel,
        camera: &Camera,
        settings: &RenderSettings,
    ) -> Result<RenderOutput, SplatError> {
        model.validate()?;
        camera.validate()?;
        if model.len() >= (u32::MAX / 32) as usize || camera.pixels() >= (u32::MAX / 8) as usize {
            return Err(SplatError::Size(format!(
                "{} Gaussians at {}x{} is beyond the GPU backend's 32-bit indices",
                model.len(),
                camera.width,
                camera.height
            )));
        }
        let n = model.len() as u32;
        let n64 = u64::from(n);
        let k = model.sh_rest_len();
        let np = camera.pixels() as u64;
        self.check_size("the model", n64 * (GRAD_HEAD + k) as u64)?;
        self.check_size("the image", 5 * np)?;
        let mut u = uniform(camera, settings, model);
        let (tiles_x, tiles_y) = (u[U_TILES_X], u[U_TILES_Y]);
        let tiles = tiles_x * tiles_y;

        let mut params = Vec::with_capacity(14 * model.len());
        for i in 0..model.len() {
            params.extend_from_slice(&model.means[i]);
            params.extend_from_slice(&model.rotations[i]);
            params.extend_from_slice(&model.scale(i));
            params.push(model.opacity(i));
            params.extend_from_slice(&model.colors[i]);
        }
        let d = &self.device;
        let b = &mut self.bufs;
        let params_buf = b.params.get(d, "params", 14 * n64);
        let sh_buf = b.sh.get(d, "sh", (n64 * k as u64).max(1));
        let splats = b.splats.get(d, "splats", SPLAT_WORDS * n64);
        let keys = [b.keys[0].get(d, "keys", n64), b.keys[1].get(d, "keys", n64)];
        let vals = [b.vals[0].get(d, "vals", n64), b.vals[1].get(d, "vals", n64)];
        let counts = b.counts.get(d, "counts", n64);
        let radii = b.radii.get(d, "radii", n64);
        let sorted = b.sorted.get(d, "sorted", SPLAT_WORDS * n64);
        let tcount = b.tcount.get(d, "tcount", n64 + 1);
        let info = b.info.get(d, "info", 4);
        self.queue
            .write_buffer(&params_buf, 0, bytemuck::cast_slice(&params));
        if k > 0 {
            self.queue
                .write_buffer(&sh_buf, 0, bytemuck::cast_slice(&model.sh_rest));
        }

        let mut enc = self.encoder();
        let g = self.groups_1d(n);
        self.dispatch(
            &mut enc,
            &self.pipes.project,
            &u,
            &[
                &params_buf,
                &sh_buf,
                &splats,
                &keys[0],
                &vals[0],
                &counts,
                &radii,
            ],
            g,
        );
        let which = self.sort(&mut enc, &keys, &vals, n, 32);
        let (keys_s, ids) = (keys[which].clone(), vals[which].clone());
        enc.clear_buffer(&info, 0, None);
        self.dispatch(
            &mut enc,
            &self.pipes.gather,
            &u,
            &[&keys_s, &ids, &splats, &counts, &sorted, &tcount, &info],
            self.groups_1d(n + 1),
        );
        self.scan(&mut enc, &tcount, n + 1, 0);
        let back = self.read(enc, &[(&tcount, n64, 1), (&info, 0, 1)])?;
        let (pairs, visible) = (back[0][0], back[1][0]);
        self.check_size("the tile lists", u64::from(pairs))?;

        let d = &self.device;
        let b = &mut self.bufs;
        let pk = [
            b.pair_keys[0].get(d, "pair_keys", u64::from(pairs)),
            b.pair_keys[1].get(d, "pair_keys", u64::from(pairs)),
        ];
        let pv = [
            b.pair_vals[0].get(d, "pair_vals", u64::from(pairs)),
            b.pair_vals[1].get(d, "pair_vals", u64::from(pairs)),
        ];
        let ranges = b.ranges.get(d, "ranges", 2 * u64::from(tiles));
        let image = b.image.get(d, "image", 5 * np);
        let t_final = b.t_final.get(d, "t_final", np);
        let last = b.last.get(d, "last", np);
        let mut enc = self.encoder();
        u[U_N] = visible;
        self.dispatch(
            &mut enc,
            &self.pipes.emit,
            &u,
            &[&sorted, &tcount, &pk[0], &pv[0]],
            self.groups_1d(visible),
        );
        let bits = (32 - tiles.saturating_sub(1).leading_zeros()).max(1);
        let which = self.sort(&mut enc, &pk, &pv, pairs, bits);
        let (pk_s, pv_s) = (pk[which].clone(), pv[which].clone());
        enc.clear_buffer(&ranges, 0, None);
        u[U_N] = pairs;
        self.dispatch(
            &mut enc,
            &self.pipes.ranges,
            &u,
            &[&pk_s, &ranges],
            self.groups_1d(pairs),
        );
        let pipe = match self.schedule {
            Schedule::Rows => &self.pipes.forward_rows,
            Schedule::Tiles => &self.pipes.forward,
        };
        self.dispatch(
            &mut enc,
            pipe,
            &u,
            &[&sorted, &pv_s, &ranges, &image, &t_final, &last],
            (tiles_x, tiles_y),
        );
        let back = self.read(enc, &[(&image, 0, 5 * np), (&radii, 0, n64)])?;
        let img: &[f32] = bytemuck::cast_slice(&back[0]);
        let np = np as usize;
        let out = RenderOutput {
            width: camera.width,
            height: camera.height,
            rgb: img[..3 * np].to_vec(),
            alpha: img[3 * np..4 * np].to_vec(),
            depth: img[4 * np..5 * np].to_vec(),
            visible: visible as usize,
            radii: bytemuck::cast_slice(&back[1]).to_vec(),
            tape: self.tapes.next(),
        };
        u[U_N] = n;
        self.state = Some(State {
            tape: out.tape,
            n: model.len(),
            camera: *camera,
            visible,
            uniform: u,
            params: params_buf,
            sh: sh_buf,
            ids,
            sorted,
            pair_vals: pv_s,
            ranges,
            t_final,
            last,
        });
        Ok(out)
    }

    fn backward(
        &mut self,
        tape: &Tape,
        model: &GaussianModel,
        grads: &OutputGrads<'_>,
    ) -> Result<Gradients, SplatError> {
        let st = crate::renderer::check_backward(
            self.state.as_ref(),
            |st| (st.tape, st.n, &st.camera),
            tape,
            model,
            grads,
        )?;
        let camera = st.camera;
        let np = camera.pixels();
        let mut vgrad = vec![0f32; 5 * np];
        if let Some(v) = grads.rgb {
            vgrad[..3 * np].copy_from_slice(v);
        }
        if let Some(v) = grads.alpha {
            vgrad[3 * np..4 * np].copy_from_slice(v);
        }
        if let Some(v) = grads.depth {
            vgrad[4 * np..].copy_from_slice(v);
        }
        let (n, k) = (model.len(), model.sh_rest_len());
        let stride = GRAD_HEAD + k;
        let mut u = st.uniform;
        let visible = st.visible;
        let d = &self.device;
        let b = &mut self.bufs;
        let vbuf = b.vgrad.get(d, "vgrad", 5 * np as u64);
        let rgrad = b.rgrad.get(d, "rgrad", RGRAD * u64::from(visible));
        let gbuf = b.grads.get(d, "grads", (n * stride) as u64);
        self.queue
            .write_buffer(&vbuf, 0, bytemuck::cast_slice(&vgrad));
        let mut enc = self.encoder();
        enc.clear_buffer(&rgrad, 0, None);
        enc.clear_buffer(&gbuf, 0, None);
        let pipe = match self.schedule {
            Schedule::Rows => &self.pipes.backward_rows,
            Schedule::Tiles => &self.pipes.backward,
        };
        self.dispatch(
            &mut enc,
            pipe,
            &u,
            &[
                &st.sorted,
                &st.pair_vals,
                &st.ranges,
                &st.t_final,
                &st.last,
                &vbuf,
                &rgrad,
            ],
            (u[U_TILES_X], u[U_TILES_Y]),
        );
        u[U_N] = visible;
        self.dispatch(
            &mut enc,
            &self.pipes.project_backward,
            &u,
            &[&st.params, &st.sh, &st.ids, &rgrad, &gbuf],
            self.groups_1d(visible),
        );
        let back = self.read(enc, &[(&gbuf, 0, (n * stride) as u64)])?;
        let g: &[f32] = bytemuck::cast_slice(&back[0]);
        let mut out = Gradients {
            means: Vec::with_capacity(n),
            rotations: Vec::with_capacity(n),
            scales: Vec::with_capacity(n),
            opacities: Vec::with_capacity(n),
            colors: Vec::with_capacity(n),
            sh_rest: Vec::with_capacity(n * k),
            pose: [0.0; 6],
            mean2d_norm: Vec::with_capacity(n),
        };
        for r in g.chunks_exact(stride) {
            out.means.push([r[0], r[1], r[2]]);
            out.rotations.push([r[3], r[4], r[5], r[6]]);
            out.scales.push([r[7], r[8], r[9]]);
            out.opacities.push(r[10]);
            out.colors.push([r[11], r[12], r[13]]);
            out.mean2d_norm.push(r[14]);
            for (p, v) in out.pose.iter_mut().zip(&r[15..21]) {
                *p += f64::from(*v);
            }
            out.sh_rest.extend_from_slice(&r[GRAD_HEAD..]);
        }
        Ok(out)
    }
}
