// Backward of the compositing, tile schedule (GPUs): the tile's 256
// threads walk its list together, back to front from the last entry any
// of its pixels composited; each entry's contributions are summed in
// workgroup memory and added to the splat's raster gradients with one
// atomic per value. The choice on GPUs, where 256 threads adding to the
// same address would serialise their compare-exchange loops.

var<workgroup> red: array<array<f32, 256>, 10>;
var<workgroup> start_wg: u32;
var<workgroup> max_last: atomic<u32>;
var<workgroup> count_wg: u32;

@compute @workgroup_size(16, 16)
fn main(@builtin(workgroup_id) wid: vec3<u32>,
        @builtin(local_invocation_id) lid: vec3<u32>,
        @builtin(local_invocation_index) li: u32) {
    let x = wid.x * TILE + lid.x;
    let y = wid.y * TILE + lid.y;
    let inside = x < u.w_px && y < u.h_px;
    let tile = wid.y * u.tiles_x + wid.x;
    let x_base = wid.x * TILE;
    var px: Pixel;
    if inside {
        px = pixel_start(x, y);
        atomicMax(&max_last, px.last);
    }
    if li == 0u {
        start_wg = ranges[2u * tile];
    }
    workgroupBarrier();
    if li == 0u {
        count_wg = atomicLoad(&max_last);
    }
    let count = workgroupUniformLoad(&count_wg);
    let start = workgroupUniformLoad(&start_wg);
    for (var k = count; k > 0u; k--) {
        let j = pair_vals[start + k - 1u];
        var g: array<f32, 10>;
        if inside && k <= px.last {
            g = pixel_step(&px, sorted[j], x, y, x_base);
        }
        for (var q = 0u; q < 10u; q++) {
            red[q][li] = g[q];
        }
        workgroupBarrier();
        for (var stride = 128u; stride > 0u; stride >>= 1u) {
            if li < stride {
                for (var q = 0u; q < 10u; q++) {
                    red[q][li] += red[q][li + stride];
                }
            }
            workgroupBarrier();
        }
        if li == 0u {
            for (var q = 0u; q < 10u; q++) {
                atomic_add_f32(10u * j + q, red[q][0]);
            }
        }
    }
}
