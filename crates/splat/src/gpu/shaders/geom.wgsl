// Per-Gaussian geometry shared by the projection and its backward pass
// (src/cpu/project.rs). Model records are 14 floats: mean (3), quaternion
// w x y z (4), linear scale (3), opacity after the sigmoid (1), colour (3).

const PSTRIDE: u32 = 14u;

fn cam_rot() -> mat3x3<f32> {
    return transpose(mat3x3<f32>(u.r[0].xyz, u.r[1].xyz, u.r[2].xyz));
}

fn cam_t() -> vec3<f32> {
    return vec3(u.r[0].w, u.r[1].w, u.r[2].w);
}

fn p_mean(i: u32) -> vec3<f32> {
    let o = i * PSTRIDE;
    return vec3(params[o], params[o + 1u], params[o + 2u]);
}

fn p_quat(i: u32) -> vec4<f32> {
    let o = i * PSTRIDE + 3u;
    return vec4(params[o], params[o + 1u], params[o + 2u], params[o + 3u]);
}

fn p_scale(i: u32) -> vec3<f32> {
    let o = i * PSTRIDE + 7u;
    return vec3(params[o], params[o + 1u], params[o + 2u]);
}

fn p_color(i: u32) -> vec3<f32> {
    let o = i * PSTRIDE + 11u;
    return vec3(params[o], params[o + 1u], params[o + 2u]);
}

// Rotation matrix of a unit quaternion (w, x, y, z).
fn rotmat(q: vec4<f32>) -> mat3x3<f32> {
    let w = q.x; let x = q.y; let y = q.z; let z = q.w;
    let r0 = vec3(1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y));
    let r1 = vec3(2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x));
    let r2 = vec3(2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y));
    return transpose(mat3x3<f32>(r0, r1, r2));
}

fn diag(s: vec3<f32>) -> mat3x3<f32> {
    return mat3x3<f32>(vec3(s.x, 0.0, 0.0), vec3(0.0, s.y, 0.0), vec3(0.0, 0.0, s.z));
}

// R_cw (R S^2 R^T) R_cw^T.
fn cov_cam(rcw: mat3x3<f32>, rq: mat3x3<f32>, s: vec3<f32>) -> mat3x3<f32> {
    let m = rq * diag(s);
    return rcw * (m * transpose(m)) * transpose(rcw);
}

// Colour seen from the camera: clamped value, which channels were
// positive, the view direction (unit) and distance, and the SH basis there
// (for the backward pass).
struct Color { c: vec3<f32>, positive: vec3<bool>, dir: vec3<f32>, len: f32, basis: ShBasis }

fn color_of(i: u32) -> Color {
    var out: Color;
    var c = p_color(i);
    if u.sh_degree > 0u {
        let d = p_mean(i) - u.center.xyz;
        out.len = max(sqrt(d.x * d.x + d.y * d.y + d.z * d.z), 1e-12);
        out.dir = d / out.len;
        out.basis = sh_basis(u.sh_degree, out.dir);
        let o = i * u.k;
        for (var j = 0u; j < u.k / 3u; j++) {
            c += out.basis.v[j + 1u] * vec3(sh[o + 3u * j], sh[o + 3u * j + 1u], sh[o + 3u * j + 2u]);
        }
    }
    out.positive = c > vec3(0.0);
    out.c = max(c, vec3(0.0));
    return out;
}

// Camera-frame mean, the EWA Jacobian rows and the dilated 2-D covariance.
struct Proj {
    mc: vec3<f32>, rq: mat3x3<f32>, q: vec4<f32>, qnorm: f32, s: vec3<f32>,
    sigma_c: mat3x3<f32>, j0: vec3<f32>, j1: vec3<f32>,
    rx: f32, ry: f32, clx: f32, cly: f32, tx: f32, ty: f32,
    p: f32, qq: f32, rr: f32,
}

fn project_core(i: u32) -> Proj {
    var o: Proj;
    let rcw = cam_rot();
    o.mc = rcw * p_mean(i) + cam_t();
    let z = o.mc.z;
    let q = p_quat(i);
    o.qnorm = sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w);
    o.q = q / o.qnorm;
    o.rq = rotmat(o.q);
    o.s = p_scale(i);
    o.sigma_c = cov_cam(rcw, o.rq, o.s);
    o.rx = o.mc.x / z;
    o.ry = o.mc.y / z;
    o.clx = clamp(o.rx, -u.lim.x, u.lim.y);
    o.cly = clamp(o.ry, -u.lim.z, u.lim.w);
    o.tx = z * o.clx;
    o.ty = z * o.cly;
    o.j0 = vec3(u.fx / z, 0.0, -u.fx * o.tx / (z * z));
    o.j1 = vec3(0.0, u.fy / z, -u.fy * o.ty / (z * z));
    let js0 = o.j0 * o.sigma_c;
    let js1 = o.j1 * o.sigma_c;
    o.p = dot(js0, o.j0) + u.eps2d;
    o.qq = dot(js0, o.j1);
    o.rr = dot(js1, o.j1) + u.eps2d;
    return o;
}
