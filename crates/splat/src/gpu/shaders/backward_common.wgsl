// One pixel's step of the backward compositing (the CPU's
// raster::backward, same order of operations), shared by the two
// schedules (backward.wgsl, backward_rows.wgsl).

@group(0) @binding(0) var<uniform> u: U;
@group(0) @binding(1) var<storage, read> sorted: array<Splat>;
@group(0) @binding(2) var<storage, read> pair_vals: array<u32>;
@group(0) @binding(3) var<storage, read> ranges: array<u32>;
@group(0) @binding(4) var<storage, read> t_final: array<f32>;
@group(0) @binding(5) var<storage, read> last: array<u32>;
@group(0) @binding(6) var<storage, read> vgrad: array<f32>;
@group(0) @binding(7) var<storage, read_write> rgrad: array<atomic<u32>>;

// f32 atomic add by compare-exchange (WGSL has no float atomics).
fn atomic_add_f32(i: u32, v: f32) {
    if v == 0.0 {
        return;
    }
    var old = atomicLoad(&rgrad[i]);
    loop {
        let r = atomicCompareExchangeWeak(&rgrad[i], old, bitcast<u32>(bitcast<f32>(old) + v));
        if r.exchanged {
            break;
        }
        old = r.old_value;
    }
}

// A pixel's running state, from the back of its list to the front.
struct Pixel { t_run: f32, s_acc: f32, v_rgb: vec3<f32>, v_d: f32, last: u32 }

fn pixel_start(x: u32, y: u32) -> Pixel {
    let p = y * u.w_px + x;
    let np = u.w_px * u.h_px;
    var px: Pixel;
    px.v_rgb = vec3(vgrad[3u * p], vgrad[3u * p + 1u], vgrad[3u * p + 2u]);
    px.v_d = vgrad[4u * np + p];
    let g_t = u.bg.x * px.v_rgb.x + u.bg.y * px.v_rgb.y + u.bg.z * px.v_rgb.z - vgrad[3u * np + p];
    px.t_run = t_final[p];
    px.s_acc = px.t_run * g_t;
    px.last = last[p];
    return px;
}

// The splat's ten raster gradients from this pixel: mean2d (2), conic (3),
// depth, opacity, colour (3); all zero where it did not composite.
fn pixel_step(px: ptr<function, Pixel>, s: Splat, x: u32, y: u32, x_base: u32) -> array<f32, 10> {
    var g: array<f32, 10>;
    let a = alpha_at(s, x, y, x_base);
    if !a.ok {
        return g;
    }
    let one_minus = 1.0 - a.alpha;
    let t_k = (*px).t_run / one_minus;
    let w = a.alpha * t_k;
    let v_rgb = (*px).v_rgb;
    let f = s.r * v_rgb.x + s.g * v_rgb.y + s.b * v_rgb.z + s.depth * (*px).v_d;
    (*px).s_acc += f * w;
    var v_a = f * t_k - ((*px).s_acc - f * w) / one_minus;
    (*px).t_run = t_k;
    // No gradient through alpha where it is clamped at 0.999.
    if s.opacity * a.g > ALPHA_MAX {
        v_a = 0.0;
    }
    let v_sigma = -v_a * a.alpha;
    let dx = a.dx;
    let dy = a.dy;
    g[0] = -v_sigma * (s.ca * dx + s.cb * dy);
    g[1] = -v_sigma * (s.cb * dx + s.cc * dy);
    g[2] = 0.5 * dx * dx * v_sigma;
    g[3] = dx * dy * v_sigma;
    g[4] = 0.5 * dy * dy * v_sigma;
    g[5] = w * (*px).v_d;
    g[6] = v_a * a.g;
    g[7] = w * v_rgb.x;
    g[8] = w * v_rgb.y;
    g[9] = w * v_rgb.z;
    return g;
}
