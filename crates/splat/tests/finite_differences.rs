//! Gradients against central differences of the rendered loss: the camera
//! pose (left perturbation), and every parameter group with spherical
//! harmonics of degree 3 (which the oracles do not cover).

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use gsgtrack_lie::{LieGroup, SE3};
use gsgtrack_splat::{
    Camera, CpuRenderer, GaussianModel, Intrinsics, OutputGrads, RenderSettings, Renderer,
};
use nalgebra::Vector6;

/// xorshift, for a fixed scene.
struct Rng(u64);
impl Rng {
    fn f(&mut self) -> f32 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        ((self.0 >> 40) as f32) / (1u64 << 24) as f32
    }
}

/// A scene without discontinuities: a few large, semi-transparent
/// Gaussians whose 1/255-alpha boundary lies outside the 24x18 image and
/// whose stacked transmittance stays far above 1e-4, so that no pixel
/// crosses one of gsplat's thresholds under a small perturbation (finite
/// differences of the real render then equal the gradient of its smooth
/// part, which is what the backward pass computes).
fn scene(n: usize, degree: usize, seed: u64) -> (GaussianModel, Camera) {
    let mut rng = Rng(seed);
    let mut m = GaussianModel::new(degree).unwrap();
    for _ in 0..n {
        let mean = [
            0.2 * (rng.f() - 0.5),
            0.2 * (rng.f() - 0.5),
            0.2 * (rng.f() - 0.5),
        ];
        let q = [rng.f() - 0.5, rng.f() - 0.5, rng.f() - 0.5, rng.f() - 0.5];
        let s = [
            0.35 + 0.15 * rng.f(),
            0.35 + 0.15 * rng.f(),
            0.35 + 0.15 * rng.f(),
        ];
        m.push(mean, q, s, 0.2 + 0.3 * rng.f(), [rng.f(), rng.f(), rng.f()]);
    }
    for v in &mut m.sh_rest {
        *v = 0.3 * (rng.f() - 0.5);
    }
    let pose = SE3::exp(&Vector6::new(0.02, -0.03, 2.2, 0.05, -0.1, 0.08));
    let cam = Camera::new(
        Intrinsics {
            fx: 30.0,
            fy: 31.0,
            cx: 12.3,
            cy: 9.2,
        },
        24,
        18,
        pose,
    )
    .unwrap();
    (m, cam)
}

/// The median of central differences at three small steps. The rendered
/// image has jumps where a pixel's alpha crosses gsplat's 1/255 threshold
/// (part of the rules the oracles fix), so a single difference can straddle
/// one; the median of three steps does not.
fn median_fd(mut f: impl FnMut(f64) -> f64, steps: [f64; 3]) -> f64 {
    let mut d: Vec<f64> = steps.iter().map(|&h| (f(h) - f(-h)) / (2.0 * h)).collect();
    d.sort_by(f64::total_cmp);
    d[1]
}

/// Smooth linear loss weights.
fn weights(n: usize, k: usize) -> Vec<f32> {
    (0..n * k)
        .map(|i| ((i as f32) * 0.37).sin() * 0.5)
        .collect()
}

fn loss(
    r: &mut CpuRenderer,
    m: &GaussianModel,
    c: &Camera,
    s: &RenderSettings,
    w: &(Vec<f32>, Vec<f32>, Vec<f32>),
) -> f64 {
    let o = r.render(m, c, s).unwrap();
    let dot = |a: &[f32], b: &[f32]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| f64::from(*x) * f64::from(*y))
            .sum::<f64>()
    };
    dot(&o.rgb, &w.0) + dot(&o.alpha, &w.1) + dot(&o.depth, &w.2)
}

#[test]
fn pose_gradient_matches_finite_differences() {
    let (m, cam) = scene(8, 0, 7);
    let s = RenderSettings {
        background: [0.2, 0.1, 0.4],
        eps2d: 0.3,
    };
    let np = cam.pixels();
    let w = (
        weights(np, 3),
        weights(np, 1),
        weights(np, 1).iter().map(|v| v * 0.3).collect::<Vec<f32>>(),
    );
    let mut r = CpuRenderer::new();
    let out = r.render(&m, &cam, &s).unwrap();
    let g = r
        .backward(
            &out.tape,
            &m,
            &OutputGrads {
                rgb: Some(&w.0),
                alpha: Some(&w.1),
                depth: Some(&w.2),
            },
        )
        .unwrap();
    for k in 0..6 {
        let fd = median_fd(
            |h| {
                let mut d = Vector6::<f32>::zeros();
                d[k] = h as f32;
                let c = Camera {
                    cam_from_world: SE3::exp(&d) * cam.cam_from_world,
                    ..cam
                };
                loss(&mut r, &m, &c, &s, &w)
            },
            [1e-3, 2e-3, 4e-3],
        );
        assert!(
            (fd - g.pose[k]).abs() < 0.01 * g.pose[k].abs().max(1.0),
            "pose {k}: fd {fd} vs {}",
            g.pose[k]
        );
    }
}

#[test]
fn parameter_gradients_with_sh_match_finite_differences() {
    let (m, cam) = scene(6, 3, 11);
    let s = RenderSettings {
        background: [0.0, 0.0, 0.0],
        eps2d: 0.3,
    };
    let np = cam.pixels();
    let w = (weights(np, 3), weights(np, 1), weights(np, 1));
    let mut r = CpuRenderer::new();
    let out = r.render(&m, &cam, &s).unwrap();
    let g = r
        .backward(
            &out.tape,
            &m,
            &OutputGrads {
                rgb: Some(&w.0),
                alpha: Some(&w.1),
                depth: Some(&w.2),
            },
        )
        .unwrap();
    let mut checked = 0;
    for i in 0..m.len() {
        // (analytic, perturbation) pairs for a few parameters of Gaussian i.
        type Edit = Box<dyn Fn(&mut GaussianModel, f32)>;
        let k = m.sh_rest_len();
        let cases: Vec<(f32, Edit)> = vec![
            (
                g.means[i][0],
                Box::new(move |m: &mut GaussianModel, d| m.means[i][0] += d),
            ),
            (
                g.means[i][2],
                Box::new(move |m: &mut GaussianModel, d| m.means[i][2] += d),
            ),
            (
                g.rotations[i][1],
                Box::new(move |m: &mut GaussianModel, d| m.rotations[i][1] += d),
            ),
            (
                g.log_scale(&m, i)[2],
                Box::new(move |m: &mut GaussianModel, d| m.log_scales[i][2] += d),
            ),
            (
                g.opacity_logit(&m, i),
                Box::new(move |m: &mut GaussianModel, d| m.opacity_logits[i] += d),
            ),
            (
                g.colors[i][1],
                Box::new(move |m: &mut GaussianModel, d| m.colors[i][1] += d),
            ),
            (
                g.sh_rest[i * k + 4],
                Box::new(move |m: &mut GaussianModel, d| m.sh_rest[i * k + 4] += d),
            ),
            (
                g.sh_rest[i * k + 40],
                Box::new(move |m: &mut GaussianModel, d| m.sh_rest[i * k + 40] += d),
            ),
        ];
        for (c, (analytic, edit)) in cases.iter().enumerate() {
            let fd = median_fd(
                |h| {
                    let mut mp = m.clone();
                    edit(&mut mp, h as f32);
                    loss(&mut r, &mp, &cam, &s, &w)
                },
                [1e-3, 2e-3, 4e-3],
            );
            let a = f64::from(*analytic);
            assert!(
                (fd - a).abs() < 0.02 * a.abs().max(0.05),
                "Gaussian {i} parameter {c}: fd {fd} vs analytic {a}"
            );
            checked += 1;
        }
    }
    assert_eq!(checked, 6 * 8);
}
