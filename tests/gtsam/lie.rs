//! The Lie groups against GTSAM to 1e-9: the 40 frozen cases of
//! `tests/fixtures/gtsam/lie_gtsam.json` (Rot3, Pose3, Similarity3), every
//! `*.json` in `$GSGTRACK_ORACLE_DIR/lie/` when that variable is set, and
//! 120 fresh random cases per run from `scripts/gtsam_crosscheck.py`
//! (Pose2 included; angles near 0 and near pi among them).

use std::process::Command;

use gsgtrack_lie::testing::extra_oracle_files;

use crate::lie_cases as common;

#[test]
fn fixture_matches_gtsam() {
    let text = include_str!("../fixtures/gtsam/lie_gtsam.json");
    let n = common::check_file(text, "tests/fixtures/gtsam/lie_gtsam.json")
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(n, 40, "the fixture holds 40 cases");
}

#[test]
fn oracle_dir_cases_match_gtsam() {
    let files = extra_oracle_files("lie").unwrap_or_else(|e| panic!("{e}"));
    if files.is_empty() {
        eprintln!("GSGTRACK_ORACLE_DIR/lie not set or empty: no extra cases");
    }
    for f in files {
        let text = std::fs::read_to_string(&f)
            .unwrap_or_else(|e| panic!("cannot read {}: {e}", f.display()));
        let n =
            common::check_file(&text, &f.display().to_string()).unwrap_or_else(|e| panic!("{e}"));
        eprintln!("{}: {n} cases match", f.display());
    }
}

#[test]
fn checker_rejects_a_wrong_value() {
    // The comparison itself must be able to fail: perturb one entry.
    let mut doc: serde_json::Value =
        serde_json::from_str(include_str!("../fixtures/gtsam/lie_gtsam.json")).unwrap();
    doc["cases"][1]["pose3_adjoint"][0][4] =
        serde_json::json!(doc["cases"][1]["pose3_adjoint"][0][4].as_f64().unwrap() + 1e-7);
    let err = common::check_file(&doc.to_string(), "perturbed").unwrap_err();
    assert!(
        err.contains("case 1") && err.contains("pose3_adjoint"),
        "{err}"
    );
}

#[test]
fn fresh_gtsam_cases_match() {
    let Some(python) = gsgtrack_lie::testing::python_or_skip("gtsam") else {
        return;
    };
    let seed = gsgtrack_tests::seed() % 1_000_000_007;
    let script = gsgtrack_tests::repo().join("scripts/gtsam_crosscheck.py");
    let start = std::time::Instant::now();
    let out = Command::new(&python)
        .arg(&script)
        .args(["--seed", &seed.to_string(), "--n", "120"])
        .output()
        .unwrap_or_else(|e| panic!("cannot run {python:?}: {e}"));
    assert!(
        out.status.success(),
        "{} failed (is gtsam installed for {python:?}?):\n{}",
        script.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).expect("script output is UTF-8");
    let n = common::check_file(&text, &format!("gtsam_crosscheck.py --seed {seed}"))
        .unwrap_or_else(|e| panic!("{e}\n(reproduce with GSGTRACK_CROSSCHECK_SEED={seed})"));
    assert_eq!(n, 120);
    eprintln!(
        "{n} fresh GTSAM Lie-group cases (seed {seed}) match to 1e-9 ({:.1} s)",
        start.elapsed().as_secs_f64()
    );
}
