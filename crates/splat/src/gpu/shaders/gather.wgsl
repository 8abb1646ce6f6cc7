// After the depth sort: splat records in depth order, their tile counts
// (for the exclusive scan that places their tile-list entries; one extra
// zero at the end makes the scan's last value the total), and the number
// of visible Gaussians (the culled ones sort last, with NO_KEY).

@group(0) @binding(0) var<uniform> u: U;
@group(0) @binding(1) var<storage, read> keys: array<u32>;
@group(0) @binding(2) var<storage, read> ids: array<u32>;
@group(0) @binding(3) var<storage, read> splats: array<Splat>;
@group(0) @binding(4) var<storage, read> counts: array<u32>;
@group(0) @binding(5) var<storage, read_write> sorted: array<Splat>;
@group(0) @binding(6) var<storage, read_write> tcount: array<u32>;
@group(0) @binding(7) var<storage, read_write> info: array<u32>;

@compute @workgroup_size(256)
fn main(@builtin(global_invocation_id) gid: vec3<u32>,
        @builtin(num_workgroups) nwg: vec3<u32>) {
    let j = flat_index(gid, nwg);
    if j > u.n {
        return;
    }
    if j == u.n || keys[j] == NO_KEY {
        tcount[j] = 0u;
        return;
    }
    let i = ids[j];
    sorted[j] = splats[i];
    tcount[j] = counts[i];
    if j + 1u == u.n || keys[j + 1u] == NO_KEY {
        info[0] = j + 1u;
    }
}
