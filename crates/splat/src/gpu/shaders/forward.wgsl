// Front-to-back compositing, one workgroup per 16x16 tile and one thread
// per pixel (the CPU's raster::forward, same rules and order).
//
// Each thread reads the tile's splats straight from the storage buffer
// (every thread of the tile reads the same record, a broadcast). Loading
// batches into workgroup memory first, as gsplat's CUDA kernel does, was
// measured 1.2 to 2 times slower on lavapipe (the tile schedule), where every barrier
// switches between the invocations of a workgroup; on a GPU it is untried.

@compute @workgroup_size(16, 16)
fn main(@builtin(workgroup_id) wid: vec3<u32>,
        @builtin(local_invocation_id) lid: vec3<u32>) {
    let x = wid.x * TILE + lid.x;
    let y = wid.y * TILE + lid.y;
    if x >= u.w_px || y >= u.h_px {
        return;
    }
    let tile = wid.y * u.tiles_x + wid.x;
    let start = ranges[2u * tile];
    let end = ranges[2u * tile + 1u];
    let x_base = wid.x * TILE;
    var t = 1.0;
    var c = vec3(0.0);
    var d = 0.0;
    var lastk = 0u;
    for (var e = start; e < end; e++) {
        let s = sorted[pair_vals[e]];
        let a = alpha_at(s, x, y, x_base);
        if !a.ok {
            continue;
        }
        let next_t = t * (1.0 - a.alpha);
        if next_t <= T_MIN {
            break;
        }
        let w = a.alpha * t;
        c += w * vec3(s.r, s.g, s.b);
        d += w * s.depth;
        t = next_t;
        lastk = e - start + 1u;
    }
    write_pixel(y * u.w_px + x, t, c, d, lastk);
}
