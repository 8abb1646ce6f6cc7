//! Live cross-check against the Python `gtsam` package: runs
//! `scripts/gtsam_crosscheck.py` through `$GSGTRACK_PYTHON` for fresh random
//! cases (seed from the clock, or `$GSGTRACK_CROSSCHECK_SEED`) and checks
//! each to 1e-9. Without `GSGTRACK_PYTHON` it is skipped, unless `CI=true`.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

mod common;

use std::path::Path;
use std::process::Command;

use gsgtrack_lie::testing::external_required;

#[test]
fn fresh_gtsam_cases_match() {
    let Some(python) = std::env::var_os("GSGTRACK_PYTHON") else {
        assert!(
            !external_required(),
            "CI=true but GSGTRACK_PYTHON is not set: the live GTSAM cross-check must run in CI"
        );
        eprintln!("skipped: set GSGTRACK_PYTHON to a Python with gtsam (scripts/test.sh does)");
        return;
    };
    let seed: u64 = match std::env::var("GSGTRACK_CROSSCHECK_SEED") {
        Ok(s) => s
            .parse()
            .expect("GSGTRACK_CROSSCHECK_SEED must be an integer"),
        Err(_) => std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_secs())
            .unwrap_or(0),
    };
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scripts/gtsam_crosscheck.py");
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
    eprintln!("{n} fresh GTSAM cases (seed {seed}) match to 1e-9");
}
