//! Tile binning, front-to-back compositing and its backward pass.
//!
//! Visible Gaussians are sorted by depth once (ties by index) and then
//! binned into 16x16 tiles by a counting sort, which keeps every tile's
//! list in depth order. Tiles are processed in rows of tiles ("bands"),
//! one rayon task per band, each writing its own rows of the images; the
//! backward pass accumulates per (tile, Gaussian) partial gradients in a
//! buffer parallel to the tile lists and reduces them in list order, so the
//! result does not depend on the number of threads.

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
}

/// Evaluates `sigma` and `alpha` of splat `s` at the pixel centre
/// `(px, py)`; `None` when the pixel is skipped (gsplat's rules).
#[inline(always)]
fn alpha_at(s: &Splat, px: f32, py: f32) -> Option<(f32, f32, f32, f32)> {
    let dx = px - s.mean2d[0];
    let dy = py - s.mean2d[1];
    let [a, b, c] = s.conic;
    let sigma = 0.5 * (a * dx * dx + c * dy * dy) + b * dx * dy;
    if sigma < 0.0 {
        return None;
    }
    let g = (-sigma).exp();
    let alpha = (s.opacity * g).min(ALPHA_MAX);
    if alpha < ALPHA_MIN {
        return None;
    }
    Some((alpha, g, dx, dy))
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
    };
    let band = TILE * width;
    out.rgb
        .par_chunks_mut(3 * band)
        .zip(out.alpha.par_chunks_mut(band))
        .zip(out.depth.par_chunks_mut(band))
        .zip(out.t_final.par_chunks_mut(band))
        .zip(out.last.par_chunks_mut(band))
        .enumerate()
        .for_each(|(ty, ((((rgb, alpha), depth), t_final), last))| {
            let y_base = ty * TILE;
            let rows = rgb.len() / (3 * width);
            // Per-pixel state of the whole band.
            let mut t = vec![1.0f32; rows * width];
            let mut done = vec![false; rows * width];
            for tx in 0..bins.tiles_x {
                let tile = ty * bins.tiles_x + tx;
                let x_base = tx * TILE;
                let x_end = (x_base + TILE).min(width);
                let mut remaining = (x_end - x_base) * rows;
                let range = bins.offsets[tile]..bins.offsets[tile + 1];
                for (k, &g) in bins.list[range.clone()].iter().enumerate() {
                    let s = &splats[g as usize];
                    let xa = (s.bbox[0] as usize).max(x_base);
                    let xb = (s.bbox[2] as usize).min(x_end);
                    let ya = (s.bbox[1] as usize).max(y_base);
                    let yb = (s.bbox[3] as usize).min(y_base + rows);
                    for y in ya..yb {
                        let ly = y - y_base;
                        let py = y as f32 + 0.5;
                        for x in xa..xb {
                            let p = ly * width + x;
                            if done[p] {
                                continue;
                            }
                            let Some((a, _, _, _)) = alpha_at(s, x as f32 + 0.5, py) else {
                                continue;
                            };
                            let next_t = t[p] * (1.0 - a);
                            if next_t <= T_MIN {
                                done[p] = true;
                                remaining -= 1;
                                continue;
                            }
                            let w = a * t[p];
                            rgb[3 * p] += w * s.color[0];
                            rgb[3 * p + 1] += w * s.color[1];
                            rgb[3 * p + 2] += w * s.color[2];
                            depth[p] += w * s.depth;
                            t[p] = next_t;
                            last[p] = (k + 1) as u32;
                        }
                    }
                    if remaining == 0 {
                        break;
                    }
                }
            }
            for p in 0..rows * width {
                let tp = t[p];
                t_final[p] = tp;
                alpha[p] = 1.0 - tp;
                for ch in 0..3 {
                    rgb[3 * p + ch] += tp * background[ch];
                }
            }
        });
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
    let _ = height;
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
            let y_end = (y_base + TILE).min(fwd.t_final.len() / width);
            let band_start = bins.offsets[ty * bins.tiles_x];
            for tx in 0..bins.tiles_x {
                let tile = ty * bins.tiles_x + tx;
                let x_base = tx * TILE;
                let x_end = (x_base + TILE).min(width);
                let lo = bins.offsets[tile];
                let list = &bins.list[lo..bins.offsets[tile + 1]];
                // Per-pixel running state, tile-local.
                let tw = x_end - x_base;
                let th = y_end - y_base;
                let mut t_run = [0.0f32; TILE * TILE];
                let mut s_acc = [0.0f32; TILE * TILE];
                let mut last = [0u32; TILE * TILE];
                let mut max_last = 0u32;
                for ly in 0..th {
                    for lx in 0..tw {
                        let p = (y_base + ly) * width + x_base + lx;
                        let lp = ly * TILE + lx;
                        let tf = fwd.t_final[p];
                        t_run[lp] = tf;
                        let mut g_t = 0.0;
                        if let Some(v) = v_rgb {
                            g_t += background[0] * v[3 * p]
                                + background[1] * v[3 * p + 1]
                                + background[2] * v[3 * p + 2];
                        }
                        if let Some(v) = v_alpha {
                            g_t -= v[p];
                        }
                        s_acc[lp] = tf * g_t;
                        last[lp] = fwd.last[p];
                        max_last = max_last.max(fwd.last[p]);
                    }
                }
                for k in (0..max_last as usize).rev() {
                    let s = &splats[list[k] as usize];
                    let xa = (s.bbox[0] as usize).max(x_base);
                    let xb = (s.bbox[2] as usize).min(x_end);
                    let ya = (s.bbox[1] as usize).max(y_base);
                    let yb = (s.bbox[3] as usize).min(y_end);
                    let mut acc = RasterGrad::default();
                    let mut touched = false;
                    for y in ya..yb {
                        let py = y as f32 + 0.5;
                        for x in xa..xb {
                            let lp = (y - y_base) * TILE + (x - x_base);
                            if k as u32 >= last[lp] {
                                continue;
                            }
                            let Some((a, g, dx, dy)) = alpha_at(s, x as f32 + 0.5, py) else {
                                continue;
                            };
                            let p = y * width + x;
                            let one_minus = 1.0 - a;
                            let t_k = t_run[lp] / one_minus;
                            let w = a * t_k;
                            let (vr, vg, vb) = match v_rgb {
                                Some(v) => (v[3 * p], v[3 * p + 1], v[3 * p + 2]),
                                None => (0.0, 0.0, 0.0),
                            };
                            let vd = v_depth.map_or(0.0, |v| v[p]);
                            acc.color[0] += w * vr;
                            acc.color[1] += w * vg;
                            acc.color[2] += w * vb;
                            acc.depth += w * vd;
                            let f =
                                s.color[0] * vr + s.color[1] * vg + s.color[2] * vb + s.depth * vd;
                            let v_a = f * t_k - s_acc[lp] / one_minus;
                            s_acc[lp] += f * w;
                            t_run[lp] = t_k;
                            if s.opacity * g <= ALPHA_MAX {
                                acc.opacity += v_a * g;
                                let v_sigma = -v_a * a;
                                let [ca, cb, cc] = s.conic;
                                acc.conic[0] += 0.5 * dx * dx * v_sigma;
                                acc.conic[1] += dx * dy * v_sigma;
                                acc.conic[2] += 0.5 * dy * dy * v_sigma;
                                acc.mean2d[0] -= v_sigma * (ca * dx + cb * dy);
                                acc.mean2d[1] -= v_sigma * (cb * dx + cc * dy);
                            }
                            touched = true;
                        }
                    }
                    if touched {
                        chunk[lo - band_start + k] = acc;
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
