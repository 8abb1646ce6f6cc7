//! End-to-end behaviour of the rasterizer with its losses and optimiser:
//! fitting Gaussians to a target image, and recovering a perturbed camera
//! pose with the photometric and silhouette losses.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use gsgtrack_lie::{Action, LieGroup, SE3, SO3};
use gsgtrack_splat::loss::{self, SilhouetteMaps, SsimWindow};
use gsgtrack_splat::rng::Rng;
use gsgtrack_splat::{
    Adam, Camera, CpuRenderer, GaussianModel, Intrinsics, LearningRates, OutputGrads,
    RenderSettings, Renderer, Tape,
};
use nalgebra::{Vector3, Vector6};

fn psnr(a: &[f32], b: &[f32]) -> f64 {
    let mse: f64 = a
        .iter()
        .zip(b)
        .map(|(x, y)| f64::from(x - y).powi(2))
        .sum::<f64>()
        / a.len() as f64;
    -10.0 * mse.log10()
}

fn random_model(n: usize, seed: u64, grey: bool) -> GaussianModel {
    let mut r = Rng::new(seed);
    let mut m = GaussianModel::new(0).unwrap();
    for _ in 0..n {
        let u = |r: &mut Rng| r.uniform() as f32;
        let mean = [
            0.6 * (u(&mut r) - 0.5),
            0.45 * (u(&mut r) - 0.5),
            0.3 * (u(&mut r) - 0.5),
        ];
        let q = [
            u(&mut r) - 0.5,
            u(&mut r) - 0.5,
            u(&mut r) - 0.5,
            u(&mut r) - 0.5,
        ];
        let s = [
            0.02 + 0.04 * u(&mut r),
            0.02 + 0.04 * u(&mut r),
            0.02 + 0.02 * u(&mut r),
        ];
        let (o, c) = if grey {
            (0.3, [0.5, 0.5, 0.5])
        } else {
            (0.4 + 0.5 * u(&mut r), [u(&mut r), u(&mut r), u(&mut r)])
        };
        m.push(mean, q, s, o, c);
    }
    m
}

#[test]
fn fitting_reaches_psnr_30() {
    let cam = Camera::new(
        Intrinsics {
            fx: 70.0,
            fy: 70.0,
            cx: 32.0,
            cy: 24.0,
        },
        64,
        48,
        SE3::from_translation(Vector3::new(0.0, 0.0, 1.0)),
    )
    .unwrap();
    let settings = RenderSettings {
        background: [0.0, 0.0, 0.0],
        eps2d: 0.3,
    };
    let mut r = CpuRenderer::new();
    let target = r
        .render(&random_model(150, 1, false), &cam, &settings)
        .unwrap()
        .rgb;
    let mut model = random_model(600, 2, true);
    let mut adam = Adam::new(LearningRates {
        means: 2e-3,
        ..Default::default()
    });
    let mut best = 0.0;
    for it in 0..600 {
        let out = r.render(&model, &cam, &settings).unwrap();
        let p = psnr(&out.rgb, &target);
        best = f64::max(best, p);
        if p >= 31.0 {
            break;
        }
        let (_, g1) = loss::l1_rgb(&out.rgb, &target, None).unwrap();
        let (_, g2) = loss::ssim_loss(
            &out.rgb,
            &target,
            64,
            48,
            3,
            &SsimWindow::gaussian_splatting(),
        )
        .unwrap();
        let g: Vec<f32> = g1.iter().zip(&g2).map(|(a, b)| 0.8 * a + 0.2 * b).collect();
        let grads = r
            .backward(
                &out.tape,
                &model,
                &OutputGrads {
                    rgb: Some(&g),
                    ..Default::default()
                },
            )
            .unwrap();
        adam.step(&mut model, &grads).unwrap();
        assert!(it < 599 || best >= 30.0);
    }
    assert!(best >= 30.0, "PSNR reached {best:.2} dB");
    eprintln!("fit: PSNR {best:.2} dB");
}

/// A textured blob: Gaussians on an ellipsoid with a colour pattern.
fn object(n: usize) -> GaussianModel {
    let mut r = Rng::new(5);
    let mut m = GaussianModel::new(0).unwrap();
    for _ in 0..n {
        let (x, y, z) = (r.normal(), r.normal(), r.normal());
        let l = (x * x + y * y + z * z).sqrt();
        let p = [
            (0.08 * x / l) as f32,
            (0.05 * y / l) as f32,
            (0.04 * z / l) as f32,
        ];
        let stripe = ((p[0] * 60.0).sin() * (p[1] * 45.0).cos()) * 0.5 + 0.5;
        m.push(
            p,
            [1.0, 0.0, 0.0, 0.0],
            [0.008, 0.008, 0.008],
            0.8,
            [stripe, 1.0 - stripe, 0.3 + 0.4 * (p[2] * 50.0).sin().abs()],
        );
    }
    m
}

#[test]
fn pose_tracking_recovers_a_perturbed_pose() {
    let model = object(3000);
    let truth = SE3::from_parts(
        SO3::exp(&Vector3::new(0.2, -0.3, 0.1)),
        Vector3::new(0.0, 0.0, 0.5),
    );
    let k = Intrinsics {
        fx: 180.0,
        fy: 180.0,
        cx: 48.0,
        cy: 36.0,
    };
    let settings = RenderSettings {
        background: [0.0, 0.0, 0.0],
        eps2d: 0.3,
    };
    let mut r = CpuRenderer::new();
    let cam_t = Camera::new(k, 96, 72, truth.cast()).unwrap();
    let target = r.render(&model, &cam_t, &settings).unwrap();
    let mask: Vec<bool> = target.alpha.iter().map(|a| *a > 0.5).collect();
    let maps = SilhouetteMaps::new(&mask, 96, 72).unwrap();
    // 5 degrees about a slanted axis (about the object centre) and 2 cm.
    let axis = Vector3::new(1.0, 2.0, -1.0).normalize();
    let rot = SO3::exp(&(axis * 5f64.to_radians())) * *truth.rotation();
    let shift = Vector3::new(1.0, -1.0, 1.0).normalize() * 0.02;
    let mut pose = SE3::from_parts(rot, truth.translation() + shift);
    let err0 = (
        pose.rotation_distance(&truth).to_degrees(),
        (pose.translation() - truth.translation()).norm(),
    );
    assert!(
        (err0.0 - 5.0).abs() < 1e-6 && (err0.1 - 0.02).abs() < 1e-9,
        "{err0:?}"
    );
    // Adam on the left-perturbation tangent.
    let (mut m, mut v) = (Vector6::<f64>::zeros(), Vector6::<f64>::zeros());
    let lr = Vector6::new(1e-3, 1e-3, 1e-3, 4e-3, 4e-3, 4e-3);
    for it in 1..=150 {
        let cam = Camera::new(k, 96, 72, pose.cast()).unwrap();
        let out = r.render(&model, &cam, &settings).unwrap();
        let (_, g_rgb) = loss::l1_rgb(&out.rgb, &target.rgb, None).unwrap();
        let (_, g_sil) = loss::silhouette(&out.alpha, &maps).unwrap();
        let g_alpha: Vec<f32> = g_sil.iter().map(|g| 0.05 * g).collect();
        let g = r
            .backward(
                &out.tape,
                &model,
                &OutputGrads {
                    rgb: Some(&g_rgb),
                    alpha: Some(&g_alpha),
                    depth: None,
                },
            )
            .unwrap();
        // Rotate about the object centre c (camera frame) rather than the
        // camera: xi_left = Ad(translation c) xi_c, so the gradient is
        // Ad^T g = (g_rho, g_phi - c x g_rho). This decouples rotation
        // from translation.
        let gl = Vector6::from_column_slice(&g.pose);
        let c = *pose.translation();
        let (g_rho, g_phi) = (
            gl.fixed_rows::<3>(0).into_owned(),
            gl.fixed_rows::<3>(3).into_owned(),
        );
        let gp = g_phi - c.cross(&g_rho);
        let grad = Vector6::new(g_rho.x, g_rho.y, g_rho.z, gp.x, gp.y, gp.z);
        m = m * 0.9 + grad * 0.1;
        v = v * 0.999 + grad.component_mul(&grad) * 0.001;
        let mh = m / (1.0 - 0.9f64.powi(it));
        let vh = v / (1.0 - 0.999f64.powi(it));
        let decay = 0.98f64.powi(it);
        let step = lr.component_mul(&mh.zip_map(&vh, |a, b| a / (b.sqrt() + 1e-12))) * decay;
        let (s_rho, s_phi) = (
            step.fixed_rows::<3>(0).into_owned(),
            step.fixed_rows::<3>(3).into_owned(),
        );
        let rho = s_rho + c.cross(&s_phi);
        let left = Vector6::new(rho.x, rho.y, rho.z, s_phi.x, s_phi.y, s_phi.z);
        pose = SE3::exp(&(-left)) * pose;
        if step.norm() < 1e-6 {
            break;
        }
    }
    let rot = pose.rotation_distance(&truth).to_degrees();
    let trans = (pose.translation() - truth.translation()).norm();
    // Check the reprojection too: the object centre lands where it should.
    let c = pose.act(&Vector3::zeros()) - truth.act(&Vector3::zeros());
    eprintln!(
        "pose: from {:.2} deg / {:.1} mm to {rot:.3} deg / {:.3} mm",
        err0.0,
        err0.1 * 1e3,
        trans * 1e3
    );
    assert!(
        rot < 0.5 && trans < 0.002,
        "recovered to {rot:.3} deg, {:.2} mm (centre off by {:.2} mm)",
        trans * 1e3,
        c.norm() * 1e3
    );
}

#[test]
fn backward_differentiates_only_the_render_its_tape_names() {
    let k = Intrinsics {
        fx: 60.0,
        fy: 60.0,
        cx: 24.0,
        cy: 24.0,
    };
    let near = Camera::new(
        k,
        48,
        48,
        SE3::from_translation(Vector3::new(0.0, 0.0, 1.0)),
    )
    .unwrap();
    let far = Camera::new(
        k,
        48,
        48,
        SE3::from_translation(Vector3::new(0.0, 0.0, 1.5)),
    )
    .unwrap();
    let model = random_model(40, 2, false);
    let s = RenderSettings::default();
    let ones = vec![1.0; 48 * 48];
    let grads = OutputGrads {
        alpha: Some(&ones),
        ..Default::default()
    };
    let mut r = CpuRenderer::new();
    let e = r.backward(&Tape::detached(), &model, &grads).unwrap_err();
    assert!(e.to_string().contains("no render"), "{e}");
    let a = r.render(&model, &near, &s).unwrap();
    let g_near = r.backward(&a.tape, &model, &grads).unwrap();
    let b = r.render(&model, &far, &s).unwrap();
    // The older render's tape is refused, not silently applied to the newer.
    let e = r.backward(&a.tape, &model, &grads).unwrap_err();
    assert!(e.to_string().contains("only the newest render"), "{e}");
    let g_far = r.backward(&b.tape, &model, &grads).unwrap();
    assert_ne!(g_near.opacities, g_far.opacities);
    // Rendering `near` again reproduces its gradients under the new tape.
    let c = r.render(&model, &near, &s).unwrap();
    assert_ne!(c.tape, a.tape);
    assert_eq!(
        r.backward(&c.tape, &model, &grads).unwrap().opacities,
        g_near.opacities
    );
    // Another renderer's tape, a detached one, another model size.
    let mut other = CpuRenderer::new();
    let d = other.render(&model, &near, &s).unwrap();
    let e = r.backward(&d.tape, &model, &grads).unwrap_err();
    assert!(e.to_string().contains("another renderer"), "{e}");
    let e = r.backward(&Tape::detached(), &model, &grads).unwrap_err();
    assert!(e.to_string().contains("belongs to no render"), "{e}");
    let smaller = random_model(39, 2, false);
    let e = r.backward(&c.tape, &smaller, &grads).unwrap_err();
    assert!(
        e.to_string().contains("40 Gaussians, the model has 39"),
        "{e}"
    );
}
