// Stable LSD radix sort, 4-bit digit `(key >> u.shift) & 15`: each thread
// counts the digits of its chunk of CHUNK consecutive keys into
// hist[digit * blocks + chunk] (digit-major, so one exclusive scan gives
// every chunk's first output slot per digit, in input order).

const CHUNK: u32 = 32u;
@group(0) @binding(0) var<uniform> u: U;
@group(0) @binding(1) var<storage, read> keys: array<u32>;
@group(0) @binding(2) var<storage, read_write> hist: array<u32>;

@compute @workgroup_size(256)
fn main(@builtin(global_invocation_id) gid: vec3<u32>,
        @builtin(num_workgroups) nwg: vec3<u32>) {
    let b = flat_index(gid, nwg);
    if b >= u.blocks {
        return;
    }
    var c: array<u32, 16>;
    let end = min(u.n, (b + 1u) * CHUNK);
    for (var e = b * CHUNK; e < end; e++) {
        let d = (keys[e] >> u.shift) & 15u;
        c[d] += 1u;
    }
    for (var d = 0u; d < 16u; d++) {
        hist[d * u.blocks + b] = c[d];
    }
}
