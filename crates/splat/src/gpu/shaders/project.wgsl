// Projection of every Gaussian (gsplat's fully_fused_projection, the CPU's
// `project`): the splat record, its depth key (NO_KEY when culled), its
// tile count and its screen radius.

@group(0) @binding(0) var<uniform> u: U;
@group(0) @binding(1) var<storage, read> params: array<f32>;
@group(0) @binding(2) var<storage, read> sh: array<f32>;
@group(0) @binding(3) var<storage, read_write> splats: array<Splat>;
@group(0) @binding(4) var<storage, read_write> keys: array<u32>;
@group(0) @binding(5) var<storage, read_write> vals: array<u32>;
@group(0) @binding(6) var<storage, read_write> counts: array<u32>;
@group(0) @binding(7) var<storage, read_write> radii: array<f32>;

fn cull(i: u32) {
    keys[i] = NO_KEY;
    counts[i] = 0u;
    radii[i] = 0.0;
}

@compute @workgroup_size(256)
fn main(@builtin(global_invocation_id) gid: vec3<u32>,
        @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = flat_index(gid, nwg);
    if i >= u.n {
        return;
    }
    vals[i] = i;
    let mc = cam_rot() * p_mean(i) + cam_t();
    if !(mc.z > u.near) {
        cull(i);
        return;
    }
    let o = project_core(i);
    let det = o.p * o.rr - o.qq * o.qq;
    if !(det > 0.0) {
        cull(i);
        return;
    }
    let det_c = max(det, 1e-10);
    let z = o.mc.z;
    let mx = u.fx * o.mc.x / z + u.cx;
    let my = u.fy * o.mc.y / z + u.cy;
    let rad_x = ceil(3.0 * sqrt(o.p));
    let rad_y = ceil(3.0 * sqrt(o.rr));
    if !(mx + rad_x > 0.0 && mx - rad_x < u.width && my + rad_y > 0.0 && my - rad_y < u.height) {
        cull(i);
        return;
    }
    let opacity = params[i * PSTRIDE + 10u];
    let tau = log(255.0 * opacity);
    if !(tau > 0.0) {
        cull(i);
        return;
    }
    let ex = sqrt(2.0 * tau * o.p);
    let ey = sqrt(2.0 * tau * o.rr);
    let x0 = max(ceil(mx - ex - 1.5), 0.0);
    let x1 = min(floor(mx + ex + 0.5), u.width - 1.0) + 1.0;
    let y0 = max(ceil(my - ey - 1.5), 0.0);
    let y1 = min(floor(my + ey + 0.5), u.height - 1.0) + 1.0;
    if !(x1 > x0 && y1 > y0) {
        cull(i);
        return;
    }
    let col = color_of(i);
    var s: Splat;
    s.mx = mx; s.my = my;
    s.ca = o.rr / det_c; s.cb = -o.qq / det_c; s.cc = o.p / det_c;
    s.depth = z; s.opacity = opacity;
    s.r = col.c.x; s.g = col.c.y; s.b = col.c.z;
    s.x0 = u32(x0); s.y0 = u32(y0); s.x1 = u32(x1); s.y1 = u32(y1);
    s.radius = max(rad_x, rad_y);
    s.sigma_cut = tau + 1e-3 * max(tau, 1.0);
    splats[i] = s;
    keys[i] = bitcast<u32>(z);
    let tiles = ((s.x1 - 1u) / TILE + 1u - s.x0 / TILE) * ((s.y1 - 1u) / TILE + 1u - s.y0 / TILE);
    counts[i] = tiles;
    radii[i] = s.radius;
}
