//! The two row kernels of [`super::raster`] written with AVX2 intrinsics,
//! one 8-lane vector per window of a tile row: a span of up to 8 lanes
//! (nearly every span of an object model's small Gaussians) takes one
//! window placed on it, a wider one the row's two halves.
//!
//! Every lane does the IEEE operations of the portable kernels in the same
//! order (no FMA), and a lane outside the windows is one that the portable
//! kernels mask (they add exact zeros there), so the results equal theirs
//! bit for bit; `tests::the_avx2_kernels_equal_the_portable_ones` checks
//! it on random rows and `tests::the_avx2_tiles_equal_the_portable_ones`
//! on whole tiles.

use std::arch::x86_64::*;

use super::project::Splat;
use super::raster::{
    ACC, ALPHA_MAX, ALPHA_MIN, Acc, BackTile, EXP2_TAYLOR, LANE, RowMut, RowTerms, Spans, T_MIN,
    TILE, TileState,
};

/// Lanes per vector.
const W: usize = 8;

/// Splats `x` over the 8 lanes.
#[inline(always)]
fn splat(x: f32) -> __m256 {
    bytemuck::cast([x; W])
}

/// Lanes `start..start + 8` of a 16-lane row (`start <= 8`).
#[inline(always)]
fn lanes(row: &[f32; TILE], start: usize) -> __m256 {
    let mut a = [0.0f32; W];
    a.copy_from_slice(&row[start..start + W]);
    bytemuck::cast(a)
}

/// Writes `v` into lanes `start..start + 8` of a 16-lane row.
#[inline(always)]
fn set_lanes(row: &mut [f32; TILE], start: usize, v: __m256) {
    row[start..start + W].copy_from_slice(&bytemuck::cast::<__m256, [f32; W]>(v));
}

/// Lanes `start..start + 8` of a 16-lane row of integers.
#[inline(always)]
fn lanes_i(row: &[u32; TILE], start: usize) -> __m256i {
    let mut a = [0u32; W];
    a.copy_from_slice(&row[start..start + W]);
    bytemuck::cast(a)
}

/// Writes `v` into lanes `start..start + 8` of a 16-lane row of integers.
#[inline(always)]
fn set_lanes_i(row: &mut [u32; TILE], start: usize, v: __m256i) {
    row[start..start + W].copy_from_slice(&bytemuck::cast::<__m256i, [u32; W]>(v));
}

/// `raster::exp_neg` on 8 lanes (the same operations).
#[inline]
#[target_feature(enable = "avx2")]
fn exp_neg(x: __m256) -> __m256 {
    // `x.clamp(0, 30)`: the argument order keeps `x` on ties (-0.0 stays).
    let c = _mm256_max_ps(splat(0.0), _mm256_min_ps(splat(30.0), x));
    let y = _mm256_mul_ps(c, splat(-std::f32::consts::LOG2_E));
    let shifted = _mm256_add_ps(y, splat(12_582_912.0));
    let n = _mm256_sub_ps(shifted, splat(12_582_912.0));
    let n_int = _mm256_sub_epi32(_mm256_castps_si256(shifted), _mm256_set1_epi32(0x4B40_0000));
    let r = _mm256_sub_ps(y, n);
    let k = EXP2_TAYLOR;
    let r2 = _mm256_mul_ps(r, r);
    let pair = |i: usize| _mm256_add_ps(splat(k[i]), _mm256_mul_ps(splat(k[i + 1]), r));
    let p = _mm256_add_ps(
        _mm256_add_ps(pair(0), _mm256_mul_ps(r2, pair(2))),
        _mm256_mul_ps(
            _mm256_mul_ps(r2, r2),
            _mm256_add_ps(pair(4), _mm256_mul_ps(r2, pair(6))),
        ),
    );
    _mm256_castsi256_ps(_mm256_add_epi32(
        _mm256_castps_si256(p),
        _mm256_slli_epi32::<23>(n_int),
    ))
}

/// Alpha, `exp(-sigma)` and the pass mask of `raster::alpha_lane` on lanes
/// `at..at + 8` of a row; also `dx`.
#[inline]
#[target_feature(enable = "avx2")]
fn alpha(s: &Splat, r: &RowTerms, at: usize) -> (__m256, __m256, __m256, __m256) {
    let dx = _mm256_add_ps(splat(r.dx0), lanes(&LANE, at));
    let sigma = _mm256_add_ps(
        _mm256_add_ps(
            _mm256_mul_ps(_mm256_mul_ps(splat(r.half_a), dx), dx),
            _mm256_mul_ps(splat(r.b_dy), dx),
        ),
        splat(r.c_term),
    );
    let g = exp_neg(sigma);
    let a = _mm256_min_ps(_mm256_mul_ps(splat(s.opacity), g), splat(ALPHA_MAX));
    let ok = _mm256_and_ps(
        _mm256_and_ps(
            _mm256_cmp_ps::<_CMP_GE_OQ>(sigma, splat(0.0)),
            _mm256_cmp_ps::<_CMP_LE_OQ>(sigma, splat(s.sigma_cut)),
        ),
        _mm256_cmp_ps::<_CMP_GE_OQ>(a, splat(ALPHA_MIN)),
    );
    (a, g, ok, dx)
}

/// The mask of lanes `at..at + 8` inside `[lo, hi)`.
#[inline]
#[target_feature(enable = "avx2")]
fn span_mask(at: usize, lo: i32, hi: i32) -> __m256 {
    let lane = _mm256_add_epi32(
        _mm256_set_epi32(7, 6, 5, 4, 3, 2, 1, 0),
        _mm256_set1_epi32(at as i32),
    );
    _mm256_castsi256_ps(_mm256_and_si256(
        _mm256_cmpgt_epi32(lane, _mm256_set1_epi32(lo - 1)),
        _mm256_cmpgt_epi32(_mm256_set1_epi32(hi), lane),
    ))
}

/// Whether half `c` meets `[lo, hi)`.
#[cfg(test)]
#[inline(always)]
fn meets(c: usize, lo: i32, hi: i32) -> bool {
    ((c * W) as i32) < hi && lo < ((c + 1) * W) as i32
}

/// `raster::composite_lanes` with AVX2: the same arguments and results
/// (for the kernels' equality test; the renderer runs
/// [`composite_splat`]).
#[cfg(test)]
#[inline]
#[target_feature(enable = "avx2")]
pub(super) fn composite_lanes(
    s: &Splat,
    terms: &RowTerms,
    (lo, hi): (i32, i32),
    k1: u32,
    ([cr, cg, cb, cd], t, done, lastk): RowMut<'_>,
) -> u32 {
    let mut stops = 0u32;
    for c in 0..2 {
        if meets(c, lo, hi) {
            let row = (
                [&mut *cr, &mut *cg, &mut *cb, &mut *cd],
                &mut *t,
                &mut *done,
                &mut *lastk,
            );
            stops += composite_half(s, terms, (lo, hi), k1, c * W, row);
        }
    }
    stops
}

/// The 8-lane windows that cover a splat's `spans` in rows `ya..yb` of a
/// tile (tile-relative `ly = y - y_base`) where `live(ly)`, in row order,
/// packed as `16 ly + at` for lanes `at..at + 8`; and their number. A span
/// of at most 8 lanes (nearly all: an object model's Gaussians are a few
/// pixels wide) takes one window placed on it, `at = min(lo, 8)`, a wider
/// one the row's two halves, so no lane is covered twice and each
/// composites as with [`super::raster`]'s whole-row kernels. Built without
/// branches, so that the loop over the windows has one data-dependent exit
/// instead of a mispredicted branch or two per row, which would leave the
/// processor waiting out each row's chain of dependent operations in turn.
#[inline(always)]
fn windows(
    spans: &Spans,
    y_base: usize,
    (ya, yb): (usize, usize),
    live: impl Fn(usize) -> bool,
) -> ([u8; 2 * TILE], usize) {
    let mut items = [0u8; 2 * TILE];
    let mut n = 0;
    let w = W as i32;
    for y in ya..yb {
        let ly = y - y_base;
        let (lo, hi) = (spans.first[ly], spans.end[ly]);
        let on = (lo < hi) & live(ly);
        let one = (hi - lo <= w) | (lo >= w);
        let at = if one { lo.min(w) } else { 0 };
        items[n] = (16 * ly) as u8 | at as u8;
        n += usize::from(on);
        items[n] = (16 * ly + W) as u8;
        n += usize::from(on & !one);
    }
    (items, n)
}

/// Composites splat `s` (list position `k1 - 1`) over its spans in rows
/// `ya..yb` of the tile at `(x_base, y_base)` whose rows are not yet
/// finished (`row_left`, updated); returns how many pixels it finished.
/// Each window of [`windows`] gets the operations of
/// `raster::composite_lanes` on its lanes.
#[inline]
#[target_feature(enable = "avx2")]
pub(super) fn composite_splat(
    s: &Splat,
    ((x_base, y_base), (ya, yb)): ((usize, usize), (usize, usize)),
    spans: &Spans,
    k1: u32,
    st: &mut TileState,
    row_left: &mut [usize; TILE],
) -> usize {
    let (items, n) = windows(spans, y_base, (ya, yb), |ly| row_left[ly] != 0);
    let mut stopped = 0;
    for &it in &items[..n] {
        let (ly, at) = (usize::from(it >> 4), usize::from(it & 15));
        let dy = (y_base + ly) as f32 + 0.5 - s.mean2d[1];
        let terms = RowTerms::new(s, x_base, dy);
        let span = (spans.first[ly], spans.end[ly]);
        let stops = composite_half(s, &terms, span, k1, at, st.row(ly)) as usize;
        row_left[ly] -= stops;
        stopped += stops;
    }
    stopped
}

/// `raster::composite_lanes` on lanes `at..at + 8` (`at <= 8`), which
/// hold the span or its part: the pixels it finished.
#[inline]
#[target_feature(enable = "avx2")]
fn composite_half(
    s: &Splat,
    terms: &RowTerms,
    (lo, hi): (i32, i32),
    k1: u32,
    at: usize,
    ([cr, cg, cb, cd], t, done, lastk): RowMut<'_>,
) -> u32 {
    let (a, _, ok, _) = alpha(s, terms, at);
    let d = lanes_i(done, at);
    let not_done = _mm256_castsi256_ps(_mm256_cmpeq_epi32(d, _mm256_setzero_si256()));
    let valid = _mm256_and_ps(_mm256_and_ps(ok, span_mask(at, lo, hi)), not_done);
    let tp = lanes(t, at);
    let next_t = _mm256_mul_ps(tp, _mm256_sub_ps(splat(1.0), a));
    let stop = _mm256_and_ps(valid, _mm256_cmp_ps::<_CMP_LE_OQ>(next_t, splat(T_MIN)));
    let used = _mm256_andnot_ps(stop, valid);
    let w = _mm256_and_ps(used, _mm256_mul_ps(a, tp));
    for (row, k) in [
        (cr, s.color[0]),
        (cg, s.color[1]),
        (cb, s.color[2]),
        (cd, s.depth),
    ] {
        let v = _mm256_add_ps(lanes(row, at), _mm256_mul_ps(w, splat(k)));
        set_lanes(row, at, v);
    }
    // `used ? next_t : tp` as `tp (1 - (used ? a : 0))`, the same
    // bits (`tp 1 = tp`), and `used ? k1 : lastk` as a bitwise merge:
    // as selects, the compiler makes masked stores of them, which
    // AMD's CPUs run slowly.
    let a_used = _mm256_and_ps(used, a);
    set_lanes(t, at, _mm256_mul_ps(tp, _mm256_sub_ps(splat(1.0), a_used)));
    let lk = lanes_i(lastk, at);
    let flip = _mm256_and_si256(
        _mm256_castps_si256(used),
        _mm256_xor_si256(lk, _mm256_set1_epi32(k1 as i32)),
    );
    set_lanes_i(lastk, at, _mm256_xor_si256(lk, flip));
    let stop_i = _mm256_srli_epi32::<31>(_mm256_castps_si256(stop));
    set_lanes_i(done, at, _mm256_or_si256(d, stop_i));
    _mm256_movemask_ps(stop).count_ones()
}

/// Adds `x` to lanes `at..at + 8` of accumulator `which`.
#[inline]
#[target_feature(enable = "avx2")]
fn acc_add(acc: &mut [[f32; TILE]; ACC], which: Acc, at: usize, x: __m256) {
    let row = &mut acc[which as usize];
    set_lanes(row, at, _mm256_add_ps(lanes(row, at), x));
}

/// Subtracts `x` from lanes `at..at + 8` of accumulator `which`.
#[inline]
#[target_feature(enable = "avx2")]
fn acc_sub(acc: &mut [[f32; TILE]; ACC], which: Acc, at: usize, x: __m256) {
    let row = &mut acc[which as usize];
    set_lanes(row, at, _mm256_sub_ps(lanes(row, at), x));
}

/// `raster::backward_lanes` with AVX2: the same arguments and results
/// (for the kernels' equality test; the renderer runs
/// [`backward_splat`]).
#[cfg(test)]
#[inline]
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
pub(super) fn backward_lanes(
    s: &Splat,
    terms: &RowTerms,
    dy: f32,
    (lo, hi): (i32, i32),
    k: u32,
    (t_run, s_acc, last): (&mut [f32; TILE], &mut [f32; TILE], &[u32; TILE]),
    v: [&[f32; TILE]; 4],
    acc: &mut [[f32; TILE]; ACC],
) -> bool {
    let mut any = 0;
    for c in 0..2 {
        if meets(c, lo, hi) {
            let row = (&mut *t_run, &mut *s_acc, last);
            any |= backward_half(s, terms, dy, (lo, hi), k, c * W, row, v, acc);
        }
    }
    any != 0
}

/// The backward of splat `s` (list position `k`) over its `spans` in rows
/// `ya..yb` of the tile at `(x_base, y_base)`, into the lane accumulators
/// `acc` (zero on entry); whether any lane was used. Each window of
/// [`windows`] gets the operations of `raster::backward_lanes` on its
/// lanes, in row order.
#[inline]
#[target_feature(enable = "avx2")]
pub(super) fn backward_splat(
    s: &Splat,
    ((x_base, y_base), (ya, yb)): ((usize, usize), (usize, usize)),
    spans: &Spans,
    k: u32,
    bt: &mut BackTile,
    acc: &mut [[f32; TILE]; ACC],
) -> bool {
    let (items, n) = windows(spans, y_base, (ya, yb), |_| true);
    let mut any = 0;
    for &it in &items[..n] {
        let (ly, at) = (usize::from(it >> 4), usize::from(it & 15));
        let dy = (y_base + ly) as f32 + 0.5 - s.mean2d[1];
        let terms = RowTerms::new(s, x_base, dy);
        let v = &bt.v;
        any |= backward_half(
            s,
            &terms,
            dy,
            (spans.first[ly], spans.end[ly]),
            k,
            at,
            (&mut bt.t_run[ly], &mut bt.s_acc[ly], &bt.last[ly]),
            [&v[0][ly], &v[1][ly], &v[2][ly], &v[3][ly]],
            acc,
        );
    }
    any != 0
}

/// `raster::backward_lanes` on lanes `at..at + 8` (`at <= 8`), which hold
/// the span or its part: the mask of the lanes used.
#[inline]
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
fn backward_half(
    s: &Splat,
    terms: &RowTerms,
    dy: f32,
    (lo, hi): (i32, i32),
    k: u32,
    at: usize,
    (t_run, s_acc, last): (&mut [f32; TILE], &mut [f32; TILE], &[u32; TILE]),
    [vr, vg, vb, vd]: [&[f32; TILE]; 4],
    acc: &mut [[f32; TILE]; ACC],
) -> i32 {
    let [ca, cb, cc] = s.conic;
    let (a, g, ok, dx) = alpha(s, terms, at);
    let composited = _mm256_castsi256_ps(_mm256_cmpgt_epi32(
        lanes_i(last, at),
        _mm256_set1_epi32(k as i32),
    ));
    let used = _mm256_and_ps(_mm256_and_ps(ok, span_mask(at, lo, hi)), composited);
    let ra = _mm256_div_ps(splat(1.0), _mm256_sub_ps(splat(1.0), a));
    let tr = lanes(t_run, at);
    let t_k = _mm256_mul_ps(tr, ra);
    let w = _mm256_and_ps(used, _mm256_mul_ps(a, t_k));
    let (r, gr, b, d) = (lanes(vr, at), lanes(vg, at), lanes(vb, at), lanes(vd, at));
    acc_add(acc, Acc::Red, at, _mm256_mul_ps(w, r));
    acc_add(acc, Acc::Green, at, _mm256_mul_ps(w, gr));
    acc_add(acc, Acc::Blue, at, _mm256_mul_ps(w, b));
    acc_add(acc, Acc::Depth, at, _mm256_mul_ps(w, d));
    let f = _mm256_add_ps(
        _mm256_add_ps(
            _mm256_add_ps(
                _mm256_mul_ps(splat(s.color[0]), r),
                _mm256_mul_ps(splat(s.color[1]), gr),
            ),
            _mm256_mul_ps(splat(s.color[2]), b),
        ),
        _mm256_mul_ps(splat(s.depth), d),
    );
    let s_old = lanes(s_acc, at);
    set_lanes(s_acc, at, _mm256_add_ps(s_old, _mm256_mul_ps(f, w)));
    let v_a = _mm256_sub_ps(_mm256_mul_ps(f, t_k), _mm256_mul_ps(s_old, ra));
    set_lanes(t_run, at, _mm256_blendv_ps(tr, t_k, used));
    // No gradient through alpha where it is clamped at 0.999.
    let unclamped =
        _mm256_cmp_ps::<_CMP_LE_OQ>(_mm256_mul_ps(splat(s.opacity), g), splat(ALPHA_MAX));
    let v_a = _mm256_and_ps(_mm256_and_ps(used, unclamped), v_a);
    acc_add(acc, Acc::Opacity, at, _mm256_mul_ps(v_a, g));
    let v_sigma = _mm256_mul_ps(_mm256_xor_ps(v_a, splat(-0.0)), a);
    let dyv = splat(dy);
    let half_dx2 = _mm256_mul_ps(_mm256_mul_ps(splat(0.5), dx), dx);
    acc_add(acc, Acc::ConicA, at, _mm256_mul_ps(half_dx2, v_sigma));
    acc_add(
        acc,
        Acc::ConicB,
        at,
        _mm256_mul_ps(_mm256_mul_ps(dx, dyv), v_sigma),
    );
    let half_dy2 = splat(0.5 * dy * dy);
    acc_add(acc, Acc::ConicC, at, _mm256_mul_ps(half_dy2, v_sigma));
    let mx = _mm256_add_ps(_mm256_mul_ps(splat(ca), dx), splat(cb * dy));
    acc_sub(acc, Acc::MeanX, at, _mm256_mul_ps(v_sigma, mx));
    let my = _mm256_add_ps(_mm256_mul_ps(splat(cb), dx), splat(cc * dy));
    acc_sub(acc, Acc::MeanY, at, _mm256_mul_ps(v_sigma, my));
    _mm256_movemask_ps(used)
}

/// `raster::row_span` of the 16 rows of the tile whose first row is
/// `y_base`, as two 8-lane vectors: the same operations on each row
/// (`_mm256_floor_ps` is the scalar `floor`, and `max`/`min` keep the
/// bound on a NaN as `f32::max`/`min` do), so the same spans.
#[inline]
#[target_feature(enable = "avx2")]
pub(super) fn row_spans(s: &Splat, x_base: usize, y_base: usize, lo: usize, hi: usize) -> Spans {
    let mut out = Spans {
        first: [0; TILE],
        end: [0; TILE],
    };
    let [a, b, c] = s.conic;
    if a <= 0.0 {
        out.first = [lo as i32; TILE];
        out.end = [lo as i32; TILE];
        return out;
    }
    let lanes: &[[f32; W]; 2] = bytemuck::cast_ref(&LANE);
    let (lo_f, hi_f) = (splat(lo as f32), splat(hi as f32 - 1.0));
    let xb = splat(x_base as f32);
    let cut2 = splat(2.0 * s.sigma_cut);
    for h in 0..2 {
        // `y as f32 + 0.5 - mean_y`, `y = y_base + lane`: both exact sums.
        let y = _mm256_add_ps(splat(y_base as f32), bytemuck::cast(lanes[h]));
        let dy = _mm256_sub_ps(_mm256_add_ps(y, splat(0.5)), splat(s.mean2d[1]));
        let bb = _mm256_mul_ps(_mm256_mul_ps(splat(b * b), dy), dy);
        let cc = _mm256_mul_ps(_mm256_mul_ps(splat(c), dy), dy);
        let disc = _mm256_sub_ps(bb, _mm256_mul_ps(splat(a), _mm256_sub_ps(cc, cut2)));
        let sq = _mm256_sqrt_ps(disc);
        let mb = _mm256_mul_ps(splat(-b), dy);
        let x0 = _mm256_sub_ps(
            _mm256_add_ps(
                splat(s.mean2d[0]),
                _mm256_div_ps(_mm256_sub_ps(mb, sq), splat(a)),
            ),
            splat(1.0),
        );
        let x1 = _mm256_add_ps(
            _mm256_add_ps(
                splat(s.mean2d[0]),
                _mm256_div_ps(_mm256_add_ps(mb, sq), splat(a)),
            ),
            splat(1.0),
        );
        let e0 = _mm256_sub_ps(_mm256_sub_ps(x0, splat(0.5)), xb);
        let first = _mm256_max_ps(
            _mm256_xor_ps(_mm256_floor_ps(_mm256_xor_ps(e0, splat(-0.0))), splat(-0.0)),
            lo_f,
        );
        let e1 = _mm256_sub_ps(_mm256_sub_ps(x1, splat(0.5)), xb);
        let last = _mm256_min_ps(_mm256_floor_ps(e1), hi_f);
        let empty = _mm256_or_ps(
            _mm256_cmp_ps::<_CMP_LT_OQ>(disc, splat(0.0)),
            _mm256_cmp_ps::<_CMP_LT_OQ>(last, first),
        );
        let first_i = _mm256_cvttps_epi32(first);
        let end_i = _mm256_add_epi32(_mm256_cvttps_epi32(last), _mm256_set1_epi32(1));
        let lo_i = _mm256_set1_epi32(lo as i32);
        let empty_i = _mm256_castps_si256(empty);
        let first_i = _mm256_blendv_epi8(first_i, lo_i, empty_i);
        let end_i = _mm256_blendv_epi8(end_i, lo_i, empty_i);
        let fh: &mut [[i32; W]; 2] = bytemuck::cast_mut(&mut out.first);
        fh[h] = bytemuck::cast(first_i);
        let eh: &mut [[i32; W]; 2] = bytemuck::cast_mut(&mut out.end);
        eh[h] = bytemuck::cast(end_i);
    }
    out
}
