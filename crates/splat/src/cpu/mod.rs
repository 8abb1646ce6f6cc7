//! The CPU backend: rayon over Gaussians for projection and over bands of
//! 16x16 tiles for compositing.

#[cfg(target_arch = "x86_64")]
mod avx2;
mod project;
mod raster;

use rayon::prelude::*;

// `CamParams` is the wgpu backend's camera too.
pub(crate) use project::{CamParams, rotmat};
use project::{Splat, SplatGrad, project, project_backward};
use raster::{Binning, Forward, bin};

use crate::renderer::{
    Gradients, OutputGrads, RenderOutput, RenderSettings, Renderer, Tape, Tapes,
};
use crate::{Camera, GaussianModel, SplatError};

/// The reference rasterizer, exact to gsplat's rules and the oracles.
///
/// It keeps what the backward pass needs from the last `render` (the
/// projected Gaussians, the tile lists, per-pixel transmittance and the
/// last Gaussian composited), so `backward` must follow a `render` of the
/// same model and camera.
#[derive(Default)]
pub struct CpuRenderer {
    state: Option<State>,
    tapes: Tapes,
}

struct State {
    tape: Tape,
    n: usize,
    camera: Camera,
    settings: RenderSettings,
    cam: CamParams,
    /// Visible splats in depth order, and their Gaussian indices.
    splats: Vec<Splat>,
    ids: Vec<u32>,
    bins: Binning,
    fwd: Forward,
}

impl CpuRenderer {
    /// A renderer using rayon's current thread pool.
    pub fn new() -> Self {
        Self::default()
    }

    /// Pixel-Gaussian pairs the last render examined (the work of the
    /// compositing loop, for throughput figures).
    pub fn last_pixel_evaluations(&self) -> u64 {
        self.state.as_ref().map_or(0, |s| s.fwd.evaluations)
    }
}

/// One field of every Gaussian's gradient, zero for the culled ones.
fn gather<T: Copy + Default + Send>(
    per: &[Option<SplatGrad>],
    f: impl Fn(&SplatGrad) -> T + Sync,
) -> Vec<T> {
    per.par_iter()
        .map(|g| g.as_ref().map_or_else(T::default, &f))
        .collect()
}

/// `x`'s place in `f32::total_cmp`'s order as an unsigned integer.
#[inline]
fn total_order_key(x: f32) -> u32 {
    let b = x.to_bits() as i32;
    // `total_cmp`: flip every bit but the sign of a negative number, then
    // compare as signed; the sign flip makes that an unsigned order.
    ((b ^ (((b >> 31) as u32) >> 1) as i32) as u32) ^ 0x8000_0000
}

impl Renderer for CpuRenderer {
    fn name(&self) -> String {
        format!("cpu ({} threads)", rayon::current_num_threads())
    }

    fn render(
        &mut self,
        model: &GaussianModel,
        camera: &Camera,
        settings: &RenderSettings,
    ) -> Result<RenderOutput, SplatError> {
        model.validate()?;
        camera.validate()?;
        let cam = CamParams::new(camera, settings.eps2d);
        let visible: Vec<(u32, Splat)> = (0..model.len())
            .into_par_iter()
            .filter_map(|i| project(model, i, &cam).map(|s| (i as u32, s)))
            .collect();
        // Depth order, ties by index: one integer key per splat (the
        // depth's `total_cmp` order in the high half, its place in
        // `visible`, which is in index order, in the low half), sorted
        // unstably, since the keys are distinct: the order of a stable sort
        // by `(depth, index)` without moving the splats about.
        let mut keys: Vec<u64> = visible
            .iter()
            .enumerate()
            .map(|(p, (_, s))| (u64::from(total_order_key(s.depth)) << 32) | p as u64)
            .collect();
        keys.sort_unstable();
        let (ids, splats): (Vec<u32>, Vec<Splat>) =
            keys.iter().map(|&k| visible[k as u32 as usize]).unzip();
        let order: Vec<u32> = (0..splats.len() as u32).collect();
        let bins = bin(&splats, &order, camera.width, camera.height);
        let mut fwd = raster::forward(
            &splats,
            &bins,
            camera.width,
            camera.height,
            settings.background,
        );
        let mut radii = vec![0.0; model.len()];
        for (&i, s) in ids.iter().zip(&splats) {
            radii[i as usize] = s.radius;
        }
        let out = RenderOutput {
            width: camera.width,
            height: camera.height,
            rgb: std::mem::take(&mut fwd.rgb),
            alpha: std::mem::take(&mut fwd.alpha),
            depth: std::mem::take(&mut fwd.depth),
            visible: splats.len(),
            radii,
            tape: self.tapes.next(),
        };
        self.state = Some(State {
            tape: out.tape,
            n: model.len(),
            camera: *camera,
            settings: *settings,
            cam,
            splats,
            ids,
            bins,
            fwd,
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
        let (camera, settings) = (&st.camera, &st.settings);
        let raster = raster::backward(
            &st.splats,
            &st.bins,
            &st.fwd,
            camera.width,
            camera.height,
            settings.background,
            grads.rgb,
            grads.alpha,
            grads.depth,
        );
        let n = model.len();
        let k = model.sh_rest_len();
        // Each visible Gaussian's place in depth order (`u32::MAX`: culled),
        // so that the projection's backward runs over the model in index
        // order: it reads the model's arrays in order, and writes every
        // output in parallel instead of scattering them afterwards.
        let mut place = vec![u32::MAX; n];
        for (p, &i) in st.ids.iter().enumerate() {
            place[i as usize] = p as u32;
        }
        let one = |i: usize, sh: &mut [f32]| {
            let p = place[i];
            (p != u32::MAX).then(|| project_backward(model, i, &st.cam, &raster[p as usize], sh))
        };
        let mut sh_rest = vec![0.0; n * k];
        let per: Vec<Option<SplatGrad>> = if k == 0 {
            (0..n).into_par_iter().map(|i| one(i, &mut [])).collect()
        } else {
            sh_rest
                .par_chunks_mut(k)
                .enumerate()
                .map(|(i, sh)| one(i, sh))
                .collect()
        };
        let (hw, hh) = (0.5 * camera.width as f32, 0.5 * camera.height as f32);
        let mut out = Gradients {
            means: gather(&per, |g| g.mean),
            rotations: gather(&per, |g| g.rotation),
            scales: gather(&per, |g| g.scale),
            opacities: gather(&per, |g| g.opacity),
            colors: gather(&per, |g| g.color),
            sh_rest,
            pose: [0.0; 6],
            mean2d_norm: place
                .par_iter()
                .map(|&p| {
                    if p == u32::MAX {
                        return 0.0;
                    }
                    let rg = &raster[p as usize];
                    ((rg.mean2d[0] * hw).powi(2) + (rg.mean2d[1] * hh).powi(2)).sqrt()
                })
                .collect(),
        };
        // The pose's shares summed in depth order, as before.
        for &i in &st.ids {
            if let Some(g) = &per[i as usize] {
                for (p, v) in out.pose.iter_mut().zip(g.pose) {
                    *p += v;
                }
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::total_order_key;

    #[test]
    fn the_sort_key_orders_as_total_cmp() {
        let xs = [
            f32::NEG_INFINITY,
            -3.5,
            -1e-30,
            -0.0,
            0.0,
            1e-38,
            0.25,
            0.5,
            7.0,
            f32::INFINITY,
            f32::NAN,
            -f32::NAN,
        ];
        for a in xs {
            for b in xs {
                assert_eq!(
                    total_order_key(a).cmp(&total_order_key(b)),
                    a.total_cmp(&b),
                    "{a} {b}"
                );
            }
        }
    }
}
