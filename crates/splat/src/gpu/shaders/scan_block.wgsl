// Exclusive prefix sum of u.n values in place, 256 per workgroup; each
// workgroup's total goes to sums[workgroup] for the next level.

@group(0) @binding(0) var<uniform> u: U;
@group(0) @binding(1) var<storage, read_write> data: array<u32>;
@group(0) @binding(2) var<storage, read_write> sums: array<u32>;
var<workgroup> tmp: array<u32, 256>;

@compute @workgroup_size(256)
fn main(@builtin(global_invocation_id) gid: vec3<u32>,
        @builtin(local_invocation_index) li: u32,
        @builtin(workgroup_id) wid: vec3<u32>,
        @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = flat_index(gid, nwg);
    var v = 0u;
    if i < u.n {
        v = data[i];
    }
    tmp[li] = v;
    workgroupBarrier();
    // Hillis-Steele inclusive scan.
    for (var off = 1u; off < 256u; off <<= 1u) {
        var add = 0u;
        if li >= off {
            add = tmp[li - off];
        }
        workgroupBarrier();
        tmp[li] += add;
        workgroupBarrier();
    }
    if i < u.n {
        data[i] = tmp[li] - v;
    }
    if li == 255u {
        sums[wid.x + wid.y * nwg.x] = tmp[255];
    }
}
