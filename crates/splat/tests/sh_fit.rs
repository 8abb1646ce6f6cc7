//! View-dependent colour earns its keep: a Lambertian sphere lit by a
//! directional light fixed in the camera frame (the `ho3d` preset's
//! lighting: the shading of a surface point changes as the object turns)
//! is fitted better by SH degree 1 than by degree 0, on views held out of
//! the fit, by more than 1 dB, and better still by degree 2. Geometry is
//! fixed; only the colours (and the SH bands) are optimised, through the
//! real renderer's gradients and Adam.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use gsgtrack_lie::{SE3, SO3};
use gsgtrack_splat::{
    Adam, Camera, CpuRenderer, GaussianModel, Intrinsics, LearningRates, OutputGrads,
    RenderSettings, Renderer,
};
use nalgebra::Vector3;

/// Points and unit normals on a sphere of radius `r` (Fibonacci lattice).
fn sphere(n: usize, r: f32) -> Vec<([f32; 3], [f32; 3])> {
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f32 + 0.5) / n as f32;
            let s = (1.0 - z * z).sqrt();
            let phi = i as f32 * 2.399_963;
            let nrm = [s * phi.cos(), s * phi.sin(), z];
            (nrm.map(|v| v * r), nrm)
        })
        .collect()
}

/// The model's geometry with colours `colors` and SH degree `degree`.
fn model(points: &[([f32; 3], [f32; 3])], colors: &[[f32; 3]], degree: usize) -> GaussianModel {
    let mut m = GaussianModel::new(degree).unwrap();
    for ((p, _), c) in points.iter().zip(colors) {
        m.push(*p, [1.0, 0.0, 0.0, 0.0], [0.011; 3], 0.95, *c);
    }
    m
}

/// A checker-like albedo on the sphere.
fn albedo(n: [f32; 3]) -> [f32; 3] {
    let a = ((4.0 * n[0]).sin() * (3.0 * n[1]).cos() > 0.0) as u8 as f32;
    [0.35 + 0.4 * a, 0.5 - 0.2 * a, 0.3 + 0.3 * n[2].abs()]
}

/// The camera of view `v`: the object turned about a varying axis, 0.4 m
/// in front of the camera.
fn camera(v: usize) -> Camera {
    let t = v as f64;
    let axis = Vector3::new((0.7 * t).sin(), (1.3 * t).cos(), 0.4 * (0.5 * t).sin()).normalize();
    let rot = SO3::exp(&(axis * (0.9 * t)));
    let pose = SE3::from_parts(rot, Vector3::new(0.0, 0.0, 0.4));
    Camera::new(
        Intrinsics {
            fx: 110.0,
            fy: 110.0,
            cx: 24.0,
            cy: 24.0,
        },
        48,
        48,
        pose.cast::<f32>(),
    )
    .unwrap()
}

/// The view's true appearance: albedo times the `ho3d` preset's shading
/// (ambient 0.35 + diffuse 0.75 |n . l|) with `l` fixed in the camera
/// frame, rendered through the same Gaussians.
fn target(points: &[([f32; 3], [f32; 3])], cam: &Camera, r: &mut CpuRenderer) -> Vec<f32> {
    let l = Vector3::new(0.3f32, -0.6, -1.0).normalize();
    let rot = cam.cam_from_world.rotation().matrix();
    let colors: Vec<[f32; 3]> = points
        .iter()
        .map(|(_, n)| {
            let nc = rot * Vector3::new(n[0], n[1], n[2]);
            let s = 0.35 + 0.75 * nc.dot(&l).abs();
            albedo(*n).map(|a| (a * s).min(1.0))
        })
        .collect();
    let m = model(points, &colors, 0);
    r.render(&m, cam, &RenderSettings::default()).unwrap().rgb
}

fn psnr(a: &[f32], b: &[f32]) -> f64 {
    let mse = a
        .iter()
        .zip(b)
        .map(|(x, y)| f64::from(x - y).powi(2))
        .sum::<f64>()
        / a.len() as f64;
    -10.0 * mse.log10()
}

/// Fits the colours of a degree-`degree` model to the training views and
/// returns its mean PSNR on the held-out ones.
fn fit(degree: usize, points: &[([f32; 3], [f32; 3])], train: &[View], test: &[View]) -> f64 {
    let mut r = CpuRenderer::new();
    let mut m = model(points, &vec![[0.5; 3]; points.len()], degree);
    let mut adam = Adam::new(LearningRates {
        means: 0.0,
        rotations: 0.0,
        log_scales: 0.0,
        opacity_logits: 0.0,
        colors: 0.01,
        sh_rest: 0.01,
    });
    for it in 0..300 {
        let (cam, img) = &train[it % train.len()];
        let out = r.render(&m, cam, &RenderSettings::default()).unwrap();
        // L2 on the image.
        let g: Vec<f32> = out
            .rgb
            .iter()
            .zip(img)
            .map(|(a, b)| 2.0 * (a - b))
            .collect();
        let grads = r
            .backward(
                &out.tape,
                &m,
                &OutputGrads {
                    rgb: Some(&g),
                    ..Default::default()
                },
            )
            .unwrap();
        adam.step(&mut m, &grads).unwrap();
    }
    test.iter()
        .map(|(cam, img)| {
            psnr(
                &r.render(&m, cam, &RenderSettings::default()).unwrap().rgb,
                img,
            )
        })
        .sum::<f64>()
        / test.len() as f64
}

/// A camera and its true image.
type View = (Camera, Vec<f32>);

/// Views `cams`, split into the fitted ones and the held-out ones.
fn views(
    points: &[([f32; 3], [f32; 3])],
    cams: impl Iterator<Item = (usize, Camera)>,
    held_out: impl Fn(usize) -> bool,
) -> (Vec<View>, Vec<View>) {
    let mut r = CpuRenderer::new();
    let (mut train, mut test) = (Vec::new(), Vec::new());
    for (i, cam) in cams {
        let img = target(points, &cam, &mut r);
        if held_out(i) {
            test.push((cam, img));
        } else {
            train.push((cam, img));
        }
    }
    (train, test)
}

#[test]
fn sh_degrees_one_and_two_fit_a_camera_fixed_light_better_than_degree_zero() {
    let points = sphere(900, 0.06);
    // Far-apart views (0.9 rad between neighbours), every fourth held out.
    let (train, test) = views(&points, (0..24).map(|v| (v, camera(v))), |i| i % 4 == 3);
    let p: Vec<f64> = (0..4).map(|d| fit(d, &points, &train, &test)).collect();
    eprintln!(
        "far views, held-out PSNR by degree 0-3: {:.2} {:.2} {:.2} {:.2} dB",
        p[0], p[1], p[2], p[3]
    );
    // Measured 21.6, 23.1, 23.4 and 21.4 dB. Degree 1 cannot fit all of it:
    // turning the object about the viewing axis moves the light over the
    // surface without changing the viewing direction, which is all SH sees.
    // Degree 3 has more coefficients than the views constrain, and
    // extrapolates worse than degree 0 to directions between them.
    assert!(
        p[1] > p[0] + 1.0,
        "degree 1 {:.2} dB, degree 0 {:.2} dB",
        p[1],
        p[0]
    );
    assert!(
        p[2] > p[1],
        "degree 2 {:.2} dB, degree 1 {:.2} dB",
        p[2],
        p[1]
    );
}
