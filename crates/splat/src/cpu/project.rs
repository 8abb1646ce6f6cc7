//! Per-Gaussian EWA projection (gsplat's `fully_fused_projection`) and its
//! backward pass.

use crate::sh;
use crate::{Camera, GaussianModel};

type M3 = [[f32; 3]; 3];

#[inline]
fn matmul(a: &M3, b: &M3) -> M3 {
    let mut c = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            c[i][j] = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
        }
    }
    c
}

#[inline]
fn transpose(a: &M3) -> M3 {
    let mut t = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            t[i][j] = a[j][i];
        }
    }
    t
}

#[inline]
fn matvec(a: &M3, v: [f32; 3]) -> [f32; 3] {
    [
        a[0][0] * v[0] + a[0][1] * v[1] + a[0][2] * v[2],
        a[1][0] * v[0] + a[1][1] * v[1] + a[1][2] * v[2],
        a[2][0] * v[0] + a[2][1] * v[1] + a[2][2] * v[2],
    ]
}

#[inline]
fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// Rotation matrix of a unit quaternion `[w, x, y, z]`.
#[inline]
pub(crate) fn rotmat(q: [f32; 4]) -> M3 {
    let [w, x, y, z] = q;
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

#[inline]
fn normalize4(q: [f32; 4]) -> ([f32; 4], f32) {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    ([q[0] / n, q[1] / n, q[2] / n, q[3] / n], n)
}

/// The camera in the form the kernels use.
#[derive(Clone, Copy, Debug)]
pub(crate) struct CamParams {
    pub r: M3,
    pub t: [f32; 3],
    pub fx: f32,
    pub fy: f32,
    pub cx: f32,
    pub cy: f32,
    pub width: f32,
    pub height: f32,
    pub eps2d: f32,
    pub near: f32,
    /// Camera centre in the world frame (for view directions).
    pub center: [f32; 3],
    /// Limits of `x/z`, `y/z` in the Jacobian (gsplat: 1.3 x the field of view).
    pub lim_x: (f32, f32),
    pub lim_y: (f32, f32),
}

impl CamParams {
    pub fn new(camera: &Camera, eps2d: f32) -> Self {
        let m = camera.cam_from_world.to_matrix4();
        let mut r = [[0.0; 3]; 3];
        for (i, row) in r.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = m[(i, j)];
            }
        }
        let t = [m[(0, 3)], m[(1, 3)], m[(2, 3)]];
        let rt = transpose(&r);
        let c = matvec(&rt, t);
        let k = camera.intrinsics;
        let (w, h) = (camera.width as f32, camera.height as f32);
        let tan_x = 0.5 * w / k.fx;
        let tan_y = 0.5 * h / k.fy;
        Self {
            r,
            t,
            fx: k.fx,
            fy: k.fy,
            cx: k.cx,
            cy: k.cy,
            width: w,
            height: h,
            eps2d,
            near: camera.near,
            center: [-c[0], -c[1], -c[2]],
            lim_x: (k.cx / k.fx + 0.3 * tan_x, (w - k.cx) / k.fx + 0.3 * tan_x),
            lim_y: (k.cy / k.fy + 0.3 * tan_y, (h - k.cy) / k.fy + 0.3 * tan_y),
        }
    }
}

/// A projected Gaussian.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Splat {
    pub mean2d: [f32; 2],
    /// Inverse 2D covariance `(a, b, c)`: `sigma = a dx^2 / 2 + b dx dy + c dy^2 / 2`.
    pub conic: [f32; 3],
    pub depth: f32,
    pub opacity: f32,
    pub color: [f32; 3],
    /// Pixel rectangle `[x0, x1) x [y0, y1)` that holds every pixel where
    /// the Gaussian's alpha can reach 1/255.
    pub bbox: [u32; 4],
    /// Larger axis of the 3-sigma box, pixels.
    pub radius: f32,
    /// `ln(255 o)` plus a margin: beyond this `sigma` the alpha is surely
    /// below 1/255 (a pre-test before the exponential; the exact test
    /// follows it, so results do not change).
    pub sigma_cut: f32,
}

/// Projects Gaussian `i`; `None` when culled (behind the near plane,
/// degenerate, its 3-sigma box outside the image, or too transparent to
/// ever pass the 1/255 alpha threshold).
pub(crate) fn project(model: &GaussianModel, i: usize, cam: &CamParams) -> Option<Splat> {
    let mean = model.means[i];
    let mc = add(matvec(&cam.r, mean), cam.t);
    let z = mc[2];
    if z <= cam.near {
        return None;
    }
    let (q, _) = normalize4(model.rotations[i]);
    let rq = rotmat(q);
    let s = model.scale(i);
    let sigma_c = cov_cam(&cam.r, &rq, s);
    let tx = z * (mc[0] / z).clamp(-cam.lim_x.0, cam.lim_x.1);
    let ty = z * (mc[1] / z).clamp(-cam.lim_y.0, cam.lim_y.1);
    let j = [
        [cam.fx / z, 0.0, -cam.fx * tx / (z * z)],
        [0.0, cam.fy / z, -cam.fy * ty / (z * z)],
    ];
    let cov = cov2d(&j, &sigma_c);
    let (p, qq, rr) = (cov[0] + cam.eps2d, cov[1], cov[2] + cam.eps2d);
    let det = p * rr - qq * qq;
    if det <= 0.0 {
        return None;
    }
    let det_c = det.max(1e-10);
    let conic = [rr / det_c, -qq / det_c, p / det_c];
    let mean2d = [cam.fx * mc[0] / z + cam.cx, cam.fy * mc[1] / z + cam.cy];
    let (rad_x, rad_y) = ((3.0 * p.sqrt()).ceil(), (3.0 * rr.sqrt()).ceil());
    if !(mean2d[0] + rad_x > 0.0
        && mean2d[0] - rad_x < cam.width
        && mean2d[1] + rad_y > 0.0
        && mean2d[1] - rad_y < cam.height)
    {
        return None;
    }
    let opacity = model.opacity(i);
    // alpha >= 1/255 needs sigma <= ln(255 o); the ellipse's bounding box,
    // padded by a pixel so the per-pixel test alone decides.
    let tau = (255.0 * opacity).ln();
    if tau.is_nan() || tau <= 0.0 {
        return None;
    }
    let (ex, ey) = ((2.0 * tau * p).sqrt(), (2.0 * tau * rr).sqrt());
    let x0 = (mean2d[0] - ex - 1.5).ceil().max(0.0);
    let x1 = (mean2d[0] + ex + 0.5).floor().min(cam.width - 1.0) + 1.0;
    let y0 = (mean2d[1] - ey - 1.5).ceil().max(0.0);
    let y1 = (mean2d[1] + ey + 0.5).floor().min(cam.height - 1.0) + 1.0;
    if !(x1 > x0 && y1 > y0) {
        return None;
    }
    let color = color_of(model, i, cam);
    Some(Splat {
        mean2d,
        conic,
        depth: z,
        opacity,
        color,
        bbox: [x0 as u32, y0 as u32, x1 as u32, y1 as u32],
        radius: rad_x.max(rad_y),
        sigma_cut: tau + 1e-3 * tau.max(1.0),
    })
}

#[inline]
fn add(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// `R_cw (R S^2 R^T) R_cw^T`.
#[inline]
fn cov_cam(rcw: &M3, rq: &M3, s: [f32; 3]) -> M3 {
    let mut m = *rq;
    for row in &mut m {
        for (v, sk) in row.iter_mut().zip(s) {
            *v *= sk;
        }
    }
    let w = matmul(&m, &transpose(&m));
    matmul(&matmul(rcw, &w), &transpose(rcw))
}

/// `J Sigma J^T` as `(xx, xy, yy)`.
#[inline]
fn cov2d(j: &[[f32; 3]; 2], s: &M3) -> [f32; 3] {
    let js0 = [
        j[0][0] * s[0][0] + j[0][1] * s[1][0] + j[0][2] * s[2][0],
        j[0][0] * s[0][1] + j[0][1] * s[1][1] + j[0][2] * s[2][1],
        j[0][0] * s[0][2] + j[0][1] * s[1][2] + j[0][2] * s[2][2],
    ];
    let js1 = [
        j[1][0] * s[0][0] + j[1][1] * s[1][0] + j[1][2] * s[2][0],
        j[1][0] * s[0][1] + j[1][1] * s[1][1] + j[1][2] * s[2][1],
        j[1][0] * s[0][2] + j[1][1] * s[1][2] + j[1][2] * s[2][2],
    ];
    let dot = |a: [f32; 3], b: [f32; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    [dot(js0, j[0]), dot(js0, j[1]), dot(js1, j[1])]
}

/// Colour of Gaussian `i` seen from the camera (the clamped value).
fn color_of(model: &GaussianModel, i: usize, cam: &CamParams) -> [f32; 3] {
    let mut c = model.colors[i];
    if model.sh_degree > 0 {
        let (dir, _) = view_dir(model, i, cam);
        add_sh(model, i, &sh::values(model.sh_degree, dir), &mut c);
    }
    c.map(|x| x.max(0.0))
}

/// The unit direction from the camera centre to Gaussian `i`'s mean, and
/// the distance.
fn view_dir(model: &GaussianModel, i: usize, cam: &CamParams) -> ([f32; 3], f32) {
    let m = model.means[i];
    let d = [
        m[0] - cam.center[0],
        m[1] - cam.center[1],
        m[2] - cam.center[2],
    ];
    let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt().max(1e-12);
    ([d[0] / len, d[1] / len, d[2] / len], len)
}

/// Adds Gaussian `i`'s SH bands, weighted by `basis`, to `c`.
fn add_sh(model: &GaussianModel, i: usize, basis: &[f32; 16], c: &mut [f32; 3]) {
    let k = model.sh_rest_len();
    let rest = &model.sh_rest[i * k..(i + 1) * k];
    for (b, coeffs) in rest.chunks_exact(3).enumerate() {
        for ch in 0..3 {
            c[ch] += basis[b + 1] * coeffs[ch];
        }
    }
}

/// Colour of Gaussian `i` seen from the camera for the backward pass: the
/// unclamped value's sign per channel (for the clamp's gradient), the SH
/// basis with its gradient and the view direction (unit, with the
/// distance) when the model has SH bands.
fn color_grad_of(model: &GaussianModel, i: usize, cam: &CamParams) -> ([bool; 3], Option<ShView>) {
    let mut c = model.colors[i];
    let view = if model.sh_degree > 0 {
        let (dir, len) = view_dir(model, i, cam);
        let (basis, grad) = sh::basis(model.sh_degree, dir);
        add_sh(model, i, &basis, &mut c);
        Some(ShView {
            dir,
            len,
            basis,
            grad,
        })
    } else {
        None
    };
    (c.map(|x| x > 0.0), view)
}

struct ShView {
    dir: [f32; 3],
    len: f32,
    basis: [f32; 16],
    grad: [[f32; 3]; 16],
}

/// Gradients of one Gaussian with respect to its parameters and the pose.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct SplatGrad {
    pub mean: [f32; 3],
    pub rotation: [f32; 4],
    pub scale: [f32; 3],
    pub opacity: f32,
    pub color: [f32; 3],
    pub pose: [f64; 6],
}

/// Gradients arriving from the rasterizer for one Gaussian.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct RasterGrad {
    pub mean2d: [f32; 2],
    pub conic: [f32; 3],
    pub depth: f32,
    pub opacity: f32,
    pub color: [f32; 3],
}

/// Backward of [`project`] for a Gaussian that was visible; writes the SH
/// gradients into `v_sh_rest` (this Gaussian's slice).
pub(crate) fn project_backward(
    model: &GaussianModel,
    i: usize,
    cam: &CamParams,
    g: &RasterGrad,
    v_sh_rest: &mut [f32],
) -> SplatGrad {
    let mean = model.means[i];
    let mc = add(matvec(&cam.r, mean), cam.t);
    let z = mc[2];
    let (q, qnorm) = normalize4(model.rotations[i]);
    let rq = rotmat(q);
    let s = model.scale(i);
    let sigma_c = cov_cam(&cam.r, &rq, s);
    let (rx, ry) = (mc[0] / z, mc[1] / z);
    let (clx, cly) = (
        rx.clamp(-cam.lim_x.0, cam.lim_x.1),
        ry.clamp(-cam.lim_y.0, cam.lim_y.1),
    );
    let (tx, ty) = (z * clx, z * cly);
    let j = [
        [cam.fx / z, 0.0, -cam.fx * tx / (z * z)],
        [0.0, cam.fy / z, -cam.fy * ty / (z * z)],
    ];
    let cov = cov2d(&j, &sigma_c);
    let (p, qq, rr) = (cov[0] + cam.eps2d, cov[1], cov[2] + cam.eps2d);
    let det = (p * rr - qq * qq).max(1e-10);
    let (a, b, c) = (rr / det, -qq / det, p / det);
    // conic -> Sigma': dL/dSigma' = -G V G, V = [[va, vb/2], [vb/2, vc]].
    let (va, vb, vc) = (g.conic[0], 0.5 * g.conic[1], g.conic[2]);
    // G V
    let gv00 = a * va + b * vb;
    let gv01 = a * vb + b * vc;
    let gv10 = b * va + c * vb;
    let gv11 = b * vb + c * vc;
    // (G V) G
    let s00 = -(gv00 * a + gv01 * b);
    let s01 = -(gv00 * b + gv01 * c);
    let s11 = -(gv10 * b + gv11 * c);
    let sm = [[s00, s01], [s01, s11]];
    // cov2d = J Sigma_c J^T: v_Sigma_c = J^T S J, v_J = 2 S J Sigma_c.
    let mut v_sigma_c = [[0.0f32; 3]; 3];
    for (r, row) in v_sigma_c.iter_mut().enumerate() {
        for (cc, v) in row.iter_mut().enumerate() {
            let mut acc = 0.0;
            for k in 0..2 {
                for l in 0..2 {
                    acc += j[k][r] * sm[k][l] * j[l][cc];
                }
            }
            *v = acc;
        }
    }
    let mut v_j = [[0.0f32; 3]; 2];
    for (k, row) in v_j.iter_mut().enumerate() {
        for (cc, v) in row.iter_mut().enumerate() {
            let mut acc = 0.0;
            for l in 0..2 {
                for m in 0..3 {
                    acc += sm[k][l] * j[l][m] * sigma_c[m][cc];
                }
            }
            *v = 2.0 * acc;
        }
    }
    // Mean in the camera frame: from mean2d, depth and J.
    let mut v_mc = [0.0f32; 3];
    v_mc[0] += g.mean2d[0] * cam.fx / z;
    v_mc[1] += g.mean2d[1] * cam.fy / z;
    v_mc[2] += -(g.mean2d[0] * cam.fx * mc[0] + g.mean2d[1] * cam.fy * mc[1]) / (z * z);
    v_mc[2] += g.depth;
    // J00 = fx/z, J02 = -fx tx / z^2 (tx = x unclamped, z * lim clamped).
    let z2 = z * z;
    let z3 = z2 * z;
    v_mc[2] += v_j[0][0] * (-cam.fx / z2) + v_j[1][1] * (-cam.fy / z2);
    let x_free = rx == clx;
    let y_free = ry == cly;
    if x_free {
        v_mc[0] += v_j[0][2] * (-cam.fx / z2);
        v_mc[2] += v_j[0][2] * (2.0 * cam.fx * tx / z3);
    } else {
        // tx = z * lim: d(-fx tx / z^2)/dz = fx lim / z^2.
        v_mc[2] += v_j[0][2] * (cam.fx * clx / z2);
    }
    if y_free {
        v_mc[1] += v_j[1][2] * (-cam.fy / z2);
        v_mc[2] += v_j[1][2] * (2.0 * cam.fy * ty / z3);
    } else {
        v_mc[2] += v_j[1][2] * (cam.fy * cly / z2);
    }
    // World mean and pose (left perturbation: d mc = d rho + d phi x mc).
    let rt = transpose(&cam.r);
    let mut v_mean = matvec(&rt, v_mc);
    let mut pose = [0.0f64; 6];
    let w = cross(mc, v_mc);
    for k in 0..3 {
        pose[k] += f64::from(v_mc[k]);
        pose[3 + k] += f64::from(w[k]);
    }
    // Sigma_c = Rcw Sigma_w Rcw^T: pose rotation part from A = Sigma_c G - G Sigma_c.
    let sg = matmul(&sigma_c, &v_sigma_c);
    let gs = matmul(&v_sigma_c, &sigma_c);
    let am = |r: usize, c: usize| sg[r][c] - gs[r][c];
    pose[3] += f64::from(am(1, 2) - am(2, 1));
    pose[4] += f64::from(am(2, 0) - am(0, 2));
    pose[5] += f64::from(am(0, 1) - am(1, 0));
    let v_sigma_w = matmul(&matmul(&rt, &v_sigma_c), &cam.r);
    // Sigma_w = M M^T, M = R S: v_M = 2 v_Sigma_w M.
    let mut m = rq;
    for row in &mut m {
        for (v, sk) in row.iter_mut().zip(s) {
            *v *= sk;
        }
    }
    let v_m = matmul(&v_sigma_w, &m).map(|row| row.map(|v| 2.0 * v));
    let mut v_r = [[0.0f32; 3]; 3];
    let mut v_s = [0.0f32; 3];
    for r in 0..3 {
        for k in 0..3 {
            v_r[r][k] = v_m[r][k] * s[k];
            v_s[k] += v_m[r][k] * rq[r][k];
        }
    }
    // R(q) -> q (unit), then the normalisation.
    let [qw, qx, qy, qz] = q;
    let dot = |d: M3| -> f32 {
        let mut acc = 0.0;
        for r in 0..3 {
            for k in 0..3 {
                acc += v_r[r][k] * d[r][k];
            }
        }
        acc
    };
    let vq_hat = [
        dot([
            [0.0, -2.0 * qz, 2.0 * qy],
            [2.0 * qz, 0.0, -2.0 * qx],
            [-2.0 * qy, 2.0 * qx, 0.0],
        ]),
        dot([
            [0.0, 2.0 * qy, 2.0 * qz],
            [2.0 * qy, -4.0 * qx, -2.0 * qw],
            [2.0 * qz, 2.0 * qw, -4.0 * qx],
        ]),
        dot([
            [-4.0 * qy, 2.0 * qx, 2.0 * qw],
            [2.0 * qx, 0.0, 2.0 * qz],
            [-2.0 * qw, 2.0 * qz, -4.0 * qy],
        ]),
        dot([
            [-4.0 * qz, -2.0 * qw, 2.0 * qx],
            [2.0 * qw, -4.0 * qz, 2.0 * qy],
            [2.0 * qx, 2.0 * qy, 0.0],
        ]),
    ];
    let qd = q[0] * vq_hat[0] + q[1] * vq_hat[1] + q[2] * vq_hat[2] + q[3] * vq_hat[3];
    let rotation = [0, 1, 2, 3].map(|k| (vq_hat[k] - q[k] * qd) / qnorm);
    // Colour: clamp, SH coefficients and the view direction.
    let (positive, view) = color_grad_of(model, i, cam);
    let v_color = [0, 1, 2].map(|ch| if positive[ch] { g.color[ch] } else { 0.0 });
    if let Some(view) = view {
        let mut v_dir = [0.0f32; 3];
        let k = model.sh_rest_len();
        let rest = &model.sh_rest[i * k..(i + 1) * k];
        for (bi, (coeffs, out)) in rest
            .chunks_exact(3)
            .zip(v_sh_rest.chunks_exact_mut(3))
            .enumerate()
        {
            let band = bi + 1;
            let mut proj = 0.0;
            for ch in 0..3 {
                out[ch] = view.basis[band] * v_color[ch];
                proj += coeffs[ch] * v_color[ch];
            }
            for a in 0..3 {
                v_dir[a] += view.grad[band][a] * proj;
            }
        }
        // dir = d / |d|: v_d = (v_dir - dir (dir . v_dir)) / |d|.
        let dd = view.dir[0] * v_dir[0] + view.dir[1] * v_dir[1] + view.dir[2] * v_dir[2];
        for a in 0..3 {
            v_mean[a] += (v_dir[a] - view.dir[a] * dd) / view.len;
        }
    }
    SplatGrad {
        mean: v_mean,
        rotation,
        scale: v_s,
        opacity: g.opacity,
        color: v_color,
        pose,
    }
}
