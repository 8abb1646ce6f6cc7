//! Tile binning, front-to-back compositing and its backward pass.
//!
//! Visible Gaussians are sorted by depth once (ties by index) and then
//! binned into 16x16 tiles by a counting sort, which keeps every tile's
//! list in depth order. Tiles are processed in rows of tiles ("bands"),
//! one rayon task per band. Inside a tile every Gaussian is applied to the
//! rows of its pixel box that its ellipse meets, with a polynomial `exp`;
//! forward and backward evaluate alpha with the same function, so their
//! decisions agree bit for bit.
//!
//! Each row is one fixed-width loop over the tile's 16 lanes, the pixels
//! outside the Gaussian's span (and, forward, those already opaque)
//! masked by selects rather than skipped by branches, so the compiler
//! vectorises it; masked lanes add exact zeros, so the sums are those of a
//! loop over the span alone. On x86-64 CPUs with AVX2 (checked once at run
//! time) the two row kernels are those of `cpu::avx2`: intrinsics on
//! 8-lane windows of a row, one placed on a span of up to 8 lanes (nearly
//! every span of an object model's small Gaussians), the row's two halves
//! for a wider one, with the same IEEE operations in the same order (no
//! FMA), so every CPU gives the same bits (unit tests compare them on
//! random rows and on whole tiles, and the 60-frame demo sequence tracks
//! to byte-identical poses and model).
//! The tile loops are compiled twice (`forward_tile::<AVX2>`,
//! `backward_tile::<AVX2>`), once inside an AVX2 function, so that the
//! kernels inline into them; there a Gaussian's chords in the tile's 16
//! rows (one square root and two divisions a row) are two 8-lane vectors
//! (`avx2::row_spans`) instead of 16 scalar computations whose results
//! the row loop's branches wait on. Calling AVX2 functions is the
//! workspace's one `unsafe` (`#[target_feature]` functions;
//! `unsafe_code` is denied everywhere else). The backward pass accumulates
//! per (tile, Gaussian) partial gradients in a buffer parallel to the tile
//! lists and reduces them in list order, so the result does not depend on
//! the number of threads.

use rayon::prelude::*;

use super::project::{RasterGrad, Splat};

/// Run-time CPU feature checks (the standard library caches the answer).
#[cfg(target_arch = "x86_64")]
mod simd {
    /// Whether the CPU has AVX2.
    #[inline]
    pub(super) fn avx2() -> bool {
        std::arch::is_x86_feature_detected!("avx2")
    }
}

/// Tile edge in pixels.
pub(crate) const TILE: usize = 16;
pub(super) const ALPHA_MIN: f32 = 1.0 / 255.0;
pub(super) const ALPHA_MAX: f32 = 0.999;
pub(super) const T_MIN: f32 = 1e-4;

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

/// The Taylor coefficients of `2^r = e^(r ln 2)`: `ln(2)^k / k!`.
pub(super) const EXP2_TAYLOR: [f32; 8] = {
    let mut c = [0.0f32; 8];
    let mut v = 1.0f64;
    let mut k = 0;
    while k < 8 {
        c[k] = v as f32;
        k += 1;
        v = v * std::f64::consts::LN_2 / k as f64;
    }
    c
};

/// `e^(-x)` for `x` in `[0, 30]` (clamped), relative error below 6e-7 on
/// `[0, 6]` (the range of `sigma` that can pass the alpha test):
/// `2^y` with `y = -x log2(e)` split into `n + r`, `|r| <= 1/2`, the
/// degree-7 Taylor polynomial of `2^r` and the exponent added to the
/// bits. The polynomial is evaluated by Estrin's scheme (four pairs, then
/// `r^2` and `r^4`), whose chain of dependent operations is half as long
/// as Horner's: the compositing loops wait on this chain, so it sets
/// their speed.
#[inline(always)]
fn exp_neg(x: f32) -> f32 {
    let y = x.clamp(0.0, 30.0) * -std::f32::consts::LOG2_E;
    // Round to nearest without a branch (valid for |y| < 2^22).
    // `y + 1.5 2^23` keeps `round(y)` in the low mantissa bits: its
    // integer is read off the bits (no float-to-int conversion, which
    // keeps the loops that call this vectorisable).
    let shifted = y + 12_582_912.0;
    let n = shifted - 12_582_912.0;
    let n_int = shifted.to_bits() as i32 - 0x4B40_0000;
    let r = y - n;
    let c = EXP2_TAYLOR;
    let (r2, pair) = (r * r, |k: usize| c[k] + c[k + 1] * r);
    let p = (pair(0) + r2 * pair(2)) + (r2 * r2) * (pair(4) + r2 * pair(6));
    f32::from_bits((p.to_bits() as i32 + (n_int << 23)) as u32)
}

/// Alpha and `exp(-sigma)` of splat `s` at the centre of pixel column `x`
/// with vertical offset `dy`, and whether gsplat's rules let it composite
/// (`sigma >= 0`, alpha at least 1/255), without branches (the tests are
/// data-dependent and mispredict). Forward and backward call this one
/// function, so their decisions agree bit for bit.
#[inline(always)]
fn alpha_lane(s: &Splat, r: &RowTerms, lane: f32) -> (f32, f32, bool) {
    let dx = r.dx0 + lane;
    let sigma = r.half_a * dx * dx + r.b_dy * dx + r.c_term;
    let g = exp_neg(sigma);
    let alpha = (s.opacity * g).min(ALPHA_MAX);
    (
        alpha,
        g,
        (sigma >= 0.0) & (sigma <= s.sigma_cut) & (alpha >= ALPHA_MIN),
    )
}

/// Lane `i` as a float: `dx` of lane `i` is `dx0 + LANE[i]`.
pub(super) const LANE: [f32; TILE] = {
    let mut l = [0.0; TILE];
    let mut i = 0;
    while i < TILE {
        l[i] = i as f32;
        i += 1;
    }
    l
};

/// Lane `i` as an integer (comparisons in 32 bits vectorise).
const LANE_I: [i32; TILE] = {
    let mut l = [0; TILE];
    let mut i = 0;
    while i < TILE {
        l[i] = i as i32;
        i += 1;
    }
    l
};

/// Per-row constants of `sigma = a dx^2 / 2 + b dx dy + c dy^2 / 2`.
pub(super) struct RowTerms {
    /// `dx` of tile column 0.
    pub(super) dx0: f32,
    pub(super) half_a: f32,
    pub(super) b_dy: f32,
    pub(super) c_term: f32,
}

impl RowTerms {
    #[inline(always)]
    pub(super) fn new(s: &Splat, x_base: usize, dy: f32) -> Self {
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
    let first = (-floor(-(x0 - 0.5 - x_base as f32))).max(lo as f32);
    let last = floor(x1 - 0.5 - x_base as f32).min(hi as f32 - 1.0);
    if last < first {
        (lo, lo)
    } else {
        (first as usize, last as usize + 1)
    }
}

/// [`row_span`] of every row `ya..yb` of the tile whose first row is
/// `y_base` (the other rows are left empty): `[first, last)` columns, the
/// row's index `y - y_base`. With `AVX2` the 16 rows are computed as two
/// 8-lane vectors, the same operations as [`row_span`]'s, so the spans
/// are the same.
#[inline(always)]
fn row_spans<const AVX2: bool>(
    s: &Splat,
    x_base: usize,
    y_base: usize,
    (ya, yb): (usize, usize),
    (lo, hi): (usize, usize),
) -> Spans {
    #[cfg(target_arch = "x86_64")]
    if AVX2 {
        // SAFETY: `AVX2` is true only in the `*_tile_avx2` functions,
        // called after checking that the CPU has the feature.
        #[allow(unsafe_code)]
        return unsafe { super::avx2::row_spans(s, x_base, y_base, lo, hi) };
    }
    let mut out = Spans {
        first: [0; TILE],
        end: [0; TILE],
    };
    for y in ya..yb {
        let dy = y as f32 + 0.5 - s.mean2d[1];
        let (a, b) = row_span(s, x_base, dy, lo, hi);
        out.first[y - y_base] = a as i32;
        out.end[y - y_base] = b as i32;
    }
    out
}

/// The column spans `[first, end)` of a tile's 16 rows.
pub(super) struct Spans {
    pub(super) first: [i32; TILE],
    pub(super) end: [i32; TILE],
}

/// `x.floor()` without the library call that baseline x86-64 (no SSE4.1
/// `roundss`) makes of it: exact below 2^23 in magnitude (only the sign
/// of a zero result may differ), the library's beyond and for NaN.
#[inline(always)]
fn floor(x: f32) -> f32 {
    if x.abs() < 8_388_608.0 {
        let t = x as i32 as f32;
        if t > x { t - 1.0 } else { t }
    } else {
        x.floor()
    }
}

/// Lane range `[lo, hi)` of `s`'s box in the tile row starting at `x_base`.
#[inline]
fn lane_range(s: &Splat, x_base: usize, x_end: usize) -> (usize, usize) {
    let lo = (s.bbox[0] as usize).max(x_base) - x_base;
    let hi = (s.bbox[2] as usize).min(x_end).max(x_base) - x_base;
    (lo, hi)
}

/// A tile's compositing state, one array of 16 lanes per row.
pub(super) struct TileState {
    /// Transmittance.
    pub(super) t: [[f32; TILE]; TILE],
    /// Accumulated colour and depth.
    pub(super) cr: [[f32; TILE]; TILE],
    pub(super) cg: [[f32; TILE]; TILE],
    pub(super) cb: [[f32; TILE]; TILE],
    pub(super) cd: [[f32; TILE]; TILE],
    /// 1 once the pixel's transmittance has fallen below `T_MIN`.
    pub(super) done: [[u32; TILE]; TILE],
    /// One past the list position of the last Gaussian composited.
    pub(super) lastk: [[u32; TILE]; TILE],
}

/// One tile row's compositing arrays, each its own `&mut` (so the
/// compiler knows they do not overlap and vectorises without run-time
/// overlap checks): the accumulated red, green, blue and depth, the
/// transmittance, the finished flags and the last positions.
pub(super) type RowMut<'a> = (
    [&'a mut [f32; TILE]; 4],
    &'a mut [f32; TILE],
    &'a mut [u32; TILE],
    &'a mut [u32; TILE],
);

impl TileState {
    /// Row `ly`'s arrays.
    #[inline(always)]
    pub(super) fn row(&mut self, ly: usize) -> RowMut<'_> {
        (
            [
                &mut self.cr[ly],
                &mut self.cg[ly],
                &mut self.cb[ly],
                &mut self.cd[ly],
            ],
            &mut self.t[ly],
            &mut self.done[ly],
            &mut self.lastk[ly],
        )
    }

    fn new() -> Self {
        Self {
            t: [[1.0; TILE]; TILE],
            cr: [[0.0; TILE]; TILE],
            cg: [[0.0; TILE]; TILE],
            cb: [[0.0; TILE]; TILE],
            cd: [[0.0; TILE]; TILE],
            done: [[0; TILE]; TILE],
            lastk: [[0; TILE]; TILE],
        }
    }
}

/// Composites splat `s` (list position `k1 - 1`) over its `spans` in rows
/// `ya..yb` of the tile at `(x_base, y_base)` whose rows are not yet
/// finished (`row_left`, updated); returns how many pixels it finished.
/// With `AVX2`, `avx2::composite_splat`, the same operations on each pixel.
#[inline(always)]
fn composite_splat<const AVX2: bool>(
    s: &Splat,
    ((x_base, y_base), (ya, yb)): ((usize, usize), (usize, usize)),
    spans: &Spans,
    k1: u32,
    st: &mut TileState,
    row_left: &mut [usize; TILE],
) -> usize {
    #[cfg(target_arch = "x86_64")]
    if AVX2 {
        // SAFETY: `AVX2` is true only in the `*_tile_avx2` functions,
        // called after checking that the CPU has the feature.
        #[allow(unsafe_code)]
        return unsafe {
            super::avx2::composite_splat(s, ((x_base, y_base), (ya, yb)), spans, k1, st, row_left)
        };
    }
    let mut stopped = 0;
    for y in ya..yb {
        let ly = y - y_base;
        let (rlo, rhi) = (spans.first[ly], spans.end[ly]);
        if row_left[ly] == 0 || rlo >= rhi {
            continue;
        }
        let dy = y as f32 + 0.5 - s.mean2d[1];
        let terms = RowTerms::new(s, x_base, dy);
        let stops = composite_lanes(s, &terms, (rlo, rhi), k1, st.row(ly)) as usize;
        row_left[ly] -= stops;
        stopped += stops;
    }
    stopped
}

/// Composites splat `s` (list position `k1 - 1`) over the lanes
/// `span = [lo, hi)` of one tile row; returns how many pixels it
/// finished. All 16 lanes are computed, the span and finished pixels
/// masked: a fixed-width loop of selects that the compiler vectorises.
/// Masked lanes add exact zeros, so the sums are those of a loop over the
/// span alone, bit for bit.
#[inline(always)]
fn composite_lanes(
    s: &Splat,
    terms: &RowTerms,
    (lo, hi): (i32, i32),
    k1: u32,
    ([cr, cg, cb, cd], t, done, lastk): RowMut<'_>,
) -> u32 {
    let mut stops = 0u32;
    for i in 0..TILE {
        let (a, _, ok) = alpha_lane(s, terms, LANE[i]);
        let valid = ok & (LANE_I[i] >= lo) & (LANE_I[i] < hi) & (done[i] == 0);
        let tp = t[i];
        let next_t = tp * (1.0 - a);
        let stop = valid & (next_t <= T_MIN);
        let used = valid & !stop;
        let w = if used { a * tp } else { 0.0 };
        cr[i] += w * s.color[0];
        cg[i] += w * s.color[1];
        cb[i] += w * s.color[2];
        cd[i] += w * s.depth;
        t[i] = if used { next_t } else { tp };
        lastk[i] = if used { k1 } else { lastk[i] };
        done[i] |= u32::from(stop);
        stops += u32::from(stop);
    }
    stops
}

/// A tile's pixel rectangle: columns `x_base..x_end`, rows `y_base..y_end`.
struct TileRect {
    x_base: usize,
    x_end: usize,
    y_base: usize,
    y_end: usize,
}

/// Composites one tile's depth-ordered `list` into `st`, stopping once
/// every pixel is opaque; returns the pixel-Gaussian pairs examined.
/// `AVX2` selects the row kernel at compile time, so that in
/// [`forward_tile_avx2`] the kernels inline into the tile loop.
#[inline(always)]
fn forward_tile<const AVX2: bool>(
    splats: &[Splat],
    list: &[u32],
    r: &TileRect,
    st: &mut TileState,
) -> u64 {
    let TileRect {
        x_base,
        x_end,
        y_base,
        y_end,
    } = *r;
    let mut evaluations = 0u64;
    let mut remaining = (x_end - x_base) * (y_end - y_base);
    let mut row_left = [x_end - x_base; TILE];
    for (k, &gi) in list.iter().enumerate() {
        let s = &splats[gi as usize];
        let (lo, hi) = lane_range(s, x_base, x_end);
        let ya = (s.bbox[1] as usize).max(y_base);
        let yb = (s.bbox[3] as usize).min(y_end);
        let spans = row_spans::<AVX2>(s, x_base, y_base, (ya, yb), (lo, hi));
        for y in ya..yb {
            evaluations += (spans.end[y - y_base] - spans.first[y - y_base]) as u64;
        }
        let rows = ((x_base, y_base), (ya, yb));
        remaining -= composite_splat::<AVX2>(s, rows, &spans, (k + 1) as u32, st, &mut row_left);
        if remaining == 0 {
            break;
        }
    }
    evaluations
}

/// [`forward_tile`] compiled for AVX2, its kernels inlined.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn forward_tile_avx2(splats: &[Splat], list: &[u32], r: &TileRect, st: &mut TileState) -> u64 {
    forward_tile::<true>(splats, list, r, st)
}

/// [`forward_tile`] with the AVX2 kernels where the CPU has them.
fn forward_tile_any(splats: &[Splat], list: &[u32], r: &TileRect, st: &mut TileState) -> u64 {
    #[cfg(target_arch = "x86_64")]
    if simd::avx2() {
        // SAFETY: the function's only requirement is the AVX2 feature,
        // which the CPU has (checked at run time).
        #[allow(unsafe_code)]
        return unsafe { forward_tile_avx2(splats, list, r, st) };
    }
    forward_tile::<false>(splats, list, r, st)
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
                let list = &bins.list[bins.offsets[tile]..bins.offsets[tile + 1]];
                let rect = TileRect {
                    x_base,
                    x_end,
                    y_base,
                    y_end: y_base + rows,
                };
                let mut st = TileState::new();
                evaluations += forward_tile_any(splats, list, &rect, &mut st);
                for ly in 0..rows {
                    for lx in 0..x_end - x_base {
                        let p = ly * width + x_base + lx;
                        let tp = st.t[ly][lx];
                        t_final[p] = tp;
                        alpha[p] = 1.0 - tp;
                        depth[p] = st.cd[ly][lx];
                        last[p] = st.lastk[ly][lx];
                        rgb[3 * p] = st.cr[ly][lx] + tp * background[0];
                        rgb[3 * p + 1] = st.cg[ly][lx] + tp * background[1];
                        rgb[3 * p + 2] = st.cb[ly][lx] + tp * background[2];
                    }
                }
            }
            evaluations
        })
        .sum();
    let _ = height;
    out
}

/// The backward pass's per-lane gradient accumulators of one Gaussian.
#[derive(Clone, Copy)]
pub(super) enum Acc {
    Red,
    Green,
    Blue,
    Depth,
    Opacity,
    ConicA,
    ConicB,
    ConicC,
    MeanX,
    MeanY,
}

/// Number of [`Acc`] accumulators.
pub(super) const ACC: usize = 10;

/// The backward of splat `s` (list position `k`) over the lanes `span` of
/// one tile row at vertical offset `dy`: updates the row's running
/// transmittance and suffix sums `(t_run, s_acc)` where the splat was
/// composited (`k < last`), adds its gradients to `acc` from the image
/// gradients `v` (red, green, blue, depth); whether any lane was used. All
/// 16 lanes computed, the rest masked, as in [`composite_lanes`] (masked
/// lanes add exact zeros).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn backward_lanes(
    s: &Splat,
    terms: &RowTerms,
    dy: f32,
    (lo, hi): (i32, i32),
    k: u32,
    (t_run, s_acc, last): (&mut [f32; TILE], &mut [f32; TILE], &[u32; TILE]),
    [vr, vg, vb, vd]: [&[f32; TILE]; 4],
    acc: &mut [[f32; TILE]; ACC],
) -> bool {
    let [ca, cb, cc] = s.conic;
    let mut any = 0u32;
    for i in 0..TILE {
        let (a, g, ok) = alpha_lane(s, terms, LANE[i]);
        let used = ok & (LANE_I[i] >= lo) & (LANE_I[i] < hi) & (k < last[i]);
        any |= u32::from(used);
        let ra = 1.0 / (1.0 - a);
        let t_k = t_run[i] * ra;
        let w = if used { a * t_k } else { 0.0 };
        acc[Acc::Red as usize][i] += w * vr[i];
        acc[Acc::Green as usize][i] += w * vg[i];
        acc[Acc::Blue as usize][i] += w * vb[i];
        acc[Acc::Depth as usize][i] += w * vd[i];
        let f = s.color[0] * vr[i] + s.color[1] * vg[i] + s.color[2] * vb[i] + s.depth * vd[i];
        // gsplat's form: `1 / (1 - alpha)` once, and the suffix sum of the
        // splats behind this one (before its own term is added).
        let v_a = f * t_k - s_acc[i] * ra;
        s_acc[i] += f * w;
        t_run[i] = if used { t_k } else { t_run[i] };
        // No gradient through alpha where it is clamped at 0.999.
        let v_a = if used & (s.opacity * g <= ALPHA_MAX) {
            v_a
        } else {
            0.0
        };
        acc[Acc::Opacity as usize][i] += v_a * g;
        let v_sigma = -v_a * a;
        let dx = terms.dx0 + LANE[i];
        acc[Acc::ConicA as usize][i] += 0.5 * dx * dx * v_sigma;
        acc[Acc::ConicB as usize][i] += dx * dy * v_sigma;
        acc[Acc::ConicC as usize][i] += 0.5 * dy * dy * v_sigma;
        acc[Acc::MeanX as usize][i] -= v_sigma * (ca * dx + cb * dy);
        acc[Acc::MeanY as usize][i] -= v_sigma * (cb * dx + cc * dy);
    }
    any != 0
}

/// A tile's backward state: per pixel the running transmittance, the
/// suffix sums, one past the last Gaussian composited, and the image
/// gradients (red, green, blue, depth), one array of 16 lanes per row.
pub(super) struct BackTile {
    pub(super) t_run: [[f32; TILE]; TILE],
    pub(super) s_acc: [[f32; TILE]; TILE],
    pub(super) last: [[u32; TILE]; TILE],
    pub(super) v: [[[f32; TILE]; TILE]; 4],
}

/// The backward of splat `s` (list position `k`) over the rows `ya..yb`
/// of the tile at `(x_base, y_base)`, each row's columns `spans`, into the
/// lane accumulators `acc` (zero on entry), row by row; whether any lane
/// was used.
#[inline(always)]
fn backward_splat<const AVX2: bool>(
    s: &Splat,
    ((x_base, y_base), (ya, yb)): ((usize, usize), (usize, usize)),
    spans: &Spans,
    k: u32,
    bt: &mut BackTile,
    acc: &mut [[f32; TILE]; ACC],
) -> bool {
    #[cfg(target_arch = "x86_64")]
    if AVX2 {
        // SAFETY: `AVX2` is true only in the `*_tile_avx2` functions,
        // called after checking that the CPU has the feature.
        #[allow(unsafe_code)]
        return unsafe {
            super::avx2::backward_splat(s, ((x_base, y_base), (ya, yb)), spans, k, bt, acc)
        };
    }
    let mut any = false;
    for y in ya..yb {
        let ly = y - y_base;
        let (rlo, rhi) = (spans.first[ly], spans.end[ly]);
        if rlo >= rhi {
            continue;
        }
        let dy = y as f32 + 0.5 - s.mean2d[1];
        let terms = RowTerms::new(s, x_base, dy);
        let v = &bt.v;
        let row = (&mut bt.t_run[ly], &mut bt.s_acc[ly], &bt.last[ly]);
        let v = [&v[0][ly], &v[1][ly], &v[2][ly], &v[3][ly]];
        any |= backward_lanes(s, &terms, dy, (rlo, rhi), k, row, v, acc);
    }
    any
}

/// The backward of one tile: walks `list` (the tile's Gaussians up to the
/// last one composited anywhere in it) back to front, writing each
/// Gaussian's partial gradient to `out` (parallel to `list`) where it
/// touched a pixel. `AVX2` as in [`forward_tile`].
#[inline(always)]
fn backward_tile<const AVX2: bool>(
    splats: &[Splat],
    list: &[u32],
    r: &TileRect,
    bt: &mut BackTile,
    out: &mut [RasterGrad],
) {
    let TileRect {
        x_base,
        x_end,
        y_base,
        y_end,
    } = *r;
    for k in (0..list.len()).rev() {
        let s = &splats[list[k] as usize];
        let (lo, hi) = lane_range(s, x_base, x_end);
        let ya = (s.bbox[1] as usize).max(y_base);
        let yb = (s.bbox[3] as usize).min(y_end);
        // Lane accumulators (`Acc`), reduced once per Gaussian.
        let mut acc = [[0.0f32; TILE]; ACC];
        let spans = row_spans::<AVX2>(s, x_base, y_base, (ya, yb), (lo, hi));
        let rows = ((x_base, y_base), (ya, yb));
        let any = backward_splat::<AVX2>(s, rows, &spans, k as u32, bt, &mut acc);
        if any {
            let sum = |a: Acc| acc[a as usize].iter().sum::<f32>();
            out[k] = RasterGrad {
                mean2d: [sum(Acc::MeanX), sum(Acc::MeanY)],
                conic: [sum(Acc::ConicA), sum(Acc::ConicB), sum(Acc::ConicC)],
                depth: sum(Acc::Depth),
                opacity: sum(Acc::Opacity),
                color: [sum(Acc::Red), sum(Acc::Green), sum(Acc::Blue)],
            };
        }
    }
}

/// [`backward_tile`] compiled for AVX2, its kernels inlined.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn backward_tile_avx2(
    splats: &[Splat],
    list: &[u32],
    r: &TileRect,
    bt: &mut BackTile,
    out: &mut [RasterGrad],
) {
    backward_tile::<true>(splats, list, r, bt, out);
}

/// [`backward_tile`] with the AVX2 kernels where the CPU has them.
fn backward_tile_any(
    splats: &[Splat],
    list: &[u32],
    r: &TileRect,
    bt: &mut BackTile,
    out: &mut [RasterGrad],
) {
    #[cfg(target_arch = "x86_64")]
    if simd::avx2() {
        // SAFETY: the function's only requirement is the AVX2 feature,
        // which the CPU has (checked at run time).
        #[allow(unsafe_code)]
        return unsafe { backward_tile_avx2(splats, list, r, bt, out) };
    }
    backward_tile::<false>(splats, list, r, bt, out);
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
                let mut bt = BackTile {
                    t_run: [[0.0; TILE]; TILE],
                    s_acc: [[0.0; TILE]; TILE],
                    last: [[0; TILE]; TILE],
                    v: [[[0.0; TILE]; TILE]; 4],
                };
                let mut max_last = 0u32;
                for y in y_base..y_end {
                    let ly = y - y_base;
                    for x in x_base..x_end {
                        let p = y * width + x;
                        let lx = x - x_base;
                        let tf = fwd.t_final[p];
                        bt.t_run[ly][lx] = tf;
                        let mut g_t = 0.0;
                        if let Some(g) = v_rgb {
                            for c in 0..3 {
                                bt.v[c][ly][lx] = g[3 * p + c];
                            }
                            g_t += background[0] * bt.v[0][ly][lx]
                                + background[1] * bt.v[1][ly][lx]
                                + background[2] * bt.v[2][ly][lx];
                        }
                        if let Some(g) = v_alpha {
                            g_t -= g[p];
                        }
                        if let Some(g) = v_depth {
                            bt.v[3][ly][lx] = g[p];
                        }
                        bt.s_acc[ly][lx] = tf * g_t;
                        bt.last[ly][lx] = fwd.last[p];
                        max_last = max_last.max(fwd.last[p]);
                    }
                }
                let rect = TileRect {
                    x_base,
                    x_end,
                    y_base,
                    y_end,
                };
                let n = max_last as usize;
                let out = &mut chunk[lo_list - band_start..][..n];
                backward_tile_any(splats, &list[..n], &rect, &mut bt, out);
            }
        });
    // Each splat's partials summed in list order. The splats are split
    // into one range per thread, each thread reading the whole list for
    // its range: the same sums as one pass, in parallel.
    let mut out = vec![RasterGrad::default(); splats.len()];
    let chunk = splats.len().div_ceil(rayon::current_num_threads()).max(1);
    out.par_chunks_mut(chunk).enumerate().for_each(|(c, out)| {
        let lo = c * chunk;
        for (&g, pg) in bins.list.iter().zip(&partial) {
            let Some(o) = (g as usize).checked_sub(lo).and_then(|j| out.get_mut(j)) else {
                continue;
            };
            o.mean2d[0] += pg.mean2d[0];
            o.mean2d[1] += pg.mean2d[1];
            for c in 0..3 {
                o.conic[c] += pg.conic[c];
                o.color[c] += pg.color[c];
            }
            o.depth += pg.depth;
            o.opacity += pg.opacity;
        }
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Whether the CPU has AVX2; the tests that compare the AVX2 code with
    /// the portable code say that they are skipped where it has not.
    #[cfg(target_arch = "x86_64")]
    fn have_avx2() -> bool {
        let yes = simd::avx2();
        if !yes {
            eprintln!("skipped: this CPU has no AVX2");
        }
        yes
    }

    /// Uniform draws in `[lo, hi)` from the stream seeded by `seed`.
    #[cfg(target_arch = "x86_64")]
    fn uniform(seed: u64) -> impl FnMut(f32, f32) -> f32 {
        let mut rng = gsgtrack_lie::rng::Rng::new(seed);
        move |lo, hi| lo + (hi - lo) * rng.uniform() as f32
    }

    /// Random splats and tile rows: every lane state the kernels meet
    /// (spans at both edges and empty halves, opaque and finished pixels,
    /// alphas at the 0.999 clamp and below 1/255).
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_avx2_kernels_equal_the_portable_ones() {
        if !have_avx2() {
            return;
        }
        let mut u = uniform(7);
        let (mut forward_lanes, mut backward_used) = (0, 0);
        for case in 0..4000 {
            let (sa, sc) = (u(0.05, 2.0), u(0.05, 2.0));
            let b = u(-0.9, 0.9) * (sa * sc).sqrt();
            let s = Splat {
                mean2d: [u(-4.0, 20.0), u(-4.0, 20.0)],
                conic: [sa, b, sc],
                depth: u(0.2, 2.0),
                opacity: if case % 5 == 0 { 1.0 } else { u(0.0, 1.0) },
                color: [u(0.0, 1.0), u(-0.2, 1.0), u(0.0, 1.0)],
                sigma_cut: u(0.0, 7.0),
                ..Splat::default()
            };
            let dy = u(-6.0, 6.0);
            let terms = RowTerms::new(&s, 0, dy);
            let lo = (u(0.0, 17.0) as i32).min(16);
            let hi = (lo + u(0.0, 17.0) as i32).min(16);
            let row = |u: &mut dyn FnMut(f32, f32) -> f32, a: f32, b: f32| -> [f32; TILE] {
                std::array::from_fn(|_| u(a, b))
            };
            let t: [f32; TILE] = std::array::from_fn(|i| if i % 7 == 3 { 1e-4 } else { 1.0 });
            let t = std::array::from_fn(|i| t[i] * u(0.0, 1.0));
            let acc0 = [
                row(&mut u, -1.0, 1.0),
                row(&mut u, 0.0, 1.0),
                row(&mut u, 0.0, 1.0),
                row(&mut u, 0.0, 2.0),
            ];
            let done: [u32; TILE] = std::array::from_fn(|i| u32::from((i + case) % 5 == 0));
            let lastk: [u32; TILE] = std::array::from_fn(|i| (i as u32 * 7 + case as u32) % 13);
            let k1 = (case % 11) as u32;
            let run = |avx: bool| {
                let (mut acc, mut t, mut done, mut lastk) = (acc0, t, done, lastk);
                let [r, g, b, d] = &mut acc;
                let row = ([r, g, b, d], &mut t, &mut done, &mut lastk);
                let n = if avx {
                    #[allow(unsafe_code)]
                    // SAFETY: the CPU has AVX2 (checked above).
                    unsafe {
                        super::super::avx2::composite_lanes(&s, &terms, (lo, hi), k1, row)
                    }
                } else {
                    composite_lanes(&s, &terms, (lo, hi), k1, row)
                };
                (n, acc, t, done, lastk)
            };
            let (a, p) = (run(true), run(false));
            let bits = |x: &[f32; TILE]| x.map(f32::to_bits);
            assert_eq!(a.0, p.0, "case {case}: stops");
            for c in 0..4 {
                assert_eq!(bits(&a.1[c]), bits(&p.1[c]), "case {case}: accumulator {c}");
            }
            assert_eq!(bits(&a.2), bits(&p.2), "case {case}: transmittance");
            assert_eq!((a.3, a.4), (p.3, p.4), "case {case}: done, last");
            forward_lanes += (0..TILE).filter(|&i| a.4[i] != lastk[i]).count();

            let v = [
                row(&mut u, -1.0, 1.0),
                row(&mut u, -1.0, 1.0),
                row(&mut u, -1.0, 1.0),
                row(&mut u, -0.5, 0.5),
            ];
            let s_acc0 = row(&mut u, -1.0, 1.0);
            let k = (case % 13) as u32;
            let back = |avx: bool| {
                let (mut t_run, mut s_acc) = (t, s_acc0);
                let mut acc = [[0.0f32; TILE]; ACC];
                let vs = [&v[0], &v[1], &v[2], &v[3]];
                let any = if avx {
                    #[allow(unsafe_code)]
                    // SAFETY: the CPU has AVX2 (checked above).
                    unsafe {
                        super::super::avx2::backward_lanes(
                            &s,
                            &terms,
                            dy,
                            (lo, hi),
                            k,
                            (&mut t_run, &mut s_acc, &lastk),
                            vs,
                            &mut acc,
                        )
                    }
                } else {
                    backward_lanes(
                        &s,
                        &terms,
                        dy,
                        (lo, hi),
                        k,
                        (&mut t_run, &mut s_acc, &lastk),
                        vs,
                        &mut acc,
                    )
                };
                (any, t_run, s_acc, acc)
            };
            let (a, p) = (back(true), back(false));
            assert_eq!(a.0, p.0, "case {case}: any");
            assert_eq!(bits(&a.1), bits(&p.1), "case {case}: t_run");
            assert_eq!(bits(&a.2), bits(&p.2), "case {case}: s_acc");
            for c in 0..ACC {
                assert_eq!(bits(&a.3[c]), bits(&p.3[c]), "case {case}: gradient {c}");
            }
            backward_used += usize::from(a.0);
        }
        // The cases reach the kernels' work, not only their masks.
        assert!(
            forward_lanes > 1000 && backward_used > 300,
            "{forward_lanes} {backward_used}"
        );
    }

    /// Whole tiles, forward then backward, through the AVX2 and the
    /// portable paths: the same images, tape and gradients, bit for bit.
    /// Random overlapping splats, some opaque enough to finish pixels.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_avx2_tiles_equal_the_portable_ones() {
        if !have_avx2() {
            return;
        }
        let mut u = uniform(13);
        let (mut finished, mut touched) = (0, 0);
        for case in 0..60 {
            let (x_base, y_base) = (16 * (case % 3), 16 * (case % 2));
            let rect = TileRect {
                x_base,
                x_end: x_base + if case % 4 == 3 { 11 } else { TILE },
                y_base,
                y_end: y_base + if case % 5 == 4 { 7 } else { TILE },
            };
            let splats: Vec<Splat> = (0..80 + case)
                .map(|i| {
                    let (sa, sc) = (u(0.01, 0.3), u(0.01, 0.3));
                    let b = u(-0.9, 0.9) * (sa * sc).sqrt();
                    let m = [x_base as f32 + u(-6.0, 22.0), y_base as f32 + u(-6.0, 22.0)];
                    let r = u(2.0, 12.0);
                    let clip = |v: f32| v.max(0.0) as u32;
                    Splat {
                        mean2d: m,
                        conic: [sa, b, sc],
                        depth: u(0.2, 2.0),
                        opacity: if i % 3 == 0 { 1.0 } else { u(0.05, 1.0) },
                        color: [u(0.0, 1.0), u(0.0, 1.0), u(0.0, 1.0)],
                        bbox: [
                            clip(m[0] - r),
                            clip(m[1] - r),
                            clip(m[0] + r + 1.0),
                            clip(m[1] + r + 1.0),
                        ],
                        radius: r,
                        sigma_cut: u(2.0, 7.0),
                    }
                })
                .collect();
            let list: Vec<u32> = (0..splats.len() as u32).collect();
            let (mut fa, mut fp) = (TileState::new(), TileState::new());
            // SAFETY: the CPU has AVX2 (checked above).
            #[allow(unsafe_code)]
            let ea = unsafe { forward_tile_avx2(&splats, &list, &rect, &mut fa) };
            let ep = forward_tile::<false>(&splats, &list, &rect, &mut fp);
            assert_eq!(ea, ep, "case {case}: evaluations");
            let bits = |x: &[[f32; TILE]; TILE]| x.map(|r| r.map(f32::to_bits));
            for (x, y) in [
                (&fa.t, &fp.t),
                (&fa.cr, &fp.cr),
                (&fa.cg, &fp.cg),
                (&fa.cb, &fp.cb),
                (&fa.cd, &fp.cd),
            ] {
                assert_eq!(bits(x), bits(y), "case {case}: forward");
            }
            assert_eq!((fa.done, fa.lastk), (fp.done, fp.lastk), "case {case}");
            finished += fa.done.iter().flatten().filter(|&&d| d != 0).count();

            let v = std::array::from_fn(|_| {
                std::array::from_fn(|_| std::array::from_fn(|_| u(-1.0, 1.0)))
            });
            let s_acc = std::array::from_fn(|_| std::array::from_fn(|_| u(-0.5, 0.5)));
            let tile = || BackTile {
                t_run: fa.t,
                s_acc,
                last: fa.lastk,
                v,
            };
            let n = fa.lastk.iter().flatten().copied().max().unwrap_or(0) as usize;
            let (mut ba, mut bp) = (tile(), tile());
            let mut oa = vec![RasterGrad::default(); n];
            let mut op = vec![RasterGrad::default(); n];
            // SAFETY: the CPU has AVX2 (checked above).
            #[allow(unsafe_code)]
            unsafe {
                backward_tile_avx2(&splats, &list[..n], &rect, &mut ba, &mut oa)
            };
            backward_tile::<false>(&splats, &list[..n], &rect, &mut bp, &mut op);
            assert_eq!(bits(&ba.t_run), bits(&bp.t_run), "case {case}: t_run");
            assert_eq!(bits(&ba.s_acc), bits(&bp.s_acc), "case {case}: s_acc");
            let flat = |g: &RasterGrad| {
                [
                    g.mean2d[0],
                    g.mean2d[1],
                    g.conic[0],
                    g.conic[1],
                    g.conic[2],
                    g.depth,
                    g.opacity,
                    g.color[0],
                    g.color[1],
                    g.color[2],
                ]
                .map(f32::to_bits)
            };
            for (k, (x, y)) in oa.iter().zip(&op).enumerate() {
                assert_eq!(flat(x), flat(y), "case {case}: gradient of splat {k}");
            }
            touched += oa.iter().filter(|g| g.opacity != 0.0).count();
        }
        // The tiles composited, finished pixels and produced gradients.
        assert!(finished > 2000 && touched > 1000, "{finished} {touched}");
    }

    /// The vector spans equal the scalar ones on random splats, tiles and
    /// lane ranges, including rows the ellipse misses and splats off the
    /// tile.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_avx2_row_spans_equal_the_scalar_ones() {
        if !have_avx2() {
            return;
        }
        let mut u = uniform(11);
        let (mut rows, mut nonempty) = (0, 0);
        for case in 0..4000 {
            let (sa, sc) = (u(0.005, 1.0), u(0.005, 1.0));
            let b = u(-0.99, 0.99) * (sa * sc).sqrt();
            let (x_base, y_base) = (16 * (case % 5), 16 * (case % 3));
            let s = Splat {
                mean2d: [x_base as f32 + u(-8.0, 24.0), y_base as f32 + u(-8.0, 24.0)],
                conic: [if case % 97 == 0 { -sa } else { sa }, b, sc],
                sigma_cut: u(0.0, 7.0),
                ..Splat::default()
            };
            let lo = (u(0.0, 16.0) as usize).min(15);
            let hi = (lo + 1 + u(0.0, 16.0) as usize).min(16);
            let ya = y_base + (u(0.0, 16.0) as usize).min(15);
            let yb = (ya + 1 + u(0.0, 16.0) as usize).min(y_base + 16);
            let p = row_spans::<false>(&s, x_base, y_base, (ya, yb), (lo, hi));
            // SAFETY: the CPU has AVX2 (checked above).
            #[allow(unsafe_code)]
            let a = unsafe { super::super::avx2::row_spans(&s, x_base, y_base, lo, hi) };
            for y in ya..yb {
                let ly = y - y_base;
                let (pe, ae) = (p.first[ly] >= p.end[ly], a.first[ly] >= a.end[ly]);
                assert_eq!(pe, ae, "case {case} row {ly}: empty");
                if !pe {
                    assert_eq!(
                        (p.first[ly], p.end[ly]),
                        (a.first[ly], a.end[ly]),
                        "case {case} row {ly}"
                    );
                    nonempty += 1;
                }
                rows += 1;
            }
        }
        // Both kinds of rows were met.
        assert!(
            nonempty > rows / 10 && nonempty < rows * 9 / 10,
            "{nonempty} of {rows}"
        );
    }

    #[test]
    fn floor_is_the_library_floor() {
        for x in [
            -3.5f32,
            -3.0,
            -2.999,
            -0.5,
            -1e-30,
            0.0,
            1e-30,
            0.5,
            1.0,
            2.5,
            7.999_999,
            1e6,
            8_388_607.5,
            8_388_608.0,
            1e20,
            -1e20,
        ] {
            assert_eq!(floor(x), x.floor(), "{x}");
        }
        assert!(floor(f32::NAN).is_nan());
        assert_eq!(floor(f32::INFINITY), f32::INFINITY);
        assert_eq!(floor(f32::NEG_INFINITY), f32::NEG_INFINITY);
    }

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
