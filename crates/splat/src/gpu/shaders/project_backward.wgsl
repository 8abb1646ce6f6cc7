// Backward of the projection for every visible Gaussian (the CPU's
// `project_backward`). Writes one record per Gaussian: mean (3), quaternion
// (4), linear scale (3), opacity (1), colour (3), |dL/d mean2d| in NDC (1),
// this Gaussian's share of the pose gradient (6, left perturbation,
// rho then phi; summed on the host in f64) and the SH coefficients (k).

@group(0) @binding(0) var<uniform> u: U;
@group(0) @binding(1) var<storage, read> params: array<f32>;
@group(0) @binding(2) var<storage, read> sh: array<f32>;
@group(0) @binding(3) var<storage, read> ids: array<u32>;
@group(0) @binding(4) var<storage, read> rgrad: array<f32>;
@group(0) @binding(5) var<storage, read_write> grads: array<f32>;

fn outer(a: vec3<f32>, b: vec3<f32>) -> mat3x3<f32> {
    return mat3x3<f32>(a * b.x, a * b.y, a * b.z);
}

fn rows(r0: vec3<f32>, r1: vec3<f32>, r2: vec3<f32>) -> mat3x3<f32> {
    return transpose(mat3x3<f32>(r0, r1, r2));
}

fn frob(a: mat3x3<f32>, b: mat3x3<f32>) -> f32 {
    return dot(a[0], b[0]) + dot(a[1], b[1]) + dot(a[2], b[2]);
}

@compute @workgroup_size(256)
fn main(@builtin(global_invocation_id) gid: vec3<u32>,
        @builtin(num_workgroups) nwg: vec3<u32>) {
    let j = flat_index(gid, nwg);
    if j >= u.n {
        return;
    }
    let i = ids[j];
    let g0 = 10u * j;
    let g_mean2d = vec2(rgrad[g0], rgrad[g0 + 1u]);
    let g_conic = vec3(rgrad[g0 + 2u], rgrad[g0 + 3u], rgrad[g0 + 4u]);
    let g_depth = rgrad[g0 + 5u];
    let g_opacity = rgrad[g0 + 6u];
    let g_color = vec3(rgrad[g0 + 7u], rgrad[g0 + 8u], rgrad[g0 + 9u]);

    let o = project_core(i);
    let mc = o.mc;
    let z = mc.z;
    let det = max(o.p * o.rr - o.qq * o.qq, 1e-10);
    let a = o.rr / det;
    let b = -o.qq / det;
    let c = o.p / det;
    // conic -> Sigma': dL/dSigma' = -G V G, V = [[va, vb/2], [vb/2, vc]].
    let va = g_conic.x;
    let vb = 0.5 * g_conic.y;
    let vc = g_conic.z;
    let gv00 = a * va + b * vb;
    let gv01 = a * vb + b * vc;
    let gv10 = b * va + c * vb;
    let gv11 = b * vb + c * vc;
    let s00 = -(gv00 * a + gv01 * b);
    let s01 = -(gv00 * b + gv01 * c);
    let s11 = -(gv10 * b + gv11 * c);
    // cov2d = J Sigma_c J^T: v_Sigma_c = J^T S J, v_J = 2 S J Sigma_c.
    let v_sigma_c = s00 * outer(o.j0, o.j0) + s01 * (outer(o.j0, o.j1) + outer(o.j1, o.j0))
        + s11 * outer(o.j1, o.j1);
    let js0 = o.j0 * o.sigma_c;
    let js1 = o.j1 * o.sigma_c;
    let vj0 = 2.0 * (s00 * js0 + s01 * js1);
    let vj1 = 2.0 * (s01 * js0 + s11 * js1);
    // Camera-frame mean.
    var v_mc = vec3(g_mean2d.x * u.fx / z, g_mean2d.y * u.fy / z,
        -(g_mean2d.x * u.fx * mc.x + g_mean2d.y * u.fy * mc.y) / (z * z) + g_depth);
    let z2 = z * z;
    let z3 = z2 * z;
    v_mc.z += vj0.x * (-u.fx / z2) + vj1.y * (-u.fy / z2);
    if o.rx == o.clx {
        v_mc.x += vj0.z * (-u.fx / z2);
        v_mc.z += vj0.z * (2.0 * u.fx * o.tx / z3);
    } else {
        v_mc.z += vj0.z * (u.fx * o.clx / z2);
    }
    if o.ry == o.cly {
        v_mc.y += vj1.z * (-u.fy / z2);
        v_mc.z += vj1.z * (2.0 * u.fy * o.ty / z3);
    } else {
        v_mc.z += vj1.z * (u.fy * o.cly / z2);
    }
    // World mean and pose (left perturbation: d mc = d rho + d phi x mc).
    let rcw = cam_rot();
    let rt = transpose(rcw);
    var v_mean = rt * v_mc;
    var pose_rho = v_mc;
    var pose_phi = cross(mc, v_mc);
    // Sigma_c = R Sigma_w R^T: rotation part from A = Sigma_c G - G Sigma_c.
    let am = o.sigma_c * v_sigma_c - v_sigma_c * o.sigma_c;
    pose_phi += vec3(am[2][1] - am[1][2], am[0][2] - am[2][0], am[1][0] - am[0][1]);
    let v_sigma_w = rt * v_sigma_c * rcw;
    // Sigma_w = M M^T, M = R S.
    let m = o.rq * diag(o.s);
    let v_m = 2.0 * (v_sigma_w * m);
    let v_r = v_m * diag(o.s);
    let v_s = vec3(dot(v_m[0], o.rq[0]), dot(v_m[1], o.rq[1]), dot(v_m[2], o.rq[2]));
    let qw = o.q.x; let qx = o.q.y; let qy = o.q.z; let qz = o.q.w;
    let vq_hat = vec4(
        frob(v_r, rows(vec3(0.0, -2.0 * qz, 2.0 * qy), vec3(2.0 * qz, 0.0, -2.0 * qx),
            vec3(-2.0 * qy, 2.0 * qx, 0.0))),
        frob(v_r, rows(vec3(0.0, 2.0 * qy, 2.0 * qz), vec3(2.0 * qy, -4.0 * qx, -2.0 * qw),
            vec3(2.0 * qz, 2.0 * qw, -4.0 * qx))),
        frob(v_r, rows(vec3(-4.0 * qy, 2.0 * qx, 2.0 * qw), vec3(2.0 * qx, 0.0, 2.0 * qz),
            vec3(-2.0 * qw, 2.0 * qz, -4.0 * qy))),
        frob(v_r, rows(vec3(-4.0 * qz, -2.0 * qw, 2.0 * qx), vec3(2.0 * qw, -4.0 * qz, 2.0 * qy),
            vec3(2.0 * qx, 2.0 * qy, 0.0))));
    let qd = dot(o.q, vq_hat);
    let v_rot = (vq_hat - o.q * qd) / o.qnorm;
    // Colour: clamp, SH coefficients and the view direction.
    let col = color_of(i);
    let v_color = select(vec3(0.0), g_color, col.positive);
    let out = i * u.stride;
    if u.sh_degree > 0u {
        var v_dir = vec3(0.0);
        let so = i * u.k;
        for (var bi = 0u; bi < u.k / 3u; bi++) {
            let coeffs = vec3(sh[so + 3u * bi], sh[so + 3u * bi + 1u], sh[so + 3u * bi + 2u]);
            let gsh = col.basis.v[bi + 1u] * v_color;
            grads[out + 21u + 3u * bi] = gsh.x;
            grads[out + 22u + 3u * bi] = gsh.y;
            grads[out + 23u + 3u * bi] = gsh.z;
            v_dir += col.basis.g[bi + 1u] * dot(coeffs, v_color);
        }
        let dd = dot(col.dir, v_dir);
        v_mean += (v_dir - col.dir * dd) / col.len;
    }
    grads[out] = v_mean.x;
    grads[out + 1u] = v_mean.y;
    grads[out + 2u] = v_mean.z;
    grads[out + 3u] = v_rot.x;
    grads[out + 4u] = v_rot.y;
    grads[out + 5u] = v_rot.z;
    grads[out + 6u] = v_rot.w;
    grads[out + 7u] = v_s.x;
    grads[out + 8u] = v_s.y;
    grads[out + 9u] = v_s.z;
    grads[out + 10u] = g_opacity;
    grads[out + 11u] = v_color.x;
    grads[out + 12u] = v_color.y;
    grads[out + 13u] = v_color.z;
    let hw = 0.5 * u.width;
    let hh = 0.5 * u.height;
    grads[out + 14u] = sqrt((g_mean2d.x * hw) * (g_mean2d.x * hw) + (g_mean2d.y * hh) * (g_mean2d.y * hh));
    grads[out + 15u] = pose_rho.x;
    grads[out + 16u] = pose_rho.y;
    grads[out + 17u] = pose_rho.z;
    grads[out + 18u] = pose_phi.x;
    grads[out + 19u] = pose_phi.y;
    grads[out + 20u] = pose_phi.z;
}
