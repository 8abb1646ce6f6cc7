// Shared by every kernel: the uniform block, the projected-splat record and
// the math the CPU backend (src/cpu) uses, in the same order of operations.

struct U {
    r: array<vec4<f32>, 3>,   // rows of R_cw in xyz, t_cw in w
    fx: f32, fy: f32, cx: f32, cy: f32,
    width: f32, height: f32, eps2d: f32, near: f32,
    center: vec4<f32>,        // camera centre in the world, w unused
    lim: vec4<f32>,           // lim_x.0, lim_x.1, lim_y.0, lim_y.1
    bg: vec4<f32>,            // background, w unused
    n: u32, sh_degree: u32, k: u32, tiles_x: u32,
    tiles_y: u32, w_px: u32, h_px: u32, flags: u32,
    shift: u32, blocks: u32, count: u32, stride: u32,
}

// A projected Gaussian (the CPU's `Splat`), 16 words.
struct Splat {
    mx: f32, my: f32,
    ca: f32, cb: f32, cc: f32,
    depth: f32, opacity: f32,
    r: f32, g: f32, b: f32,
    x0: u32, y0: u32, x1: u32, y1: u32,
    radius: f32, sigma_cut: f32,
}

const TILE: u32 = 16u;
const ALPHA_MIN: f32 = 0.003921569; // 1 / 255
const ALPHA_MAX: f32 = 0.999;
const T_MIN: f32 = 1e-4;
const NO_KEY: u32 = 0xffffffffu;

// Global index of a 1-D dispatch folded into (x, y) workgroups of 256.
fn flat_index(gid: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return gid.x + gid.y * nwg.x * 256u;
}

// e^(-x) as the CPU's `exp_neg`: 2^y, y = n + f, degree-7 Taylor of 2^f.
fn exp_neg(x: f32) -> f32 {
    let y = -clamp(x, 0.0, 30.0) * 1.442695;
    let n = round(y);
    let f = (y - n) * 0.6931472;
    let p = 1.0 + f * (1.0 + f * (0.5 + f * (0.16666667 + f * (0.041666668
        + f * (0.008333334 + f * (0.0013888889 + f * 0.0001984127))))));
    return bitcast<f32>(u32(bitcast<i32>(p) + (i32(n) << 23u)));
}

// sigma and the CPU's alpha test at pixel centre (px + 0.5, py + 0.5).
struct Alpha { alpha: f32, g: f32, ok: bool, dx: f32, dy: f32 }

fn alpha_at(s: Splat, px: u32, py: u32, x_base: u32) -> Alpha {
    var out: Alpha;
    out.dy = f32(py) + 0.5 - s.my;
    let dx0 = f32(x_base) + 0.5 - s.mx;
    out.dx = dx0 + f32(px - x_base);
    let sigma = 0.5 * s.ca * out.dx * out.dx + s.cb * out.dy * out.dx
        + 0.5 * s.cc * out.dy * out.dy;
    out.g = exp_neg(sigma);
    out.alpha = min(s.opacity * out.g, ALPHA_MAX);
    out.ok = px >= s.x0 && px < s.x1 && py >= s.y0 && py < s.y1
        && sigma >= 0.0 && sigma <= s.sigma_cut && out.alpha >= ALPHA_MIN;
    return out;
}
