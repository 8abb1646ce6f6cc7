//! The camera trajectories of the presets: the `ho3d` object's turn
//! (smooth, or stop-and-go) and the `onepose` orbit.

use gsgtrack_lie::{Action, SE3, SO3};
use gsgtrack_splat::rng::Rng;
use nalgebra::{Matrix3, Vector3};

use super::mesh::Mesh;
use super::{GLTF_UP, Motion, Preset, SynthParams};

/// `cam_from_obj` of a camera at `eye` (object frame) looking at `target`
/// with the object's `up` axis pointing up in the image (OpenCV axes).
fn look_at(eye: Vector3<f64>, target: Vector3<f64>, up: Vector3<f64>) -> SE3<f64> {
    let z = (target - eye).normalize();
    let y = -(up - z * up.dot(&z)).normalize();
    let x = y.cross(&z);
    let obj_from_cam_r = Matrix3::from_columns(&[x, y, z]);
    let r = SO3::from_matrix_unchecked(&obj_from_cam_r.transpose());
    SE3::from_parts(r, -(r.act(&eye)))
}

/// The poses of a sequence, from the seed.
pub(super) fn trajectory(mesh: &Mesh, p: &SynthParams, rng: &mut Rng) -> Vec<SE3<f64>> {
    let c = mesh.center();
    let center = Vector3::new(f64::from(c[0]), f64::from(c[1]), f64::from(c[2]));
    let n = p.frames;
    match p.preset {
        Preset::Ho3d if p.motion == Motion::StopGo => stop_go(center, n, rng),
        Preset::Ho3d => {
            // Rotation: 3 deg/frame on average about an axis that drifts.
            let mut axis = Vector3::new(rng.normal(), rng.normal(), rng.normal()).normalize();
            let mut rot = SO3::exp(&(Vector3::new(rng.normal(), rng.normal(), rng.normal()) * 0.5));
            let phase = rng.uniform() * std::f64::consts::TAU;
            let (jx, jy) = (rng.uniform() * 6.0, rng.uniform() * 6.0);
            (0..n)
                .map(|i| {
                    let t = i as f64;
                    if i > 0 {
                        let drift = Vector3::new(rng.normal(), rng.normal(), rng.normal()) * 0.15;
                        axis = (axis + drift).normalize();
                        let speed = 3.1f64.to_radians() * (1.0 + 0.3 * (0.21 * t + phase).sin());
                        rot = SO3::exp(&(axis * speed)) * rot;
                    }
                    let z = 0.55 + 0.12 * (0.05 * t + phase).sin();
                    let x = 0.03 * (0.13 * t + jx).sin() + 0.002 * rng.normal();
                    let y = 0.02 * (0.11 * t + jy).sin() + 0.002 * rng.normal();
                    // Rotate about the object's centre, placed at (x, y, z).
                    SE3::from_parts(rot, Vector3::new(x, y, z) - rot.act(&center))
                })
                .collect()
        }
        Preset::OnePose => {
            let up = GLTF_UP;
            let mut upv = Vector3::zeros();
            upv[up] = 1.0;
            let radius = 0.45 + 0.15 * rng.uniform();
            let elev = (25.0 + 10.0 * rng.uniform()).to_radians();
            let az0 = rng.uniform() * std::f64::consts::TAU;
            let (a, b) = match up {
                0 => (1, 2),
                1 => (0, 2),
                _ => (0, 1),
            };
            (0..n)
                .map(|i| {
                    let az = az0 + (1.8f64).to_radians() * i as f64 + 0.002 * rng.normal();
                    let mut eye = center;
                    eye[a] += radius * elev.cos() * az.cos();
                    eye[b] += radius * elev.cos() * az.sin();
                    eye[up] += radius * elev.sin() + 0.003 * rng.normal();
                    look_at(eye, center, upv)
                })
                .collect()
        }
    }
}

/// The `stop_go` motion of the `ho3d` preset (see [`Motion::StopGo`]).
fn stop_go(center: Vector3<f64>, n: usize, rng: &mut Rng) -> Vec<SE3<f64>> {
    // The speed per frame (degrees, signed: negative turns back).
    let mut speeds = Vec::with_capacity(n);
    let mut last = 3.0;
    // Segments drawn from shuffled bags of two turns, a stop and a
    // reversal, so every 4 segments hold each kind.
    let mut bag: Vec<u8> = Vec::new();
    while speeds.len() < n {
        if bag.is_empty() {
            bag = vec![0, 0, 1, 2];
            for i in (1..bag.len()).rev() {
                let j = ((rng.uniform() * (i + 1) as f64) as usize).min(i);
                bag.swap(i, j);
            }
        }
        let len = 5 + (rng.uniform() * 10.0) as usize;
        let next = match bag.pop() {
            Some(1) => 0.0,
            Some(2) => -(1.0 + 3.0 * rng.uniform()),
            _ => 1.0 + 5.0 * rng.uniform(),
        };
        for k in 0..len {
            // Eased over the first two frames of a segment.
            let w = ((k + 1) as f64 / 3.0).min(1.0);
            speeds.push(last + (next - last) * w);
        }
        last = next;
    }
    speeds.truncate(n);
    let mut axis = Vector3::new(rng.normal(), rng.normal(), rng.normal()).normalize();
    let mut rot = SO3::exp(&(Vector3::new(rng.normal(), rng.normal(), rng.normal()) * 0.5));
    let phase = rng.uniform() * std::f64::consts::TAU;
    let (jx, jy) = (rng.uniform() * 6.0, rng.uniform() * 6.0);
    // Progress: the sum of the speeds relative to the mean 3.1 deg/frame,
    // so the translation stops and reverses with the rotation.
    let mut tau = 0.0;
    (0..n)
        .map(|i| {
            if i > 0 {
                let s: f64 = speeds[i];
                if s != 0.0 {
                    let drift = Vector3::new(rng.normal(), rng.normal(), rng.normal()) * 0.1;
                    axis = (axis + drift).normalize();
                }
                rot = SO3::exp(&(axis * s.to_radians())) * rot;
                tau += s / 3.1;
            }
            let z = 0.55 + 0.12 * (0.05 * tau + phase).sin();
            let x = 0.03 * (0.13 * tau + jx).sin() + 0.001 * rng.normal();
            let y = 0.02 * (0.11 * tau + jy).sin() + 0.001 * rng.normal();
            SE3::from_parts(rot, Vector3::new(x, y, z) - rot.act(&center))
        })
        .collect()
}
