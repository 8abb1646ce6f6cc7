//! Loading the gsplat oracle scenes and checking a renderer against them.
//!
//! Shared by this suite (`splat.rs`, the CPU backend) and by the wgpu
//! backend's tests, `crates/splat/tests/wgpu.rs`, which include this file
//! with `#[path]` (so both read the same frozen cases of
//! `tests/fixtures/splat/`).

#![allow(dead_code)]

use gsgtrack_lie::SE3;
use gsgtrack_splat::{Camera, GaussianModel, Intrinsics, OutputGrads, RenderSettings, Renderer};
use nalgebra::Matrix4;
use serde_json::Value;

/// A scene from an oracle file.
pub struct Scene {
    pub model: GaussianModel,
    pub camera: Camera,
    pub settings: RenderSettings,
    pub doc: Value,
}

pub fn flat(v: &Value) -> Vec<f64> {
    match v {
        Value::Array(a) => a.iter().flat_map(flat).collect(),
        Value::Number(n) => vec![n.as_f64().expect("number")],
        other => panic!("not numeric: {other}"),
    }
}

pub fn flat32(v: &Value) -> Vec<f32> {
    flat(v).into_iter().map(|x| x as f32).collect()
}

pub fn load(text: &str) -> Scene {
    let doc: Value = serde_json::from_str(text).expect("valid JSON");
    let k = flat(&doc["K"]);
    let w = doc["width"].as_u64().expect("width") as usize;
    let h = doc["height"].as_u64().expect("height") as usize;
    let v = flat(&doc["viewmat"]);
    let m = Matrix4::from_row_slice(&v);
    let pose = SE3::from_matrix4(&m).expect("rigid viewmat").cast::<f32>();
    let intr = Intrinsics {
        fx: k[0] as f32,
        fy: k[4] as f32,
        cx: k[2] as f32,
        cy: k[5] as f32,
    };
    let mut camera = Camera::new(intr, w, h, pose).expect("valid camera");
    camera.near = doc["near_plane"].as_f64().expect("near") as f32;
    let bg = flat32(&doc["background"]);
    let settings = RenderSettings {
        background: [bg[0], bg[1], bg[2]],
        eps2d: doc["eps2d"].as_f64().expect("eps2d") as f32,
    };
    let means = flat32(&doc["means"]);
    let quats = flat32(&doc["quats_wxyz"]);
    let scales = flat32(&doc["scales"]);
    let opac = flat32(&doc["opacities"]);
    let colors = flat32(&doc["colors"]);
    let mut model = GaussianModel::new(0).expect("degree 0");
    for i in 0..opac.len() {
        model.push(
            [means[3 * i], means[3 * i + 1], means[3 * i + 2]],
            [
                quats[4 * i],
                quats[4 * i + 1],
                quats[4 * i + 2],
                quats[4 * i + 3],
            ],
            [scales[3 * i], scales[3 * i + 1], scales[3 * i + 2]],
            opac[i],
            [colors[3 * i], colors[3 * i + 1], colors[3 * i + 2]],
        );
    }
    // Exact logits (push clamps opacities away from 0 and 1).
    for (l, &o) in model.opacity_logits.iter_mut().zip(&opac) {
        *l = ((o as f64) / (1.0 - o as f64)).ln() as f32;
    }
    Scene {
        model,
        camera,
        settings,
        doc,
    }
}

/// `|a - b| / |b|` in L2.
pub fn rel_l2(a: &[f32], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    let num: f64 = a.iter().zip(b).map(|(x, y)| (*x as f64 - y).powi(2)).sum();
    let den: f64 = b.iter().map(|y| y * y).sum();
    (num / den.max(1e-300)).sqrt()
}

/// `max |a - b|`.
pub fn max_abs(a: &[f32], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (*x as f64 - y).abs())
        .fold(0.0, f64::max)
}

/// The gsplat oracle fixtures (`tests/fixtures/splat/`).
pub const FIXTURES: [(&str, &str); 4] = [
    (
        "splat_case1.json",
        include_str!("../fixtures/splat/splat_case1.json"),
    ),
    (
        "splat_case2.json",
        include_str!("../fixtures/splat/splat_case2.json"),
    ),
    (
        "splat_case3.json",
        include_str!("../fixtures/splat/splat_case3.json"),
    ),
    (
        "splat_case4.json",
        include_str!("../fixtures/splat/splat_case4.json"),
    ),
];

/// Renders an oracle scene with `r` and compares images (1e-4 absolute)
/// and gradients (1e-3 relative L2) with gsplat's; the report on success.
pub fn check_oracle(r: &mut dyn Renderer, text: &str, origin: &str) -> Result<String, String> {
    let s = load(text);
    let out = r
        .render(&s.model, &s.camera, &s.settings)
        .map_err(|e| e.to_string())?;
    let mut report = String::new();
    let mut fail = Vec::new();
    for (name, got) in [
        ("rgb", &out.rgb),
        ("alpha", &out.alpha),
        ("depth", &out.depth),
    ] {
        let want = flat(&s.doc["render"][name]);
        let e = max_abs(got, &want);
        report += &format!("{name} max|d| {e:.2e}  ");
        if e > 1e-4 {
            fail.push(format!("{origin}: {name} differs by {e:.3e} > 1e-4"));
        }
    }
    let w = &s.doc["loss_weights"];
    let (wr, wa, wd) = (flat32(&w["rgb"]), flat32(&w["alpha"]), flat32(&w["depth"]));
    let g = r
        .backward(
            &out.tape,
            &s.model,
            &OutputGrads {
                rgb: Some(&wr),
                alpha: Some(&wa),
                depth: Some(&wd),
            },
        )
        .map_err(|e| e.to_string())?;
    let refg = &s.doc["grads"];
    let groups: [(&str, Vec<f32>); 6] = [
        ("means", g.means.iter().flatten().copied().collect()),
        (
            "quats_wxyz",
            g.rotations.iter().flatten().copied().collect(),
        ),
        ("scales", g.scales.iter().flatten().copied().collect()),
        ("opacities", g.opacities.clone()),
        ("colors", g.colors.iter().flatten().copied().collect()),
        (
            "pose_xi_rho_phi",
            g.pose.iter().map(|v| *v as f32).collect(),
        ),
    ];
    for (name, got) in groups {
        let want = flat(&refg[name]);
        let e = rel_l2(&got, &want);
        report += &format!("{name} {e:.2e}  ");
        if e > 1e-3 {
            fail.push(format!(
                "{origin}: gradient {name} relative error {e:.3e} > 1e-3"
            ));
        }
    }
    if fail.is_empty() {
        Ok(report)
    } else {
        Err(fail.join("\n") + "\n" + &report)
    }
}
