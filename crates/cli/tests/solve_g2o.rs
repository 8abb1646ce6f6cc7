//! `gsgtrack solve-g2o` end to end: JSON output, written solution, errors.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

mod common;

use std::path::{Path, PathBuf};

use common::{bin, tmpdir};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../graph/tests/fixtures")
        .join(name)
}

#[test]
fn json_output_matches_gtsam_and_out_file_reads_back() {
    let dir = tmpdir("json");
    let out_path = dir.join("solved.g2o");
    let out = bin()
        .args(["solve-g2o"])
        .arg(fixture("w100_30.g2o"))
        .args(["--json", "--threads", "1", "--out"])
        .arg(&out_path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in [
        "initial_error",
        "final_error",
        "iterations",
        "solve_seconds",
    ] {
        assert!(v.get(key).is_some(), "missing {key} in {v}");
    }
    // GTSAM 4.3: initial 10.7408, LM final 0.0829092788 after 3 iterations.
    assert!((v["initial_error"].as_f64().unwrap() - 10.7408).abs() < 1e-4);
    assert!((v["final_error"].as_f64().unwrap() - 0.0829092788).abs() < 1e-9);
    assert_eq!(v["iterations"].as_u64(), Some(3));
    assert!(v["solve_seconds"].as_f64().unwrap() > 0.0);
    // Solving the written solution again starts at the optimum.
    let again = bin()
        .args(["solve-g2o"])
        .arg(&out_path)
        .arg("--json")
        .output()
        .unwrap();
    let w: serde_json::Value = serde_json::from_slice(&again.stdout).unwrap();
    assert!(
        (w["initial_error"].as_f64().unwrap() - 0.0829092788).abs() < 1e-8,
        "{w}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn gauss_newton_chordal_and_text_output() {
    let out = bin()
        .args(["solve-g2o"])
        .arg(fixture("intel.g2o"))
        .args(["--optimizer", "gn", "--init", "chordal"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("final error    22.50211654"), "{text}");
    assert!(text.contains("gauss-newton"), "{text}");
}

#[test]
fn bad_input_fails_with_the_file_and_line() {
    let dir = tmpdir("bad");
    let bad = dir.join("bad.g2o");
    std::fs::write(
        &bad,
        "VERTEX_SE2 0 0 0 0\nEDGE_SE2 0 7 1 0 0 1 0 0 1 0 1\nFIX 9\n",
    )
    .unwrap();
    let out = bin().args(["solve-g2o"]).arg(&bad).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.g2o:3") && err.contains("vertex 9 is not defined"),
        "{err}"
    );
    // Information that is not positive definite: refused with the line and
    // the flag; accepted with it, the line reported.
    std::fs::write(
        &bad,
        "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nEDGE_SE2 0 1 1 0 0 100 200 0 100 0 400\n",
    )
    .unwrap();
    let out = bin().args(["solve-g2o"]).arg(&bad).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.g2o:3")
            && err.contains("not positive definite")
            && err.contains("--nearest-pd-information"),
        "{err}"
    );
    let out = bin()
        .args(["solve-g2o", "--json", "--nearest-pd-information"])
        .arg(&bad)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["adjusted_information"], serde_json::json!([3]));
    assert!(v["final_error"].as_f64().unwrap() < 1e-12, "{v}");
    let out = bin()
        .args(["solve-g2o", "/no/such/file.g2o"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("/no/such/file.g2o"));
    let out = bin()
        .args(["solve-g2o"])
        .arg(fixture("w100_30.g2o"))
        .args(["--optimizer", "newton"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("possible values"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn help_describes_the_command() {
    let out = bin().args(["solve-g2o", "--help"]).output().unwrap();
    let text = String::from_utf8(out.stdout).unwrap();
    for word in [
        "--optimizer",
        "--init",
        "--json",
        "--out",
        "chordal",
        "prior",
    ] {
        assert!(text.contains(word), "help lacks {word}:\n{text}");
    }
}
