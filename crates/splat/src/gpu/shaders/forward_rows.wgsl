// Front-to-back compositing, one thread per pixel row of a tile (16
// threads per tile): the schedule for software adapters (lavapipe), where
// a Gaussian whose pixel box misses the row costs one comparison instead
// of sixteen pixel evaluations. Same rules, order and outputs as
// forward.wgsl.

@compute @workgroup_size(16)
fn main(@builtin(workgroup_id) wid: vec3<u32>,
        @builtin(local_invocation_id) lid: vec3<u32>) {
    let y = wid.y * TILE + lid.x;
    if y >= u.h_px {
        return;
    }
    let tile = wid.y * u.tiles_x + wid.x;
    let start = ranges[2u * tile];
    let end = ranges[2u * tile + 1u];
    let x_base = wid.x * TILE;
    let n_x = min(TILE, u.w_px - x_base);
    var t: array<f32, 16>;
    var c: array<vec3<f32>, 16>;
    var d: array<f32, 16>;
    var lastk: array<u32, 16>;
    var done: array<bool, 16>;
    for (var i = 0u; i < 16u; i++) {
        t[i] = 1.0;
    }
    var remaining = n_x;
    for (var e = start; e < end && remaining > 0u; e++) {
        let s = sorted[pair_vals[e]];
        if y < s.y0 || y >= s.y1 {
            continue;
        }
        let i1 = min(s.x1, x_base + n_x) - x_base;
        for (var i = max(s.x0, x_base) - x_base; i < i1; i++) {
            if done[i] {
                continue;
            }
            let a = alpha_at(s, x_base + i, y, x_base);
            if !a.ok {
                continue;
            }
            let next_t = t[i] * (1.0 - a.alpha);
            if next_t <= T_MIN {
                done[i] = true;
                remaining -= 1u;
                continue;
            }
            let w = a.alpha * t[i];
            c[i] += w * vec3(s.r, s.g, s.b);
            d[i] += w * s.depth;
            t[i] = next_t;
            lastk[i] = e - start + 1u;
        }
    }
    for (var i = 0u; i < n_x; i++) {
        write_pixel(y * u.w_px + x_base + i, t[i], c[i], d[i], lastk[i]);
    }
}
