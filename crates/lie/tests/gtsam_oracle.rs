//! Reproduces GTSAM's Rot3 / Pose3 / Similarity3 values to 1e-9: the
//! fixture shipped with the crate and every `*.json` in
//! `$GSGTRACK_ORACLE_DIR/lie/` when that variable is set.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

mod common;

use gsgtrack_lie::testing::extra_oracle_files;

#[test]
fn fixture_matches_gtsam() {
    let text = include_str!("fixtures/lie_gtsam.json");
    let n = common::check_file(text, "fixtures/lie_gtsam.json").unwrap_or_else(|e| panic!("{e}"));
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
        serde_json::from_str(include_str!("fixtures/lie_gtsam.json")).unwrap();
    doc["cases"][1]["pose3_adjoint"][0][4] =
        serde_json::json!(doc["cases"][1]["pose3_adjoint"][0][4].as_f64().unwrap() + 1e-7);
    let err = common::check_file(&doc.to_string(), "perturbed").unwrap_err();
    assert!(
        err.contains("case 1") && err.contains("pose3_adjoint"),
        "{err}"
    );
}
