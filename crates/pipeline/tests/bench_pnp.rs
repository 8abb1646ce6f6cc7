//! `bench pnp` as a library: ours on the oracle case recovers the true
//! pose; a missing peer is a note, not an error; a bad case file is an
//! error naming it.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use std::path::Path;

use gsgtrack_pipeline::bench_pnp::{bench_pnp, pnp_bench_table};

fn case() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/geometry/pnp_case3.json")
}

#[test]
fn ours_recovers_the_case_and_a_missing_peer_is_a_note() {
    let b = bench_pnp(&case(), 1, "/nonexistent/python").unwrap();
    assert_eq!(b.rows.len(), 1);
    let r = &b.rows[0];
    let inliers = r.inliers.unwrap();
    assert!(inliers > b.matches / 2, "{inliers} of {}", b.matches);
    assert!(r.rotation_error_deg.unwrap() < 0.5, "{r:?}");
    assert!(r.translation_error_mm.unwrap() < 10.0, "{r:?}");
    assert!(b.peer_note.as_deref().unwrap().contains("no OpenCV peer"));
    let t = pnp_bench_table(&b);
    assert!(
        t.contains("| gsgtrack (P3P + LM) |") && !t.contains("OpenCV time"),
        "{t}"
    );
}

#[test]
fn a_bad_case_file_is_an_error_naming_it() {
    let dir = std::env::temp_dir().join(format!("gsgtrack-bench-pnp-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("case.json");
    std::fs::write(&bad, "{\"points_obj\": 3}").unwrap();
    let err = bench_pnp(&bad, 1, "/nonexistent/python")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("case.json") && err.contains("not a PnP case"),
        "{err}"
    );
    let err = bench_pnp(&dir.join("missing.json"), 1, "python3")
        .unwrap_err()
        .to_string();
    assert!(err.contains("missing.json"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}
