// Each tile's range [start, end) in the tile-sorted pair list (tiles
// without pairs keep the cleared [0, 0)).

@group(0) @binding(0) var<uniform> u: U;
@group(0) @binding(1) var<storage, read> keys: array<u32>;
@group(0) @binding(2) var<storage, read_write> ranges: array<u32>;

@compute @workgroup_size(256)
fn main(@builtin(global_invocation_id) gid: vec3<u32>,
        @builtin(num_workgroups) nwg: vec3<u32>) {
    let p = flat_index(gid, nwg);
    if p >= u.n {
        return;
    }
    let t = keys[p];
    if p == 0u || keys[p - 1u] != t {
        ranges[2u * t] = p;
    }
    if p + 1u == u.n || keys[p + 1u] != t {
        ranges[2u * t + 1u] = p + 1u;
    }
}
