//! Synthetic sequences with ground truth, rendered from textured meshes.
//!
//! * [`Preset::Ho3d`]: HO3D-like in-hand manipulation. 640x480, fx = fy =
//!   614, the object 0.4-0.7 m away turning about a slowly drifting axis
//!   by 3 degrees per frame on average (at least 180 degrees over 60
//!   frames), with translation jitter, and a hand of skin-coloured
//!   capsules that covers 10-40% of the object (its reach is solved per
//!   frame to a smoothly varying target coverage). Masks are of the
//!   visible object only. [`Motion::StopGo`] replaces the steady turn by
//!   stops, reversals and speed changes.
//! * [`Preset::OnePose`]: the object resting on a textured table (glTF's
//!   +Y up), the
//!   camera orbiting it at 1.8 degrees per frame (a 20 fps hand-held
//!   orbit), no occluder.
//!
//! Depth is the object's own (amodal) depth, for the simulated pair prior
//! and for evaluation only. The same mesh, preset, frame count and seed
//! give the same bytes.

pub mod mesh;
mod motion;
pub mod raster;

use std::path::Path;

use gsgtrack_lie::{Action, SE3};
use gsgtrack_splat::Intrinsics;
use gsgtrack_splat::rng::Rng;
use nalgebra::Vector3;

use crate::EvalError;
use crate::io::SequenceWriter;
use crate::io::text::write_atomic;
use mesh::{Mesh, Texture};
use motion::trajectory;
use raster::{Capsule, Frame, Light, add_noise, blur, draw_capsules, draw_mesh, label};

/// glTF's up axis (+Y); the YCB scans rest on `y = 0`.
const GLTF_UP: usize = 1;

/// A sequence preset.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    /// In-hand manipulation with a hand occluder (HO3D-like).
    Ho3d,
    /// Object on a table, camera orbiting (OnePose-like).
    OnePose,
}

impl std::str::FromStr for Preset {
    type Err = EvalError;
    fn from_str(s: &str) -> Result<Self, EvalError> {
        match s {
            "ho3d" => Ok(Preset::Ho3d),
            "onepose" => Ok(Preset::OnePose),
            other => Err(EvalError::Invalid(format!(
                "unknown preset '{other}' (expected ho3d or onepose)"
            ))),
        }
    }
}

/// How the object moves in the `ho3d` preset.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Motion {
    /// A steady turn: 3.1 degrees per frame on average (plus or minus
    /// 30 %, slowly varying) about an axis that drifts, with a smooth
    /// translation.
    #[default]
    Smooth,
    /// Segments of 5 to 14 frames, each a turn at 1 to 6 degrees per frame,
    /// a stop (the object held still) or a reversal (back along the axis
    /// at 1 to 4 degrees per frame; every 4 segments hold two turns, a stop
    /// and a reversal, in random order),
    /// eased over 2 frames at each change: a constant-velocity model is
    /// wrong at every change. The translation follows the motion's
    /// progress, so it too stops and reverses.
    StopGo,
}

impl std::fmt::Display for Motion {
    /// The spelling [`FromStr`](std::str::FromStr) reads.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Motion::Smooth => "smooth",
            Motion::StopGo => "stop_go",
        })
    }
}

impl std::str::FromStr for Motion {
    type Err = EvalError;
    fn from_str(s: &str) -> Result<Self, EvalError> {
        match s {
            "smooth" => Ok(Motion::Smooth),
            "stop_go" => Ok(Motion::StopGo),
            other => Err(EvalError::Invalid(format!(
                "unknown motion '{other}' (expected smooth or stop_go)"
            ))),
        }
    }
}

/// Parameters of a synthetic sequence.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SynthParams {
    /// The preset.
    pub preset: Preset,
    /// Number of frames.
    pub frames: usize,
    /// Seed of every random choice.
    pub seed: u64,
    /// Image width (640).
    pub width: usize,
    /// Image height (480).
    pub height: usize,
    /// Focal length in pixels (614, as HO3D's cameras).
    pub focal: f32,
    /// Standard deviation of the pixel noise (0.01).
    pub noise: f32,
    /// 3x3 blur passes (1).
    pub blur_passes: usize,
    /// The object's motion (`ho3d`; the `onepose` orbit ignores it).
    #[serde(default)]
    pub motion: Motion,
}

impl SynthParams {
    /// The preset's defaults for `frames` frames and `seed`.
    pub fn new(preset: Preset, frames: usize, seed: u64) -> Self {
        Self {
            preset,
            frames,
            seed,
            width: 640,
            height: 480,
            focal: 614.0,
            noise: 0.01,
            blur_passes: 1,
            motion: Motion::Smooth,
        }
    }

    /// The intrinsics (principal point at the image centre).
    pub fn intrinsics(&self) -> Intrinsics {
        Intrinsics {
            fx: self.focal,
            fy: self.focal,
            cx: self.width as f32 / 2.0,
            cy: self.height as f32 / 2.0,
        }
    }
}

/// One rendered frame with its ground truth.
#[derive(Clone, Debug)]
pub struct SynthFrame {
    /// RGB in `[0, 1]`.
    pub rgb: Vec<f32>,
    /// Visible object pixels.
    pub mask: Vec<bool>,
    /// Occluder (hand) pixels, for the presets that have one: written to
    /// `masks_occluder/`, as HO3D ships hand masks.
    pub occluder: Option<Vec<bool>>,
    /// Object depth in metres (amodal; 0 off the object).
    pub depth: Vec<f32>,
    /// `cam_from_obj`.
    pub cam_from_obj: SE3<f64>,
    /// Fraction of the object's pixels hidden by the occluder.
    pub occluded: f64,
}

/// A smooth random background: value noise at three octaves, tinted.
fn background(w: usize, h: usize, rng: &mut Rng) -> Vec<f32> {
    let base = [
        0.3 + 0.4 * rng.uniform() as f32,
        0.3 + 0.4 * rng.uniform() as f32,
        0.3 + 0.4 * rng.uniform() as f32,
    ];
    let octaves: Vec<(usize, Vec<f32>)> = [8usize, 24, 64]
        .iter()
        .map(|&cell| {
            let gw = w / cell + 2;
            let gh = h / cell + 2;
            (
                cell,
                (0..gw * gh * 3)
                    .map(|_| rng.uniform() as f32 - 0.5)
                    .collect(),
            )
        })
        .collect();
    let mut out = vec![0.0; w * h * 3];
    for y in 0..h {
        for x in 0..w {
            for c in 0..3 {
                let mut v = base[c];
                for (amp, (cell, grid)) in [0.08f32, 0.12, 0.2].iter().zip(&octaves) {
                    let gw = w / cell + 2;
                    let (fx, fy) = (x as f32 / *cell as f32, y as f32 / *cell as f32);
                    let (x0, y0) = (fx.floor() as usize, fy.floor() as usize);
                    let (tx, ty) = (fx - x0 as f32, fy - y0 as f32);
                    let (sx, sy) = (tx * tx * (3.0 - 2.0 * tx), ty * ty * (3.0 - 2.0 * ty));
                    let g = |i: usize, j: usize| grid[(j * gw + i) * 3 + c];
                    let a = g(x0, y0) * (1.0 - sx) + g(x0 + 1, y0) * sx;
                    let b = g(x0, y0 + 1) * (1.0 - sx) + g(x0 + 1, y0 + 1) * sx;
                    v += amp * (a * (1.0 - sy) + b * sy);
                }
                out[(y * w + x) * 3 + c] = v.clamp(0.0, 1.0);
            }
        }
    }
    out
}

/// A table top: a large quad at `height` along the object's `up` axis with
/// a procedural wood-like texture.
fn table(center: [f32; 3], up: usize, height: f32, rng: &mut Rng) -> Mesh {
    let (a, b) = match up {
        0 => (1, 2),
        1 => (0, 2),
        _ => (0, 1),
    };
    // A grid of small quads, so that the part behind the camera (whose
    // triangles the rasterizer drops) is small.
    let half = 0.6f32;
    let cells = 24usize;
    let mut positions = Vec::new();
    let mut uvs = Vec::new();
    for j in 0..=cells {
        for i in 0..=cells {
            let (s, t) = (
                i as f32 / cells as f32 * 2.0 - 1.0,
                j as f32 / cells as f32 * 2.0 - 1.0,
            );
            let mut p = center;
            p[up] = height;
            p[a] += s * half;
            p[b] += t * half;
            positions.push(p);
            uvs.push([(s + 1.0) * 2.0, (t + 1.0) * 2.0]);
        }
    }
    let mut triangles = Vec::new();
    for j in 0..cells as u32 {
        for i in 0..cells as u32 {
            let v = j * (cells as u32 + 1) + i;
            let r = cells as u32 + 1;
            triangles.push([v, v + 1, v + r + 1]);
            triangles.push([v, v + r + 1, v + r]);
        }
    }
    let mut n = [0.0; 3];
    n[up] = 1.0;
    let (tw, th) = (256, 256);
    let tint = [
        0.55 + 0.2 * rng.uniform() as f32,
        0.4 + 0.15 * rng.uniform() as f32,
        0.25 + 0.1 * rng.uniform() as f32,
    ];
    let freq = 20.0 + 10.0 * rng.uniform() as f32;
    let mut rgb = Vec::with_capacity(tw * th * 3);
    for y in 0..th {
        for x in 0..tw {
            let u = x as f32 / tw as f32;
            let v = y as f32 / th as f32;
            let grain =
                0.5 + 0.5 * ((u * freq + 3.0 * (v * 7.0).sin()) * std::f32::consts::TAU).sin();
            let check = if ((u * 8.0) as i32 + (v * 8.0) as i32) % 2 == 0 {
                1.0
            } else {
                0.85
            };
            for t in tint {
                rgb.push((t * (0.7 + 0.3 * grain) * check).min(1.0));
            }
        }
    }
    let nv = positions.len();
    Mesh::textured(
        positions,
        vec![n; nv],
        uvs,
        triangles,
        Texture {
            width: tw,
            height: th,
            rgb,
        },
    )
}

/// The hand: a palm and four fingers reaching over the object from
/// direction `angle` (image plane), `reach` in `[0, 1]` from outside the
/// silhouette to across it.
fn hand(center: [f32; 3], radius: f32, angle: f32, reach: f32) -> Vec<Capsule> {
    let (dx, dy) = (angle.cos(), angle.sin());
    let (px, py) = (-dy, dx);
    let z = center[2] - 0.5 * radius;
    let base = 1.5 * radius - reach * 2.2 * radius;
    let mut caps = Vec::new();
    for f in 0..4 {
        let off = (f as f32 - 1.5) * 0.019;
        let len = 0.05 + 0.012 * (1.5 - (f as f32 - 1.5).abs());
        let a = [
            center[0] + dx * base + px * off,
            center[1] + dy * base + py * off,
            z,
        ];
        let b = [a[0] - dx * len, a[1] - dy * len, z - 0.01];
        caps.push(Capsule {
            a: [a[0] + dx * 0.04, a[1] + dy * 0.04, z + 0.005],
            b,
            radius: 0.0085,
        });
    }
    let palm_a = [
        center[0] + dx * (base + 0.07),
        center[1] + dy * (base + 0.07),
        z + 0.01,
    ];
    caps.push(Capsule {
        a: palm_a,
        b: [palm_a[0] + dx * 0.08, palm_a[1] + dy * 0.08, z + 0.02],
        radius: 0.035,
    });
    caps
}

/// Renders a whole sequence.
pub struct Synthesizer<'a> {
    mesh: &'a Mesh,
    params: SynthParams,
    poses: Vec<SE3<f64>>,
    background: Vec<f32>,
    table: Option<Mesh>,
    hand_phase: f32,
    skin: [f32; 3],
    light: Light,
}

impl<'a> Synthesizer<'a> {
    /// Plans the sequence (poses, background, scene) from the seed.
    pub fn new(mesh: &'a Mesh, params: SynthParams) -> Result<Self, EvalError> {
        if params.frames == 0 || params.width < 16 || params.height < 16 || !(params.focal > 0.0) {
            return Err(EvalError::Invalid(format!(
                "synthetic sequence needs frames > 0, an image of at least 16x16 and a positive focal length (got {} frames, {}x{}, f = {})",
                params.frames, params.width, params.height, params.focal
            )));
        }
        if mesh.triangles.is_empty() {
            return Err(EvalError::Invalid("the mesh has no triangles".into()));
        }
        let mut rng = Rng::new(params.seed);
        let poses = trajectory(mesh, &params, &mut rng);
        let background = background(params.width, params.height, &mut rng);
        let table = (params.preset == Preset::OnePose).then(|| {
            let (lo, _) = mesh.bounds();
            table(mesh.center(), GLTF_UP, lo[GLTF_UP], &mut rng)
        });
        let hand_phase = rng.uniform() as f32 * std::f32::consts::TAU;
        let skin = [
            0.8 + 0.1 * rng.uniform() as f32,
            0.58 + 0.1 * rng.uniform() as f32,
            0.46 + 0.1 * rng.uniform() as f32,
        ];
        let light = Light {
            toward_light: normalize([0.3, -0.6, -1.0]),
            ambient: 0.35,
            diffuse: 0.75,
        };
        Ok(Self {
            mesh,
            params,
            poses,
            background,
            table,
            hand_phase,
            skin,
            light,
        })
    }

    /// Ground-truth `cam_from_obj` of every frame.
    pub fn poses(&self) -> &[SE3<f64>] {
        &self.poses
    }

    /// The object's total rotation over the sequence, degrees (the sum of
    /// the frame-to-frame geodesic angles).
    pub fn total_rotation_deg(&self) -> f64 {
        self.poses
            .windows(2)
            .map(|w| w[0].rotation_distance(&w[1]).to_degrees())
            .sum()
    }

    /// Renders frame `i`.
    pub fn frame(&self, i: usize) -> SynthFrame {
        let p = &self.params;
        let k = p.intrinsics();
        let pose = self.poses[i];
        let mut rng = Rng::new(p.seed ^ (0x5851_F42D_4C95_7F2D_u64.wrapping_mul(i as u64 + 1)));
        // The object alone: amodal depth.
        let mut obj = Frame::new(p.width, p.height, self.background.clone());
        draw_mesh(&mut obj, self.mesh, &k, &pose, &self.light, label::OBJECT);
        let object_pixels: Vec<usize> = (0..obj.label.len())
            .filter(|&q| obj.label[q] == label::OBJECT)
            .collect();
        let depth: Vec<f32> = obj
            .depth
            .iter()
            .zip(&obj.label)
            .map(|(&z, &l)| if l == label::OBJECT { z } else { 0.0 })
            .collect();
        let mut scene = obj.clone();
        if let Some(t) = &self.table {
            draw_mesh(&mut scene, t, &k, &pose, &self.light, label::SCENE);
        }
        let mut occluded = 0.0;
        if p.preset == Preset::Ho3d && !object_pixels.is_empty() {
            let c = self.mesh.center();
            let cc = pose.act(&Vector3::new(
                f64::from(c[0]),
                f64::from(c[1]),
                f64::from(c[2]),
            ));
            let center = [cc.x as f32, cc.y as f32, cc.z as f32];
            let radius = 0.5 * self.mesh.diameter();
            let t = i as f32;
            let angle = self.hand_phase + 0.6 * (0.07 * t).sin() + 1.2;
            let target = 0.25 + 0.1 * (0.09 * t + self.hand_phase).sin();
            // Solve the reach for the target coverage by bisection.
            let coverage = |reach: f32| -> (f64, Frame) {
                let mut f = obj.clone();
                draw_capsules(
                    &mut f,
                    &hand(center, radius, angle, reach),
                    &k,
                    self.skin,
                    &self.light,
                    label::OCCLUDER,
                );
                let hidden = object_pixels
                    .iter()
                    .filter(|&&q| f.label[q] == label::OCCLUDER)
                    .count();
                (hidden as f64 / object_pixels.len() as f64, f)
            };
            let (mut lo, mut hi) = (0.0f32, 1.0f32);
            for _ in 0..10 {
                let mid = 0.5 * (lo + hi);
                if coverage(mid).0 < f64::from(target) {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            let (cov, _) = coverage(0.5 * (lo + hi));
            occluded = cov;
            draw_capsules(
                &mut scene,
                &hand(center, radius, angle, 0.5 * (lo + hi)),
                &k,
                self.skin,
                &self.light,
                label::OCCLUDER,
            );
        }
        let mask: Vec<bool> = scene.label.iter().map(|&l| l == label::OBJECT).collect();
        let occluder: Option<Vec<bool>> = (p.preset == Preset::Ho3d)
            .then(|| scene.label.iter().map(|&l| l == label::OCCLUDER).collect());
        let mut rgb = scene.rgb;
        blur(&mut rgb, p.width, p.height, p.blur_passes);
        add_noise(&mut rgb, p.noise, &mut rng);
        SynthFrame {
            rgb,
            mask,
            occluder,
            depth,
            cam_from_obj: pose,
            occluded,
        }
    }

    /// Writes the sequence to `dir` in the BundleSDF layout (with
    /// `masks_occluder/` for the presets with a hand), plus
    /// `model_points.txt` (mesh vertices, metres, object frame) and
    /// `synth.json` (the parameters); `progress` is called after each frame.
    pub fn write(
        &self,
        dir: &Path,
        object_name: &str,
        mut progress: impl FnMut(usize, &SynthFrame),
    ) -> Result<(), EvalError> {
        let p = &self.params;
        let w = SequenceWriter::create(dir, &p.intrinsics(), p.width, p.height)?;
        for i in 0..p.frames {
            let f = self.frame(i);
            w.write(i, &f.rgb, &f.mask, &f.depth, &f.cam_from_obj)?;
            if let Some(o) = &f.occluder {
                w.write_occluder(i, o)?;
            }
            progress(i, &f);
        }
        let mut pts = String::new();
        for v in &self.mesh.positions {
            pts.push_str(&format!("{} {} {}\n", v[0], v[1], v[2]));
        }
        write_atomic(&dir.join("model_points.txt"), &pts)?;
        let meta = serde_json::json!({ "object": object_name, "params": p, "diameter_m": self.mesh.diameter() });
        write_atomic(&dir.join("synth.json"), &format!("{meta:#}\n"))
    }
}

fn normalize(v: [f32; 3]) -> [f32; 3] {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    [v[0] / n, v[1] / n, v[2] / n]
}

/// Reads `model_points.txt` (x y z per line).
pub fn read_model_points(path: &Path) -> Result<Vec<Vector3<f64>>, EvalError> {
    let text = std::fs::read_to_string(path).map_err(|e| EvalError::io(path, e))?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            let v: Vec<f64> = l
                .split_whitespace()
                .filter_map(|s| s.parse().ok())
                .collect();
            if v.len() == 3 && v.iter().all(|x| x.is_finite()) {
                Ok(Vector3::new(v[0], v[1], v[2]))
            } else {
                Err(EvalError::Parse {
                    path: path.display().to_string(),
                    line: i + 1,
                    message: "expected three numbers x y z".into(),
                })
            }
        })
        .collect()
}
