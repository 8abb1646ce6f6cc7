// Second half of a radix-sort pass: each chunk writes its keys, in order,
// to the slots the scanned histogram gives (stable).

const CHUNK: u32 = 32u;
@group(0) @binding(0) var<uniform> u: U;
@group(0) @binding(1) var<storage, read> keys: array<u32>;
@group(0) @binding(2) var<storage, read> vals: array<u32>;
@group(0) @binding(3) var<storage, read> hist: array<u32>;
@group(0) @binding(4) var<storage, read_write> keys_out: array<u32>;
@group(0) @binding(5) var<storage, read_write> vals_out: array<u32>;

@compute @workgroup_size(256)
fn main(@builtin(global_invocation_id) gid: vec3<u32>,
        @builtin(num_workgroups) nwg: vec3<u32>) {
    let b = flat_index(gid, nwg);
    if b >= u.blocks {
        return;
    }
    var next: array<u32, 16>;
    for (var d = 0u; d < 16u; d++) {
        next[d] = hist[d * u.blocks + b];
    }
    let end = min(u.n, (b + 1u) * CHUNK);
    for (var e = b * CHUNK; e < end; e++) {
        let k = keys[e];
        let d = (k >> u.shift) & 15u;
        let dst = next[d];
        next[d] = dst + 1u;
        keys_out[dst] = k;
        vals_out[dst] = vals[e];
    }
}
