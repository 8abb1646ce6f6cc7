// Bindings and the output write shared by the two compositing schedules
// (forward.wgsl, forward_rows.wgsl). Images are packed as rgb (3 per
// pixel), then alpha, then depth.

@group(0) @binding(0) var<uniform> u: U;
@group(0) @binding(1) var<storage, read> sorted: array<Splat>;
@group(0) @binding(2) var<storage, read> pair_vals: array<u32>;
@group(0) @binding(3) var<storage, read> ranges: array<u32>;
@group(0) @binding(4) var<storage, read_write> image: array<f32>;
@group(0) @binding(5) var<storage, read_write> t_final: array<f32>;
@group(0) @binding(6) var<storage, read_write> last: array<u32>;

// Pixel p's outputs, from its final transmittance t, accumulated colour c
// and depth d, and one past the list position of its last Gaussian.
fn write_pixel(p: u32, t: f32, c: vec3<f32>, d: f32, lastk: u32) {
    let np = u.w_px * u.h_px;
    t_final[p] = t;
    last[p] = lastk;
    let rgb = c + t * u.bg.xyz;
    image[3u * p] = rgb.x;
    image[3u * p + 1u] = rgb.y;
    image[3u * p + 2u] = rgb.z;
    image[3u * np + p] = 1.0 - t;
    image[4u * np + p] = d;
}
