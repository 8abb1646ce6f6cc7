// Backward of the compositing, row schedule: one thread per pixel row
// of a tile (16 threads per tile) walks the tile list back to front from
// the last Gaussian any of its pixels composited, sums each Gaussian's
// contributions over the row and adds them to its raster gradients with
// one atomic per value. No barriers: the choice on software adapters
// (lavapipe), where barriers are expensive and atomics, not contention,
// are the cost (16 times fewer than one per pixel; measured 3 times
// faster than per-pixel atomics there).

@compute @workgroup_size(16)
fn main(@builtin(workgroup_id) wid: vec3<u32>,
        @builtin(local_invocation_id) lid: vec3<u32>) {
    let y = wid.y * TILE + lid.x;
    if y >= u.h_px {
        return;
    }
    let tile = wid.y * u.tiles_x + wid.x;
    let start = ranges[2u * tile];
    let x_base = wid.x * TILE;
    let n_x = min(TILE, u.w_px - x_base);
    var px: array<Pixel, 16>;
    var row_last = 0u;
    for (var i = 0u; i < n_x; i++) {
        px[i] = pixel_start(x_base + i, y);
        row_last = max(row_last, px[i].last);
    }
    for (var k = row_last; k > 0u; k--) {
        let j = pair_vals[start + k - 1u];
        let s = sorted[j];
        if y < s.y0 || y >= s.y1 {
            continue;
        }
        var acc: array<f32, 10>;
        let i1 = min(s.x1, x_base + n_x) - x_base;
        for (var i = max(s.x0, x_base) - x_base; i < i1; i++) {
            if k > px[i].last {
                continue;
            }
            var p = px[i];
            let g = pixel_step(&p, s, x_base + i, y, x_base);
            px[i] = p;
            for (var q = 0u; q < 10u; q++) {
                acc[q] += g[q];
            }
        }
        for (var q = 0u; q < 10u; q++) {
            atomic_add_f32(10u * j + q, acc[q]);
        }
    }
}
