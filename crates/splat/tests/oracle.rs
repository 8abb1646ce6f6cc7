//! The CPU rasterizer against gsplat's reference renders and autograd
//! gradients: images to 1e-4 absolute, every gradient group to 1e-3
//! relative L2, pose included. Also every file in
//! `$GSGTRACK_ORACLE_DIR/splat/` when that variable is set.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

mod common;

use gsgtrack_lie::testing::extra_oracle_files;
use gsgtrack_splat::{CpuRenderer, OutputGrads, Renderer};

fn check(text: &str, origin: &str) -> Result<String, String> {
    let s = common::load(text);
    let mut r = CpuRenderer::new();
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
        let want = common::flat(&s.doc["render"][name]);
        let e = common::max_abs(got, &want);
        report += &format!("{name} max|d| {e:.2e}  ");
        if e > 1e-4 {
            fail.push(format!("{origin}: {name} differs by {e:.3e} > 1e-4"));
        }
    }
    let w = &s.doc["loss_weights"];
    let (wr, wa, wd) = (
        common::flat32(&w["rgb"]),
        common::flat32(&w["alpha"]),
        common::flat32(&w["depth"]),
    );
    let g = r
        .backward(
            &s.model,
            &s.camera,
            &s.settings,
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
        let want = common::flat(&refg[name]);
        let e = common::rel_l2(&got, &want);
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

#[test]
fn fixtures_match_gsplat() {
    let cases = [
        (
            "splat_case1.json",
            include_str!("fixtures/splat_case1.json"),
        ),
        (
            "splat_case2.json",
            include_str!("fixtures/splat_case2.json"),
        ),
        (
            "splat_case3.json",
            include_str!("fixtures/splat_case3.json"),
        ),
        (
            "splat_case4.json",
            include_str!("fixtures/splat_case4.json"),
        ),
    ];
    let mut failures = Vec::new();
    for (name, text) in cases {
        match check(text, name) {
            Ok(r) => eprintln!("{name}: {r}"),
            Err(e) => failures.push(e),
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn oracle_dir_cases_match_gsplat() {
    let files = extra_oracle_files("splat").unwrap_or_else(|e| panic!("{e}"));
    for f in files {
        let text = std::fs::read_to_string(&f).unwrap();
        let r = check(&text, &f.display().to_string()).unwrap_or_else(|e| panic!("{e}"));
        eprintln!("{}: {r}", f.display());
    }
}
