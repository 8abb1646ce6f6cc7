//! PLY round trips and errors, Adam, and density control.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use gsgtrack_splat::density::{
    DensityParams, DensityStats, densify_and_prune, densify_and_prune_tagged, reset_opacity,
};
use gsgtrack_splat::rng::Rng;
use gsgtrack_splat::{Adam, GaussianModel, Gradients, LearningRates, RenderOutput, ply};
use proptest::prelude::*;

fn model(n: usize, degree: usize, seed: u64) -> GaussianModel {
    let mut r = Rng::new(seed);
    let mut m = GaussianModel::new(degree).unwrap();
    for _ in 0..n {
        let f = |r: &mut Rng| r.uniform() as f32;
        m.push(
            [f(&mut r) - 0.5, f(&mut r) - 0.5, f(&mut r)],
            [f(&mut r) + 0.1, f(&mut r), f(&mut r), f(&mut r)],
            [0.01 + 0.1 * f(&mut r), 0.02, 0.03],
            0.1 + 0.8 * f(&mut r),
            [f(&mut r), f(&mut r), f(&mut r)],
        );
    }
    for v in &mut m.sh_rest {
        *v = r.normal() as f32 * 0.1;
    }
    m
}

#[test]
fn ply_round_trips_exactly() {
    for degree in [0, 1, 2, 3] {
        let m = model(37, degree, degree as u64);
        let bytes = ply::to_bytes(&m);
        let text = String::from_utf8_lossy(&bytes[..600]).to_string();
        assert!(
            text.contains("format binary_little_endian 1.0")
                && text.contains("property float f_dc_0")
        );
        let back = ply::from_bytes(&bytes, "mem").unwrap();
        assert_eq!(back.sh_degree, degree);
        assert_eq!(back.means, m.means);
        assert_eq!(back.rotations, m.rotations);
        assert_eq!(back.log_scales, m.log_scales);
        assert_eq!(back.opacity_logits, m.opacity_logits);
        assert_eq!(back.sh_rest, m.sh_rest);
        for (a, b) in back.colors.iter().zip(&m.colors) {
            for c in 0..3 {
                assert!((a[c] - b[c]).abs() < 1e-6);
            }
        }
    }
    // Through a file, atomically.
    let dir = std::env::temp_dir().join(format!("gsg-ply-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("m.ply");
    let m = model(5, 3, 9);
    ply::write(&m, &path).unwrap();
    assert!(!path.with_extension("ply.tmp").exists());
    assert_eq!(ply::read(&path).unwrap().means, m.means);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn ascii_and_double_plys_are_read() {
    let header = "ply\nformat ascii 1.0\nelement vertex 1\nproperty double x\nproperty double y\nproperty double z\n\
        property float f_dc_0\nproperty float f_dc_1\nproperty float f_dc_2\nproperty float opacity\n\
        property float scale_0\nproperty float scale_1\nproperty float scale_2\nproperty float rot_0\nproperty float rot_1\n\
        property float rot_2\nproperty float rot_3\nproperty uchar red\nend_header\n";
    let text = format!("{header}1 2 3 0 0 0 0.5 -1 -2 -3 1 0 0 0 255\n");
    let m = ply::from_bytes(text.as_bytes(), "a.ply").unwrap();
    assert_eq!(m.means, vec![[1.0, 2.0, 3.0]]);
    assert!((m.colors[0][0] - 0.5).abs() < 1e-7 && (m.opacity(0) - 0.622_459_3).abs() < 1e-6);
}

#[test]
fn malformed_plys_are_errors() {
    let good = ply::to_bytes(&model(3, 0, 1));
    let cut = &good[..good.len() - 5];
    let e = ply::from_bytes(cut, "cut.ply").unwrap_err().to_string();
    assert!(e.starts_with("cut.ply") && e.contains("truncated"), "{e}");
    let e = ply::from_bytes(b"hello", "x.ply").unwrap_err().to_string();
    assert!(e.contains("end_header"), "{e}");
    let no_rot = String::from_utf8_lossy(&good).replace("property float rot_3\n", "");
    let e = ply::from_bytes(no_rot.as_bytes(), "r.ply")
        .unwrap_err()
        .to_string();
    assert!(e.contains("missing property 'rot_3'"), "{e}");
    let huge = "ply\nformat binary_little_endian 1.0\nelement vertex 99999999999999999\nproperty float x\nend_header\n";
    assert!(ply::from_bytes(huge.as_bytes(), "h.ply").is_err());
    let nan = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nproperty float f_dc_0\nproperty float f_dc_1\nproperty float f_dc_2\nproperty float opacity\nproperty float scale_0\nproperty float scale_1\nproperty float scale_2\nproperty float rot_0\nproperty float rot_1\nproperty float rot_2\nproperty float rot_3\nend_header\nnan 0 0 0 0 0 0 0 0 0 1 0 0 0\n";
    let e = ply::from_bytes(nan.as_bytes(), "n.ply")
        .unwrap_err()
        .to_string();
    assert!(e.contains("NaN"), "{e}");
}

proptest! {
    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..600), cut in 0usize..2000) {
        let _ = ply::from_bytes(&bytes, "fuzz");
        let good = ply::to_bytes(&model(4, 1, 3));
        let mut g = good.clone();
        let i = cut % g.len();
        g[i] ^= bytes.first().copied().unwrap_or(1);
        let _ = ply::from_bytes(&g, "fuzz");
        let _ = ply::from_bytes(&good[..cut.min(good.len())], "fuzz");
    }
}

fn zero_grads(n: usize, k: usize) -> Gradients {
    Gradients {
        means: vec![[0.0; 3]; n],
        rotations: vec![[0.0; 4]; n],
        scales: vec![[0.0; 3]; n],
        opacities: vec![0.0; n],
        colors: vec![[0.0; 3]; n],
        sh_rest: vec![0.0; n * k],
        pose: [0.0; 6],
        mean2d_norm: vec![0.0; n],
    }
}

#[test]
fn adam_matches_the_textbook_update() {
    let mut m = model(2, 0, 4);
    let x0 = m.means[0][0];
    let mut adam = Adam::new(LearningRates {
        means: 0.1,
        ..Default::default()
    });
    let mut g = zero_grads(2, 0);
    g.means[0][0] = 2.0;
    adam.step(&mut m, &g).unwrap();
    // First step: m_hat / sqrt(v_hat) = g / |g| = 1.
    assert!((m.means[0][0] - (x0 - 0.1)).abs() < 1e-6);
    g.means[0][0] = -1.0;
    adam.step(&mut m, &g).unwrap();
    let (b1, b2) = (0.9f64, 0.999f64);
    let mm = (1.0 - b1) * 2.0 * b1 - (1.0 - b1);
    let vv = (1.0 - b2) * 4.0 * b2 + (1.0 - b2) * 1.0;
    let step = 0.1 * (mm / (1.0 - b1 * b1)) / (vv / (1.0 - b2 * b2)).sqrt();
    assert!((f64::from(m.means[0][0]) - (f64::from(x0) - 0.1 - step)).abs() < 1e-6);
    assert!(adam.step(&mut m, &zero_grads(3, 0)).is_err());
}

#[test]
fn density_control_clones_splits_and_prunes() {
    let mut m = GaussianModel::new(0).unwrap();
    let q = [1.0, 0.0, 0.0, 0.0];
    m.push(
        [0.0, 0.0, 1.0],
        q,
        [0.001, 0.001, 0.001],
        0.5,
        [1.0, 0.0, 0.0],
    ); // small, high grad: clone
    m.push([0.5, 0.0, 1.0], q, [0.05, 0.05, 0.05], 0.5, [0.0, 1.0, 0.0]); // large, high grad: split
    m.push(
        [0.0, 0.5, 1.0],
        q,
        [0.002, 0.002, 0.002],
        0.001,
        [0.0, 0.0, 1.0],
    ); // transparent: prune
    m.push(
        [0.2, 0.2, 1.0],
        q,
        [0.002, 0.002, 0.002],
        0.8,
        [1.0, 1.0, 1.0],
    ); // low grad: keep
    let mut adam = Adam::new(LearningRates::default());
    let mut g = zero_grads(4, 0);
    adam.step(&mut m, &g).unwrap();
    g.mean2d_norm = vec![1e-3, 1e-3, 1e-5, 1e-5];
    let render = RenderOutput {
        radii: vec![3.0; 4],
        ..Default::default()
    };
    let mut stats = DensityStats::default();
    stats.update(&g, &render);
    let mut rng = Rng::new(1);
    let rep = densify_and_prune(
        &mut m,
        &mut adam,
        &mut stats,
        &DensityParams::default(),
        1.0,
        &mut rng,
    );
    assert_eq!((rep.cloned, rep.split, rep.pruned), (1, 1, 1));
    // 4 + 1 clone + 2 children - 1 parent - 1 transparent.
    assert_eq!(m.len(), 5);
    let children: Vec<_> = (0..m.len())
        .filter(|&i| m.colors[i] == [0.0, 1.0, 0.0])
        .collect();
    assert_eq!(children.len(), 2);
    for &c in &children {
        assert!((m.scale(c)[0] - 0.05 / 1.6).abs() < 1e-6);
    }
    assert_eq!(
        (0..m.len())
            .filter(|&i| m.colors[i] == [1.0, 0.0, 0.0])
            .count(),
        2
    );
    // Adam still steps on the edited model.
    adam.step(&mut m, &zero_grads(5, 0)).unwrap();
    reset_opacity(&mut m, &mut adam, 0.01);
    assert!((0..m.len()).all(|i| m.opacity(i) <= 0.0100001));
}

#[test]
fn density_cap_densifies_the_largest_gradients_first() {
    let q = [1.0, 0.0, 0.0, 0.0];
    let mut m = GaussianModel::new(0).unwrap();
    // Five small Gaussians, all above the threshold, gradients rising.
    for i in 0..5 {
        m.push(
            [0.1 * i as f32, 0.0, 1.0],
            q,
            [0.001; 3],
            0.5,
            [0.1 * i as f32, 0.0, 0.0],
        );
    }
    let mut adam = Adam::new(LearningRates::default());
    let mut g = zero_grads(5, 0);
    adam.step(&mut m, &g).unwrap();
    g.mean2d_norm = vec![1e-3, 2e-3, 3e-3, 4e-3, 5e-3];
    // A render in which every Gaussian is seen, 3 px wide.
    let seen = |n: usize| RenderOutput {
        radii: vec![3.0; n],
        ..Default::default()
    };
    let mut stats = DensityStats::default();
    stats.update(&g, &seen(5));
    let params = DensityParams {
        max_gaussians: Some(7),
        ..DensityParams::default()
    };
    let mut tags = vec![10, 11, 12, 13, 14];
    let rep = densify_and_prune_tagged(
        &mut m,
        &mut adam,
        &mut stats,
        &params,
        1.0,
        &mut Rng::new(1),
        &mut tags,
    );
    // Room for two clones: the two largest gradients (tags 14, 13).
    assert_eq!((rep.cloned, rep.split, rep.pruned), (2, 0, 0));
    assert_eq!(m.len(), 7);
    assert_eq!(tags, vec![10, 11, 12, 13, 14, 14, 13]);
    // At the cap nothing more is added; without one everything is.
    stats.update(&zero_grads(7, 0), &seen(7));
    let rep = densify_and_prune(
        &mut m,
        &mut adam,
        &mut stats,
        &params,
        1.0,
        &mut Rng::new(1),
    );
    assert_eq!(rep.cloned, 0);
    let mut g = zero_grads(7, 0);
    g.mean2d_norm = vec![1e-3; 7];
    stats.update(&g, &seen(7));
    let rep = densify_and_prune(
        &mut m,
        &mut adam,
        &mut stats,
        &DensityParams::default(),
        1.0,
        &mut Rng::new(1),
    );
    assert_eq!((rep.cloned, m.len()), (7, 14));
    // With `densify` off the same gradients clone nothing; the prunes
    // still run (one Gaussian made transparent goes).
    m.opacity_logits[0] = -10.0;
    stats.update(&g, &seen(7));
    let rep = densify_and_prune(
        &mut m,
        &mut adam,
        &mut stats,
        &DensityParams {
            densify: false,
            ..DensityParams::default()
        },
        1.0,
        &mut Rng::new(1),
    );
    assert_eq!((rep.cloned, rep.split, rep.pruned, m.len()), (0, 0, 1, 13));
}

#[test]
fn the_camera_extent_is_the_mean_camera_object_distance() {
    use gsgtrack_splat::density::camera_extent;
    assert_eq!(camera_extent(&[]), 0.0);
    let e = camera_extent(&[[0.0, 0.0, 0.5], [0.3, 0.0, 0.4], [0.0, -0.6, 0.8]]);
    assert!((e - 2.0 / 3.0).abs() < 1e-6, "{e}");
}

#[test]
fn raising_the_sh_degree_keeps_the_colours_and_the_optimiser_in_step() {
    use gsgtrack_lie::{LieGroup, SE3};
    use gsgtrack_splat::{Camera, CpuRenderer, Intrinsics, OutputGrads, RenderSettings, Renderer};
    let mut m = model(40, 1, 5);
    let cam = Camera::new(
        Intrinsics {
            fx: 40.0,
            fy: 40.0,
            cx: 16.0,
            cy: 16.0,
        },
        32,
        32,
        SE3::exp(&nalgebra::Vector6::new(0.0, 0.0, 1.5, 0.1, 0.2, 0.0)),
    )
    .unwrap();
    let mut r = CpuRenderer::new();
    let mut adam = Adam::new(LearningRates::default());
    let step = |m: &mut GaussianModel, r: &mut CpuRenderer, adam: &mut Adam| {
        let out = r.render(m, &cam, &RenderSettings::default()).unwrap();
        let g: Vec<f32> = out.rgb.iter().map(|v| v - 0.3).collect();
        let grads = r
            .backward(
                &out.tape,
                m,
                &OutputGrads {
                    rgb: Some(&g),
                    ..Default::default()
                },
            )
            .unwrap();
        adam.step(m, &grads).unwrap();
    };
    step(&mut m, &mut r, &mut adam);
    let before = r.render(&m, &cam, &RenderSettings::default()).unwrap().rgb;
    let old = m.clone();
    let (k1, n) = (m.sh_rest_len(), m.len());
    m.set_sh_degree(3).unwrap();
    adam.relayout_sh(n, k1, m.sh_rest_len());
    m.validate().unwrap();
    let k3 = m.sh_rest_len();
    assert_eq!((k1, k3), (9, 45));
    for i in 0..n {
        assert_eq!(
            &m.sh_rest[i * k3..i * k3 + k1],
            &old.sh_rest[i * k1..(i + 1) * k1]
        );
        assert!(
            m.sh_rest[i * k3 + k1..(i + 1) * k3]
                .iter()
                .all(|&v| v == 0.0)
        );
    }
    let after = r.render(&m, &cam, &RenderSettings::default()).unwrap().rgb;
    assert_eq!(
        before, after,
        "new bands start at zero: the render is unchanged"
    );
    // The optimiser steps the re-laid model (the new bands move too).
    step(&mut m, &mut r, &mut adam);
    assert!(m.sh_rest[k1..k3].iter().any(|&v| v != 0.0));
    // Lowering drops the highest bands; above 3 is refused.
    m.set_sh_degree(1).unwrap();
    assert_eq!(m.sh_rest.len(), n * 9);
    assert!(
        m.set_sh_degree(4)
            .unwrap_err()
            .to_string()
            .contains("above 3")
    );
}
