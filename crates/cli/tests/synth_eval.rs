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
