//! `gsgtrack synth` and `gsgtrack eval` end to end: a synthetic sequence
//! evaluated against its own ground truth, the JSON keys, the report files
//! and the errors.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

mod common;

use common::{bin, mustard, tmpdir};

#[test]
fn ground_truth_as_prediction_scores_perfectly() {
    let dir = tmpdir("synth-eval");
    let gt = dir.join("gt");
    let out = bin()
        .args([
            "synth", "--preset", "onepose", "--frames", "4", "--width", "160", "--height", "120",
            "--object",
        ])
        .arg(mustard())
        .arg("--out")
        .arg(&gt)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("wrote 4 frames"));
    // The prediction: the annotated poses, BundleSDF's folder name.
    let pred = dir.join("pred");
    std::fs::create_dir_all(pred.join("ob_in_cam")).unwrap();
    for e in std::fs::read_dir(gt.join("annotated_poses")).unwrap() {
        let p = e.unwrap().path();
        std::fs::copy(&p, pred.join("ob_in_cam").join(p.file_name().unwrap())).unwrap();
    }
    let report = dir.join("report");
    let out = bin()
        .args(["eval", "--json", "--pred"])
        .arg(&pred)
        .arg("--gt")
        .arg(&gt)
        .arg("--out")
        .arg(&report)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in ["adds_auc", "add_auc"] {
        assert!(
            (v[key].as_f64().unwrap() - 100.0).abs() < 1e-6,
            "{key}: {}",
            v[key]
        );
    }
    for key in ["ape_cm", "rpe_cm"] {
        assert!(v[key].as_f64().unwrap() < 1e-6, "{key}: {}", v[key]);
    }
    // No renders, no reconstruction: present as null.
    for key in ["psnr", "ssim", "chamfer_cm"] {
        assert!(v[key].is_null(), "{key}: {}", v[key]);
    }
    assert_eq!(v["tracked_frames"], 4);
    for f in [
        "index.html",
        "metrics.json",
        "recall.png",
        "errors.png",
        "trajectory.png",
    ] {
        assert!(report.join(f).is_file(), "{f} missing");
    }
}

#[test]
fn eval_errors_name_what_is_wrong() {
    let dir = tmpdir("eval-err");
    let out = bin()
        .args(["eval", "--pred"])
        .arg(dir.join("p"))
        .arg("--gt")
        .arg(dir.join("nothing"))
        .arg("--out")
        .arg(dir.join("r"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("nothing") && err.contains("does not exist"),
        "{err}"
    );
    let out = bin().args(["eval", "--help"]).output().unwrap();
    let help = String::from_utf8_lossy(&out.stdout);
    assert!(
        help.contains("ob_in_cam") && help.contains("--no-align"),
        "{help}"
    );
}

#[test]
fn eval_reads_a_ply_model_in_millimetres_with_model_scale() {
    let dir = tmpdir("eval-ply");
    let gt = dir.join("gt");
    let out = bin()
        .args([
            "synth", "--preset", "onepose", "--frames", "3", "--width", "96", "--height", "72",
            "--object",
        ])
        .arg(mustard())
        .arg("--out")
        .arg(&gt)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // The prediction: the truth moved 2 cm along x and turned 4 degrees
    // from the second frame on (the first aligns), so ADD is neither 0 nor
    // off the scale, and depends on the model's size.
    let pred = dir.join("pred/ob_in_cam");
    std::fs::create_dir_all(&pred).unwrap();
    for e in std::fs::read_dir(gt.join("annotated_poses")).unwrap() {
        let p = e.unwrap().path();
        let mut t = gsgtrack_eval::io::text::read_pose(&p).unwrap();
        if !p.ends_with("000000.txt") {
            let mut shifted = *t.translation();
            shifted.x += 0.02;
            let turn = gsgtrack_lie::SO3::exp(&nalgebra::Vector3::new(0.0, 4f64.to_radians(), 0.0));
            t = gsgtrack_lie::SE3::from_parts(turn * *t.rotation(), shifted);
        }
        gsgtrack_eval::io::text::write_pose(&pred.join(p.file_name().unwrap()), &t).unwrap();
    }
    // The same mesh as an ASCII PLY in millimetres.
    let mesh = gsgtrack_eval::synth::mesh::Mesh::read(&mustard()).unwrap();
    let mut ply = format!(
        "ply\nformat ascii 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        mesh.positions.len(),
        mesh.triangles.len()
    );
    for p in &mesh.positions {
        ply += &format!("{} {} {}\n", p[0] * 1000.0, p[1] * 1000.0, p[2] * 1000.0);
    }
    for t in &mesh.triangles {
        ply += &format!("3 {} {} {}\n", t[0], t[1], t[2]);
    }
    let ply_path = dir.join("mustard_mm.ply");
    std::fs::write(&ply_path, ply).unwrap();
    let eval = |model: &std::path::Path, scale: Option<&str>| {
        let mut c = bin();
        c.args(["eval", "--json", "--auc-max", "0.1", "--pred"])
            .arg(dir.join("pred"))
            .arg("--gt")
            .arg(&gt)
            .arg("--model")
            .arg(model)
            .arg("--out")
            .arg(dir.join("report"));
        if let Some(s) = scale {
            c.args(["--model-scale", s]);
        }
        let out = c.output().unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice::<serde_json::Value>(&out.stdout).unwrap()
    };
    let gltf = eval(&mustard(), None);
    let ply = eval(&ply_path, Some("0.001"));
    let unscaled = eval(&ply_path, None);
    for key in ["adds_auc", "add_auc"] {
        let (a, b) = (gltf[key].as_f64().unwrap(), ply[key].as_f64().unwrap());
        assert!(a > 1.0 && a < 99.0, "{key}: {a}");
        assert!((a - b).abs() < 0.05, "{key}: glTF {a}, PLY in mm {b}");
    }
    // Read as metres, the model is a thousand times too large: ADD is off.
    assert!(unscaled["add_auc"].as_f64().unwrap() < gltf["add_auc"].as_f64().unwrap() - 1.0);
}
