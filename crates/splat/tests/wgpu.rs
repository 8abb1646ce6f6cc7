//! The wgpu backend: against the same gsplat oracles as the CPU backend
//! (`tests/fixtures/splat/`, through the helper of the top-level `oracles`
//! suite, `tests/oracles/splat_common.rs`; images 1e-4 absolute, gradients
//! 1e-3 relative L2, pose included), and against the CPU backend on a
//! 10k-Gaussian scene at 320x240, every output and every gradient.
//!
//! They need an adapter: on a machine without a GPU, Mesa's lavapipe
//! (`apt-get install -y mesa-vulkan-drivers libvulkan1`). Without one they
//! say they are skipped, except under `CI=true`, where they fail.

#![cfg(feature = "wgpu")]
#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

// The oracle scenes and their check, shared with the top-level suite.
#[path = "../../../tests/oracles/splat_common.rs"]
mod common;

use gsgtrack_lie::testing::extra_oracle_files;
use gsgtrack_lie::{LieGroup, SE3};
use gsgtrack_splat::rng::Rng;
use gsgtrack_splat::{
    Camera, CpuRenderer, GaussianModel, Intrinsics, OutputGrads, RenderSettings, Renderer,
    Schedule, Tape, WgpuRenderer,
};
use nalgebra::Vector6;

/// The GPU renderer, or `None` (with a message) when there is no adapter;
/// under `CI=true` a missing adapter is a failure.
fn gpu() -> Option<WgpuRenderer> {
    match WgpuRenderer::new() {
        Ok(r) => {
            eprintln!("adapter: {}", r.adapter());
            Some(r)
        }
        Err(e) if std::env::var("CI").is_ok_and(|v| v == "true") => {
            panic!("CI=true but the wgpu tests cannot run: {e}")
        }
        Err(e) => {
            eprintln!("skipped: {e}");
            None
        }
    }
}

#[test]
fn fixtures_match_gsplat() {
    let Some(mut r) = gpu() else { return };
    let mut failures = Vec::new();
    for acc in [Schedule::Rows, Schedule::Tiles] {
        r.set_schedule(acc);
        for (name, text) in common::FIXTURES {
            match common::check_oracle(&mut r, text, name) {
                Ok(rep) => eprintln!("{acc:?} {name}: {rep}"),
                Err(e) => failures.push(format!("{acc:?}: {e}")),
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn oracle_dir_cases_match_gsplat() {
    let files = extra_oracle_files("splat").unwrap_or_else(|e| panic!("{e}"));
    if files.is_empty() {
        return;
    }
    let Some(mut r) = gpu() else { return };
    for f in files {
        let text = std::fs::read_to_string(&f).unwrap();
        let rep = common::check_oracle(&mut r, &text, &f.display().to_string())
            .unwrap_or_else(|e| panic!("{e}"));
        eprintln!("{}: {rep}", f.display());
    }
}

/// `n` random Gaussians in a 0.3 m box half a metre in front of the
/// camera, with SH bands of `degree`.
fn scene(n: usize, degree: usize, seed: u64) -> (GaussianModel, Camera) {
    let mut r = Rng::new(seed);
    let mut m = GaussianModel::new(degree).unwrap();
    let mut u = || r.uniform() as f32;
    for _ in 0..n {
        let mean = [0.3 * (u() - 0.5), 0.25 * (u() - 0.5), 0.2 * (u() - 0.5)];
        let q = [u() - 0.5, u() - 0.5, u() - 0.5, u() - 0.5];
        let s = [0.002 + 0.01 * u(), 0.002 + 0.01 * u(), 0.002 + 0.005 * u()];
        m.push(mean, q, s, 0.1 + 0.85 * u(), [u(), u(), u()]);
    }
    for v in &mut m.sh_rest {
        *v = 0.2 * (u() - 0.5);
    }
    let pose = SE3::<f32>::exp(&Vector6::new(0.01, -0.02, 0.5, 0.3, 0.2, 0.1));
    let cam = Camera::new(
        Intrinsics {
            fx: 300.0,
            fy: 310.0,
            cx: 161.3,
            cy: 118.9,
        },
        320,
        240,
        pose,
    )
    .unwrap();
    (m, cam)
}

/// Pixels where two images differ by more than `tol`, and the largest
/// difference.
fn image_diff(a: &[f32], b: &[f32], tol: f32) -> (usize, f32) {
    assert_eq!(a.len(), b.len());
    let mut over = 0;
    let mut worst = 0f32;
    for (x, y) in a.iter().zip(b) {
        let d = (x - y).abs();
        over += usize::from(d > tol);
        worst = worst.max(d);
    }
    (over, worst)
}

fn rel_l2(a: &[f32], b: &[f32]) -> f64 {
    let b64: Vec<f64> = b.iter().map(|v| f64::from(*v)).collect();
    common::rel_l2(a, &b64)
}

#[test]
fn matches_the_cpu_backend_on_10k_gaussians() {
    let Some(mut gpu) = gpu() else { return };
    let mut cpu = CpuRenderer::new();
    let settings = RenderSettings {
        background: [0.1, 0.2, 0.3],
        eps2d: 0.3,
    };
    // Both schedules, whatever the adapter's default.
    for (degree, acc) in [
        (0, Schedule::Rows),
        (0, Schedule::Tiles),
        (2, Schedule::Rows),
        (2, Schedule::Tiles),
    ] {
        gpu.set_schedule(acc);
        eprintln!("{acc:?}:");
        let (model, cam) = scene(10_000, degree, 7 + degree as u64);
        let c = cpu.render(&model, &cam, &settings).unwrap();
        let g = gpu.render(&model, &cam, &settings).unwrap();
        assert!(c.visible > 9_000, "{} visible", c.visible);
        assert_eq!(g.visible, c.visible, "visible Gaussians");
        assert_eq!(g.radii, c.radii, "radii");
        // Float rounding may differ (the GPU compiler may fuse
        // multiply-adds), which can move a rare pixel across the 1/255
        // alpha or 1e-4 transmittance threshold: at most 0.05% of the
        // values may differ by more than 1e-4.
        let np = cam.pixels();
        for (name, a, b) in [
            ("rgb", &g.rgb, &c.rgb),
            ("alpha", &g.alpha, &c.alpha),
            ("depth", &g.depth, &c.depth),
        ] {
            let (over, worst) = image_diff(a, b, 1e-4);
            eprintln!("degree {degree} {name}: {over} values over 1e-4, max |d| {worst:.2e}");
            assert!(
                over * 2000 <= a.len(),
                "{name}: {over} of {} values differ by more than 1e-4 (max {worst})",
                a.len()
            );
        }
        let mut r = Rng::new(3);
        let mut noise = |len: usize| -> Vec<f32> {
            (0..len)
                .map(|_| (r.uniform() as f32 - 0.5) / np as f32)
                .collect()
        };
        let (vr, va, vd) = (noise(3 * np), noise(np), noise(np));
        let grads = OutputGrads {
            rgb: Some(&vr),
            alpha: Some(&va),
            depth: Some(&vd),
        };
        let gc = cpu.backward(&c.tape, &model, &grads).unwrap();
        let gg = gpu.backward(&g.tape, &model, &grads).unwrap();
        let flat3 = |v: &[[f32; 3]]| v.iter().flatten().copied().collect::<Vec<_>>();
        let flat4 = |v: &[[f32; 4]]| v.iter().flatten().copied().collect::<Vec<_>>();
        let pose = |p: [f64; 6]| p.map(|v| v as f32).to_vec();
        let mut groups = vec![
            ("means", flat3(&gg.means), flat3(&gc.means)),
            ("rotations", flat4(&gg.rotations), flat4(&gc.rotations)),
            ("scales", flat3(&gg.scales), flat3(&gc.scales)),
            ("opacities", gg.opacities.clone(), gc.opacities.clone()),
            ("colors", flat3(&gg.colors), flat3(&gc.colors)),
            (
                "mean2d_norm",
                gg.mean2d_norm.clone(),
                gc.mean2d_norm.clone(),
            ),
            ("pose", pose(gg.pose), pose(gc.pose)),
        ];
        if degree > 0 {
            groups.push(("sh_rest", gg.sh_rest.clone(), gc.sh_rest.clone()));
        }
        for (name, a, b) in groups {
            assert_eq!(a.len(), b.len(), "{name}");
            let e = rel_l2(&a, &b);
            eprintln!("degree {degree} {name}: relative L2 {e:.2e}");
            assert!(e < 1e-3, "{name}: relative L2 error {e:.3e} >= 1e-3");
        }
    }
}

#[test]
fn repeated_and_resized_renders_reuse_buffers_correctly() {
    let Some(mut gpu) = gpu() else { return };
    let mut cpu = CpuRenderer::new();
    let settings = RenderSettings::default();
    // Large, then small, then large again: stale data in grown buffers
    // must not leak into a smaller render.
    for (n, schedule) in [
        (3000, Schedule::Rows),
        (50, Schedule::Tiles),
        (0, Schedule::Rows),
        (3000, Schedule::Tiles),
        (50, Schedule::Rows),
    ] {
        gpu.set_schedule(schedule);
        let (model, cam) = scene(n, 1, 11);
        let c = cpu.render(&model, &cam, &settings).unwrap();
        let g = gpu.render(&model, &cam, &settings).unwrap();
        assert_eq!(g.visible, c.visible, "{n} Gaussians");
        let (over, worst) = image_diff(&g.rgb, &c.rgb, 1e-4);
        assert!(
            over * 2000 <= g.rgb.len(),
            "{n}: {over} values, max {worst}"
        );
        let ones = vec![1.0; cam.pixels()];
        let grads = OutputGrads {
            alpha: Some(&ones),
            ..Default::default()
        };
        let gc = cpu.backward(&c.tape, &model, &grads).unwrap();
        let gg = gpu.backward(&g.tape, &model, &grads).unwrap();
        assert_eq!(gg.opacities.len(), n);
        if n > 0 {
            let e = rel_l2(&gg.opacities, &gc.opacities);
            assert!(e < 1e-3, "{n}: opacity gradients {e:.3e}");
        }
    }
}

#[test]
fn backward_without_a_matching_render_is_refused() {
    let Some(mut gpu) = gpu() else { return };
    let (model, cam) = scene(10, 0, 1);
    let settings = RenderSettings::default();
    let e = gpu
        .backward(&Tape::detached(), &model, &OutputGrads::default())
        .unwrap_err();
    assert!(e.to_string().contains("no render"), "{e}");
    let first = gpu.render(&model, &cam, &settings).unwrap();
    let short = vec![0.0; 5];
    let e = gpu
        .backward(
            &first.tape,
            &model,
            &OutputGrads {
                rgb: Some(&short),
                ..Default::default()
            },
        )
        .unwrap_err();
    assert!(e.to_string().contains("rgb gradient has 5 values"), "{e}");
    // Only the newest render: an older tape, or another renderer's, is
    // refused by name.
    let second = gpu.render(&model, &cam, &settings).unwrap();
    let e = gpu
        .backward(&first.tape, &model, &OutputGrads::default())
        .unwrap_err();
    assert!(e.to_string().contains("only the newest render"), "{e}");
    assert!(
        gpu.backward(&second.tape, &model, &OutputGrads::default())
            .is_ok()
    );
    let mut cpu = CpuRenderer::new();
    let e = cpu
        .backward(&second.tape, &model, &OutputGrads::default())
        .unwrap_err();
    assert!(e.to_string().contains("no render"), "{e}");
    let other = cpu.render(&model, &cam, &settings).unwrap();
    let e = gpu
        .backward(&other.tape, &model, &OutputGrads::default())
        .unwrap_err();
    assert!(e.to_string().contains("another renderer"), "{e}");
    assert!(gpu.name().starts_with("wgpu ("), "{}", gpu.name());
}
