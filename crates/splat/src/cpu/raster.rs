//! Tile binning, front-to-back compositing and its backward pass.
//!
//! Visible Gaussians are sorted by depth once (ties by index) and then
//! binned into 16x16 tiles by a counting sort, which keeps every tile's
//! list in depth order. Tiles are processed in rows of tiles ("bands"),
//! one rayon task per band. Inside a tile every Gaussian is applied to the
//! rows of its pixel box,  with a polynomial `exp`;
//! forward and backward evaluate alpha with the same function, so their
//! decisions agree bit for bit. The backward pass accumulates per (tile,
//! Gaussian) partial gradients in a buffer parallel to the tile lists and
//! reduces them in list order, so the result does not depend on the number
//! of threads.

use rayon::prelude::*;

use super::project::{RasterGrad, Splat};

/// Tile edge in pixels.
pub(crate) const TILE: usize = 16;
const ALPHA_MIN: f32 = 1.0 / 255.0;
const ALPHA_MAX: f32 = 0.999;
const T_MIN: f32 = 1e-4;

/// Per-tile lists of Gaussians in depth order.
#[derive(Clone, Debug, Default)]
pub(crate) struct Binning {
    pub tiles_x: usize,
    pub tiles_y: usize,
    /// `offsets[t]..offsets[t + 1]` is tile `t`'s range in `list`.
    pub offsets: Vec<usize>,
    /// Indices into the splat array.
    pub list: Vec<u32>,
}

#[inline]
fn tile_range(s: &Splat) -> (usize, usize, usize, usize) {
    let [x0, y0, x1, y1] = s.bbox;
    (
        x0 as usize / TILE,
        (x1 as usize - 1) / TILE + 1,
        y0 as usize / TILE,
        (y1 as usize - 1) / TILE + 1,
    )
}

/// Bins the splats `order` (already in depth order) into tiles.
pub(crate) fn bin(splats: &[Splat], order: &[u32], width: usize, height: usize) -> Binning {
    let tiles_x = width.div_ceil(TILE);
    let tiles_y = height.div_ceil(TILE);
    let nt = tiles_x * tiles_y;
    let mut counts = vec![0usize; nt + 1];
    for &g in order {
        let (tx0, tx1, ty0, ty1) = tile_range(&splats[g as usize]);
        for ty in ty0..ty1 {
            for tx in tx0..tx1 {
                counts[ty * tiles_x + tx + 1] += 1;
            }
        }
    }
    for t in 0..nt {
        counts[t + 1] += counts[t];
    }
    let offsets = counts.clone();
    let mut next = counts;
    let mut list = vec![0u32; offsets[nt]];
    for &g in order {
        let (tx0, tx1, ty0, ty1) = tile_range(&splats[g as usize]);
        for ty in ty0..ty1 {
            for tx in tx0..tx1 {
                let t = ty * tiles_x + tx;
                list[next[t]] = g;
                next[t] += 1;
            }
        }
    }
    Binning {
        tiles_x,
        tiles_y,
        offsets,
        list,
    }
}

/// Forward outputs plus what the backward pass needs.
pub(crate) struct Forward {
    pub rgb: Vec<f32>,
    pub alpha: Vec<f32>,
    pub depth: Vec<f32>,
    /// Final transmittance per pixel.
    pub t_final: Vec<f32>,
    /// Per pixel: one past the tile-list position of the last Gaussian
    /// composited (0 if none).
    pub last: Vec<u32>,
    /// Pixel-Gaussian pairs examined.
    pub evaluations: u64,
}

/// `e^(-x)` for `x` in `[0, 30]` (clamped), relative error below 6e-7 on
/// `[0, 6]` (the range of `sigma` that can pass the alpha test):
/// `2^y` with `y = -x log2(e)` split into `n + f`, `|f| <= 1/2`, a degree-7
/// Taylor polynomial of `2^f` and the exponent added to the bits.
#[inline(always)]
fn exp_neg(x: f32) -> f32 {
    let y = -x.clamp(0.0, 30.0) * std::f32::consts::LOG2_E;
    // Round to nearest without a branch (valid for |y| < 2^22).
    let n = (y + 12_582_912.0) - 12_582_912.0;
    let f = (y - n) * std::f32::consts::LN_2;
    let p = 1.0
        + f * (1.0
            + f * (0.5
                + f * (1.0 / 6.0
                    + f * (1.0 / 24.0
                        + f * (1.0 / 120.0 + f * (1.0 / 720.0 + f * (1.0 / 5040.0)))))));
    f32::from_bits((p.to_bits() as i32 + ((n as i32) << 23)) as u32)
}

/// Alpha and `exp(-sigma)` of splat `s` at the centre of pixel column `x`
/// with vertical offset `dy`, and whether gsplat's rules let it composite
/// (`sigma >= 0`, alpha at least 1/255), without branches (the tests are
/// data-dependent and mispredict). Forward and backward call this one
/// function, so their decisions agree bit for bit.
#[inline(always)]
fn alpha_lane(s: &Splat, r: &RowTerms, i: usize) -> (f32, f32, bool) {
    let dx = r.dx0 + i as i32 as f32;
    let sigma = r.half_a * dx * dx + r.b_dy * dx + r.c_term;
    let g = exp_neg(sigma);
    let alpha = (s.opacity * g).min(ALPHA_MAX);
    (
        alpha,
        g,
        (sigma >= 0.0) & (sigma <= s.sigma_cut) & (alpha >= ALPHA_MIN),
    )
}

/// Per-row constants of `sigma = a dx^2 / 2 + b dx dy + c dy^2 / 2`.
struct RowTerms {
    /// `dx` of tile column 0.
    dx0: f32,
    half_a: f32,
    b_dy: f32,
    c_term: f32,
}

impl RowTerms {
    #[inline(always)]
    fn new(s: &Splat, x_base: usize, dy: f32) -> Self {
        let [a, b, c] = s.conic;
        Self {
            dx0: x_base as i32 as f32 + 0.5 - s.mean2d[0],
            half_a: 0.5 * a,
            b_dy: b * dy,
            c_term: 0.5 * c * dy * dy,
        }
    }
}

/// Columns `[lo, hi)` (tile-relative) of row offset `dy` where `s` can pass
/// the alpha test: the chord of the ellipse `sigma <= sigma_cut`, widened by
/// a pixel (the exact per-pixel test still decides), within `[lo, hi)`.
#[inline(always)]
fn row_span(s: &Splat, x_base: usize, dy: f32, lo: usize, hi: usize) -> (usize, usize) {
    let [a, b, c] = s.conic;
    // 0.5 a dx^2 + b dy dx + 0.5 c dy^2 - cut = 0.
    let disc = b * b * dy * dy - a * (c * dy * dy - 2.0 * s.sigma_cut);
    if disc < 0.0 || a <= 0.0 {
        return (lo, lo);
    }
    let sq = disc.sqrt();
    let x0 = s.mean2d[0] + (-b * dy - sq) / a - 1.0;
    let x1 = s.mean2d[0] + (-b * dy + sq) / a + 1.0;
    // Pixel i has its centre at x_base + i + 0.5.
    let first = (x0 - 0.5 - x_base as f32).ceil().max(lo as f32);
    let last = (x1 - 0.5 - x_base as f32).floor().min(hi as f32 - 1.0);
    if last < first {
        (lo, lo)
    } else {
        (first as usize, last as usize + 1)
    }
}

/// Lane range `[lo, hi)` of `s`'s box in the tile row starting at `x_base`.
#[inline]
fn lane_range(s: &Splat, x_base: usize, x_end: usize) -> (usize, usize) {
    let lo = (s.bbox[0] as usize).max(x_base) - x_base;
    let hi = (s.bbox[2] as usize).min(x_end).max(x_base) - x_base;
    (lo, hi)
}

/// Composites every tile.
pub(crate) fn forward(
    splats: &[Splat],
    bins: &Binning,
    width: usize,
    height: usize,
    background: [f32; 3],
) -> Forward {
    let n = width * height;
    let mut out = Forward {
        rgb: vec![0.0; 3 * n],
        alpha: vec![0.0; n],
        depth: vec![0.0; n],
        t_final: vec![0.0; n],
        last: vec![0; n],
        evaluations: 0,
    };
    let band = TILE * width;
    out.evaluations = out
        .rgb
        .par_chunks_mut(3 * band)
        .zip(out.alpha.par_chunks_mut(band))
        .zip(out.depth.par_chunks_mut(band))
        .zip(out.t_final.par_chunks_mut(band))
        .zip(out.last.par_chunks_mut(band))
        .enumerate()
        .map(|(ty, ((((rgb, alpha), depth), t_final), last))| {
            let mut evaluations = 0u64;
            let y_base = ty * TILE;
            let rows = alpha.len() / width;
            for tx in 0..bins.tiles_x {
                let tile = ty * bins.tiles_x + tx;
                let x_base = tx * TILE;
                let x_end = (x_base + TILE).min(width);
                // Tile-local state, row-major 16x16.
                let mut t = [1.0f32; TILE * TILE];
                let mut cr = [0.0f32; TILE * TILE];
                let mut cg = [0.0f32; TILE * TILE];
                let mut cb = [0.0f32; TILE * TILE];
                let mut cd = [0.0f32; TILE * TILE];
                let mut done = [false; TILE * TILE];
                let mut lastk = [0u32; TILE * TILE];
                let mut remaining = (x_end - x_base) * rows;
                let mut row_left = [x_end - x_base; TILE];
                let list = &bins.list[bins.offsets[tile]..bins.offsets[tile + 1]];
                for (k, &gi) in list.iter().enumerate() {
                    let s = &splats[gi as usize];
                    let (lo, hi) = lane_range(s, x_base, x_end);
                    let ya = (s.bbox[1] as usize).max(y_base);
                    let yb = (s.bbox[3] as usize).min(y_base + rows);
                    let mut stopped = 0;
                    for y in ya..yb {
                        let row = (y - y_base) * TILE;
                        let dy = y as f32 + 0.5 - s.mean2d[1];
                        let (rlo, rhi) = row_span(s, x_base, dy, lo, hi);
                        evaluations += (rhi - rlo) as u64;
                        let terms = RowTerms::new(s, x_base, dy);
                        // Branch-free: the tests are data-dependent and
                        // mispredict; selects keep the pipeline full.
                        if row_left[y - y_base] == 0 {
                            continue;
                        }
                        for i in rlo..rhi {
                            let p = row + i;
                            if done[p] {
                                continue;
                            }
                            let (a, _, valid) = alpha_lane(s, &terms, i);
                            if !valid {
                                continue;
                            }
                            let tp = t[p];
                            let next_t = tp * (1.0 - a);
                            let stop = valid & (next_t <= T_MIN);
                            let used = valid & !stop;
                            let w = if used { a * tp } else { 0.0 };
                            cr[p] += w * s.color[0];
                            cg[p] += w * s.color[1];
                            cb[p] += w * s.color[2];
                            cd[p] += w * s.depth;
                            t[p] = if used { next_t } else { tp };
                            lastk[p] = if used { (k + 1) as u32 } else { lastk[p] };
                            done[p] |= stop;
                            row_left[y - y_base] -= usize::from(stop);
                            stopped += usize::from(stop);
                        }
                    }
                    remaining -= stopped;
                    if remaining == 0 {
                        break;
                    }
                }
                for ly in 0..rows {
                    for lx in 0..x_end - x_base {
                        let (lp, p) = (ly * TILE + lx, ly * width + x_base + lx);
                        let tp = t[lp];
                        t_final[p] = tp;
                        alpha[p] = 1.0 - tp;
                        depth[p] = cd[lp];
                        last[p] = lastk[lp];
                        rgb[3 * p] = cr[lp] + tp * background[0];
                        rgb[3 * p + 1] = cg[lp] + tp * background[1];
                        rgb[3 * p + 2] = cb[lp] + tp * background[2];
                    }
                }
            }
            evaluations
        })
        .sum();
    let _ = height;
    out
}

/// Backward of [`forward`]: per-splat raster gradients (indexed like
/// `splats`), accumulated in a fixed order.
#[allow(clippy::too_many_arguments)]
pub(crate) fn backward(
    splats: &[Splat],
    bins: &Binning,
    fwd: &Forward,
    width: usize,
    height: usize,
    background: [f32; 3],
    v_rgb: Option<&[f32]>,
    v_alpha: Option<&[f32]>,
    v_depth: Option<&[f32]>,
) -> Vec<RasterGrad> {
    // One partial gradient per tile-list entry, split by bands.
    let mut partial = vec![RasterGrad::default(); bins.list.len()];
    let mut band_chunks: Vec<&mut [RasterGrad]> = Vec::with_capacity(bins.tiles_y);
    let mut rest: &mut [RasterGrad] = &mut partial;
    for ty in 0..bins.tiles_y {
        let start = bins.offsets[ty * bins.tiles_x];
        let end = bins.offsets[(ty + 1) * bins.tiles_x];
        let (head, tail) = rest.split_at_mut(end - start);
        band_chunks.push(head);
        rest = tail;
    }
    band_chunks
        .into_par_iter()
        .enumerate()
        .for_each(|(ty, chunk)| {
            let y_base = ty * TILE;
            let y_end = (y_base + TILE).min(height);
            let band_start = bins.offsets[ty * bins.tiles_x];
            for tx in 0..bins.tiles_x {
                let tile = ty * bins.tiles_x + tx;
                let x_base = tx * TILE;
                let x_end = (x_base + TILE).min(width);
                let lo_list = bins.offsets[tile];
                let list = &bins.list[lo_list..bins.offsets[tile + 1]];
                // Per-pixel running state and image gradients, tile-local.
                let mut t_run = [0.0f32; TILE * TILE];
                let mut s_acc = [0.0f32; TILE * TILE];
                let mut last = [0u32; TILE * TILE];
                let mut vr = [0.0f32; TILE * TILE];
                let mut vg = [0.0f32; TILE * TILE];
                let mut vb = [0.0f32; TILE * TILE];
                let mut vd = [0.0f32; TILE * TILE];
                let mut max_last = 0u32;
                for y in y_base..y_end {
                    for x in x_base..x_end {
                        let p = y * width + x;
                        let lp = (y - y_base) * TILE + (x - x_base);
                        let tf = fwd.t_final[p];
                        t_run[lp] = tf;
                        let mut g_t = 0.0;
                        if let Some(v) = v_rgb {
                            vr[lp] = v[3 * p];
                            vg[lp] = v[3 * p + 1];
                            vb[lp] = v[3 * p + 2];
                            g_t += background[0] * vr[lp]
                                + background[1] * vg[lp]
                                + background[2] * vb[lp];
                        }
                        if let Some(v) = v_alpha {
                            g_t -= v[p];
                        }
                        if let Some(v) = v_depth {
                            vd[lp] = v[p];
                        }
                        s_acc[lp] = tf * g_t;
                        last[lp] = fwd.last[p];
                        max_last = max_last.max(fwd.last[p]);
                    }
                }
                for k in (0..max_last as usize).rev() {
                    let s = &splats[list[k] as usize];
                    let (lo, hi) = lane_range(s, x_base, x_end);
                    let ya = (s.bbox[1] as usize).max(y_base);
                    let yb = (s.bbox[3] as usize).min(y_end);
                    let [ca, cb, cc] = s.conic;
                    // Lane accumulators, reduced once per Gaussian.
                    let mut a_col = [[0.0f32; TILE]; 3];
                    let mut a_depth = [0.0f32; TILE];
                    let mut a_op = [0.0f32; TILE];
                    let mut a_conic = [[0.0f32; TILE]; 3];
                    let mut a_mean = [[0.0f32; TILE]; 2];
                    let mut any = false;
                    for y in ya..yb {
                        let row = (y - y_base) * TILE;
                        let dy = y as f32 + 0.5 - s.mean2d[1];
                        let (rlo, rhi) = row_span(s, x_base, dy, lo, hi);
                        let terms = RowTerms::new(s, x_base, dy);
                        for i in rlo..rhi {
                            let p = row + i;
                            let (a, g, ok) = alpha_lane(s, &terms, i);
                            let used = ok & ((k as u32) < last[p]);
                            any |= used;
                            let one_minus = 1.0 - a;
                            let t_k = t_run[p] / one_minus;
                            let w = if used { a * t_k } else { 0.0 };
                            a_col[0][i] += w * vr[p];
                            a_col[1][i] += w * vg[p];
                            a_col[2][i] += w * vb[p];
                            a_depth[i] += w * vd[p];
                            let f = s.color[0] * vr[p]
                                + s.color[1] * vg[p]
                                + s.color[2] * vb[p]
                                + s.depth * vd[p];
                            s_acc[p] += f * w;
                            let v_a = f * t_k - (s_acc[p] - f * w) / one_minus;
                            t_run[p] = if used { t_k } else { t_run[p] };
                            // No gradient through alpha where it is clamped at 0.999.
                            let v_a = if used & (s.opacity * g <= ALPHA_MAX) {
                                v_a
                            } else {
                                0.0
                            };
                            a_op[i] += v_a * g;
                            let v_sigma = -v_a * a;
                            let dx = terms.dx0 + i as i32 as f32;
                            a_conic[0][i] += 0.5 * dx * dx * v_sigma;
                            a_conic[1][i] += dx * dy * v_sigma;
                            a_conic[2][i] += 0.5 * dy * dy * v_sigma;
                            a_mean[0][i] -= v_sigma * (ca * dx + cb * dy);
                            a_mean[1][i] -= v_sigma * (cb * dx + cc * dy);
                        }
                    }
                    if any {
                        let sum = |v: &[f32; TILE]| v.iter().sum::<f32>();
                        chunk[lo_list - band_start + k] = RasterGrad {
                            mean2d: [sum(&a_mean[0]), sum(&a_mean[1])],
                            conic: [sum(&a_conic[0]), sum(&a_conic[1]), sum(&a_conic[2])],
                            depth: sum(&a_depth),
                            opacity: sum(&a_op),
                            color: [sum(&a_col[0]), sum(&a_col[1]), sum(&a_col[2])],
                        };
                    }
                }
            }
        });
    let mut out = vec![RasterGrad::default(); splats.len()];
    for (&g, pg) in bins.list.iter().zip(&partial) {
        let o = &mut out[g as usize];
        o.mean2d[0] += pg.mean2d[0];
        o.mean2d[1] += pg.mean2d[1];
        for c in 0..3 {
            o.conic[c] += pg.conic[c];
            o.color[c] += pg.color[c];
        }
        o.depth += pg.depth;
        o.opacity += pg.opacity;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_exp_is_accurate() {
        let mut worst = 0.0f64;
        // The range in use: sigma up to ln(255) and a margin.
        for i in 0..200_000 {
            let x = i as f32 * 6.0 / 200_000.0;
            let got = f64::from(exp_neg(x));
            let want = (-f64::from(x)).exp();
            worst = worst.max((got - want).abs() / want);
        }
        assert!(worst < 6e-7, "relative error {worst}");
        assert_eq!(exp_neg(-1.0), 1.0);
        assert!(exp_neg(100.0) > 0.0 && exp_neg(100.0) < 1e-12);
    }
}
