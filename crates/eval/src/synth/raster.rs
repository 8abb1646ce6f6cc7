//! A small CPU renderer for synthetic frames: z-buffered triangles with
//! perspective-correct texture coordinates and bilinear texture lookup,
//! analytic capsules (the hand occluder), Lambert shading with ambient
//! light, then sensor noise and blur.

use gsgtrack_lie::{Action, SE3};
use gsgtrack_splat::Intrinsics;
use gsgtrack_splat::rng::Rng;
use nalgebra::Vector3;
use rayon::prelude::*;

use super::mesh::Mesh;

/// What covers a pixel.
pub mod label {
    /// Nothing (background colour).
    pub const NONE: u8 = 0;
    /// The tracked object.
    pub const OBJECT: u8 = 1;
    /// The hand occluder.
    pub const OCCLUDER: u8 = 2;
    /// Other scene geometry (a table).
    pub const SCENE: u8 = 3;
}

/// A frame being drawn: colour, depth (camera z, infinity = empty) and the
/// label of the nearest surface.
#[derive(Clone, Debug)]
pub struct Frame {
    /// Width.
    pub width: usize,
    /// Height.
    pub height: usize,
    /// RGB, row-major.
    pub rgb: Vec<f32>,
    /// Depth of the nearest surface.
    pub depth: Vec<f32>,
    /// Label of the nearest surface.
    pub label: Vec<u8>,
}

impl Frame {
    /// A frame with the given background image (RGB) and nothing drawn.
    pub fn new(width: usize, height: usize, background: Vec<f32>) -> Self {
        Self {
            width,
            height,
            rgb: background,
            depth: vec![f32::INFINITY; width * height],
            label: vec![label::NONE; width * height],
        }
    }
}

/// A directional light in the camera frame plus ambient light.
#[derive(Clone, Copy, Debug)]
pub struct Light {
    /// Unit direction from the surface towards the light.
    pub toward_light: [f32; 3],
    /// Ambient term.
    pub ambient: f32,
    /// Diffuse term.
    pub diffuse: f32,
}

impl Light {
    fn shade(&self, n: [f32; 3]) -> f32 {
        let l = self.toward_light;
        let d = (n[0] * l[0] + n[1] * l[1] + n[2] * l[2]).abs();
        self.ambient + self.diffuse * d
    }
}

/// Draws `mesh` posed by `cam_from_obj`, depth-tested, with `label`.
pub fn draw_mesh(
    frame: &mut Frame,
    mesh: &Mesh,
    k: &Intrinsics,
    cam_from_obj: &SE3<f64>,
    light: &Light,
    lbl: u8,
) {
    let r = cam_from_obj.rotation();
    let pc: Vec<[f32; 3]> = mesh
        .positions
        .iter()
        .map(|p| {
            let q = cam_from_obj.act(&Vector3::new(
                f64::from(p[0]),
                f64::from(p[1]),
                f64::from(p[2]),
            ));
            [q.x as f32, q.y as f32, q.z as f32]
        })
        .collect();
    let nc: Vec<[f32; 3]> = mesh
        .normals
        .iter()
        .map(|n| {
            let q = r.act(&Vector3::new(
                f64::from(n[0]),
                f64::from(n[1]),
                f64::from(n[2]),
            ));
            [q.x as f32, q.y as f32, q.z as f32]
        })
        .collect();
    let proj: Vec<[f32; 2]> = pc
        .iter()
        .map(|p| [k.fx * p[0] / p[2] + k.cx, k.fy * p[1] / p[2] + k.cy])
        .collect();
    let (w, h) = (frame.width, frame.height);
    const BAND: usize = 16;
    frame
        .rgb
        .par_chunks_mut(3 * w * BAND)
        .zip(frame.depth.par_chunks_mut(w * BAND))
        .zip(frame.label.par_chunks_mut(w * BAND))
        .enumerate()
        .for_each(|(band, ((rgb, depth), labels))| {
            let y0 = band * BAND;
            let y1 = (y0 + BAND).min(h);
            for (ti, tri) in mesh.triangles.iter().enumerate() {
                let [a, b, c] = tri.map(|i| i as usize);
                if pc[a][2] <= 0.01 || pc[b][2] <= 0.01 || pc[c][2] <= 0.01 {
                    continue;
                }
                let (pa, pb, pcp) = (proj[a], proj[b], proj[c]);
                let miny = pa[1].min(pb[1]).min(pcp[1]);
                let maxy = pa[1].max(pb[1]).max(pcp[1]);
                let ya = ((miny - 0.5).ceil().max(y0 as f32)) as usize;
                let yb = ((maxy - 0.5).floor() + 1.0).clamp(0.0, y1 as f32) as usize;
                if ya >= yb {
                    continue;
                }
                let minx = pa[0].min(pb[0]).min(pcp[0]);
                let maxx = pa[0].max(pb[0]).max(pcp[0]);
                let xa = (minx - 0.5).ceil().max(0.0) as usize;
                let xb = ((maxx - 0.5).floor() + 1.0).clamp(0.0, w as f32) as usize;
                if xa >= xb {
                    continue;
                }
                let area = (pb[0] - pa[0]) * (pcp[1] - pa[1]) - (pb[1] - pa[1]) * (pcp[0] - pa[0]);
                if area.abs() < 1e-12 {
                    continue;
                }
                let inv_area = 1.0 / area;
                let iz = [1.0 / pc[a][2], 1.0 / pc[b][2], 1.0 / pc[c][2]];
                for y in ya..yb {
                    let py = y as f32 + 0.5;
                    for x in xa..xb {
                        let px = x as f32 + 0.5;
                        let w0 = ((pb[0] - px) * (pcp[1] - py) - (pb[1] - py) * (pcp[0] - px))
                            * inv_area;
                        let w1 = ((pcp[0] - px) * (pa[1] - py) - (pcp[1] - py) * (pa[0] - px))
                            * inv_area;
                        let w2 = 1.0 - w0 - w1;
                        if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                            continue;
                        }
                        let izp = w0 * iz[0] + w1 * iz[1] + w2 * iz[2];
                        let z = 1.0 / izp;
                        let p = (y - y0) * w + x;
                        if z >= depth[p] {
                            continue;
                        }
                        // Perspective-correct weights.
                        let (l0, l1, l2) = (w0 * iz[0] * z, w1 * iz[1] * z, w2 * iz[2] * z);
                        let uv = [
                            l0 * mesh.uvs[a][0] + l1 * mesh.uvs[b][0] + l2 * mesh.uvs[c][0],
                            l0 * mesh.uvs[a][1] + l1 * mesh.uvs[b][1] + l2 * mesh.uvs[c][1],
                        ];
                        let mut n = [0.0f32; 3];
                        for q in 0..3 {
                            n[q] = l0 * nc[a][q] + l1 * nc[b][q] + l2 * nc[c][q];
                        }
                        let nn = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt().max(1e-12);
                        let s = light.shade([n[0] / nn, n[1] / nn, n[2] / nn]);
                        let col = mesh.color(ti, uv, [l0, l1, l2]);
                        depth[p] = z;
                        labels[p] = lbl;
                        for q in 0..3 {
                            rgb[3 * p + q] = (col[q] * s).min(1.0);
                        }
                    }
                }
            }
        });
}

/// A capsule: the points within `radius` of the segment `a`-`b` (camera
/// frame, metres).
#[derive(Clone, Copy, Debug)]
pub struct Capsule {
    /// One end.
    pub a: [f32; 3],
    /// The other end.
    pub b: [f32; 3],
    /// Radius.
    pub radius: f32,
}

/// Ray (from the origin along `d`) against a capsule: the ray parameter of
/// the first hit and the surface normal (Inigo Quilez's formula).
fn hit_capsule(d: [f32; 3], cap: &Capsule) -> Option<(f32, [f32; 3])> {
    let dot = |u: [f32; 3], v: [f32; 3]| u[0] * v[0] + u[1] * v[1] + u[2] * v[2];
    let sub = |u: [f32; 3], v: [f32; 3]| [u[0] - v[0], u[1] - v[1], u[2] - v[2]];
    let ba = sub(cap.b, cap.a);
    let oa = [-cap.a[0], -cap.a[1], -cap.a[2]];
    let baba = dot(ba, ba);
    let bard = dot(ba, d);
    let baoa = dot(ba, oa);
    let rdoa = dot(d, oa);
    let oaoa = dot(oa, oa);
    let dd = dot(d, d);
    let a = baba * dd - bard * bard;
    let b = baba * rdoa - baoa * bard;
    let c = baba * oaoa - baoa * baoa - cap.radius * cap.radius * baba;
    let h = b * b - a * c;
    let mut t = None;
    if h >= 0.0 && a > 1e-12 {
        let tt = (-b - h.sqrt()) / a;
        let y = baoa + tt * bard;
        if y > 0.0 && y < baba && tt > 0.0 {
            t = Some(tt);
        }
    }
    if t.is_none() {
        // Caps: spheres at the ends.
        for end in [cap.a, cap.b] {
            let oc = [-end[0], -end[1], -end[2]];
            let bq = dot(oc, d);
            let cq = dot(oc, oc) - cap.radius * cap.radius;
            let hq = bq * bq - dd * cq;
            if hq >= 0.0 {
                let tt = (-bq - hq.sqrt()) / dd;
                if tt > 0.0 && t.is_none_or(|cur| tt < cur) {
                    t = Some(tt);
                }
            }
        }
    }
    let t = t?;
    let p = [d[0] * t, d[1] * t, d[2] * t];
    let pa = sub(p, cap.a);
    let hpar = (dot(pa, ba) / baba).clamp(0.0, 1.0);
    let n = sub(pa, [ba[0] * hpar, ba[1] * hpar, ba[2] * hpar]);
    let l = dot(n, n).sqrt().max(1e-12);
    Some((t, [n[0] / l, n[1] / l, n[2] / l]))
}

/// Draws capsules of one colour, depth-tested (the camera looks along +z;
/// with the ray `d = ((x - cx) / fx, (y - cy) / fy, 1)` the ray parameter
/// is the depth).
pub fn draw_capsules(
    frame: &mut Frame,
    caps: &[Capsule],
    k: &Intrinsics,
    color: [f32; 3],
    light: &Light,
    lbl: u8,
) {
    let w = frame.width;
    frame
        .rgb
        .par_chunks_mut(3 * w)
        .zip(frame.depth.par_chunks_mut(w))
        .zip(frame.label.par_chunks_mut(w))
        .enumerate()
        .for_each(|(y, ((rgb, depth), labels))| {
            let dy = (y as f32 + 0.5 - k.cy) / k.fy;
            for x in 0..w {
                let d = [(x as f32 + 0.5 - k.cx) / k.fx, dy, 1.0];
                for cap in caps {
                    if let Some((z, n)) = hit_capsule(d, cap)
                        && z < depth[x]
                    {
                        depth[x] = z;
                        labels[x] = lbl;
                        let s = light.shade(n);
                        for q in 0..3 {
                            rgb[3 * x + q] = (color[q] * s).min(1.0);
                        }
                    }
                }
            }
        });
}

/// Adds Gaussian noise of standard deviation `sigma` and clamps to `[0, 1]`.
pub fn add_noise(rgb: &mut [f32], sigma: f32, rng: &mut Rng) {
    if sigma <= 0.0 {
        return;
    }
    for v in rgb.iter_mut() {
        *v = (*v + sigma * rng.normal() as f32).clamp(0.0, 1.0);
    }
}

/// A 3x3 binomial blur (`[1 2 1]^T [1 2 1] / 16`, edges clamped), `passes` times.
pub fn blur(rgb: &mut [f32], width: usize, height: usize, passes: usize) {
    for _ in 0..passes {
        let src = rgb.to_vec();
        let at = |x: isize, y: isize, c: usize| {
            let xx = x.clamp(0, width as isize - 1) as usize;
            let yy = y.clamp(0, height as isize - 1) as usize;
            src[(yy * width + xx) * 3 + c]
        };
        for y in 0..height as isize {
            for x in 0..width as isize {
                for c in 0..3 {
                    let mut acc = 0.0;
                    for (dy, wy) in [(-1, 1.0), (0, 2.0), (1, 1.0)] {
                        for (dx, wx) in [(-1, 1.0), (0, 2.0), (1, 1.0)] {
                            acc += wy * wx * at(x + dx, y + dy, c);
                        }
                    }
                    rgb[(y as usize * width + x as usize) * 3 + c] = acc / 16.0;
                }
            }
        }
    }
}
