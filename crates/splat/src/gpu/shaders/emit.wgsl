// One (tile, depth rank) pair per tile a visible splat touches, written in
// depth order then row-major tile order; a stable sort by tile then gives
// every tile's list in depth order.

@group(0) @binding(0) var<uniform> u: U;
@group(0) @binding(1) var<storage, read> sorted: array<Splat>;
@group(0) @binding(2) var<storage, read> offsets: array<u32>;
@group(0) @binding(3) var<storage, read_write> pair_keys: array<u32>;
@group(0) @binding(4) var<storage, read_write> pair_vals: array<u32>;

@compute @workgroup_size(256)
fn main(@builtin(global_invocation_id) gid: vec3<u32>,
        @builtin(num_workgroups) nwg: vec3<u32>) {
    let j = flat_index(gid, nwg);
    if j >= u.n {
        return;
    }
    let s = sorted[j];
    var o = offsets[j];
    for (var ty = s.y0 / TILE; ty < (s.y1 - 1u) / TILE + 1u; ty++) {
        for (var tx = s.x0 / TILE; tx < (s.x1 - 1u) / TILE + 1u; tx++) {
            pair_keys[o] = ty * u.tiles_x + tx;
            pair_vals[o] = j;
            o++;
        }
    }
}
