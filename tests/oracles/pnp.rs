//! PnP-RANSAC against OpenCV's results on the shared oracles
//! (`tests/fixtures/geometry/pnp_case*.json`, and every `pnp_case*.json` in
//! `$GSGTRACK_ORACLE_DIR/geometry/`): rotation and translation errors
//! against the truth within 1.5x OpenCV's (at least 0.05 degree and
//! 0.2 mm), outlier flags wrong no more often than OpenCV's plus 0.5% of
//! the matches.

use gsgtrack_geom::pnp::{PnpCase, PnpParams, pnp_ransac};
use gsgtrack_lie::testing::extra_oracle_files;
use serde_json::Value;

fn check_oracle(text: &str, origin: &str) {
    let d: Value = serde_json::from_str(text).unwrap();
    // The case's own fields through the library's reader.
    let case: PnpCase = serde_json::from_str(text).unwrap();
    let (cam, pts, pix) = (case.camera(), case.points(), case.pixel_vectors());
    let outlier: Vec<bool> = d["is_outlier"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| b.as_bool().unwrap())
        .collect();
    let truth = case.truth().expect("the case has a rigid true pose");
    let cv = &d["opencv"];
    let (cv_rot, cv_trans) = (
        cv["rotation_error_deg"].as_f64().unwrap(),
        cv["translation_error_m"].as_f64().unwrap(),
    );
    let res = pnp_ransac(&pts, &pix, &cam, &PnpParams::default()).unwrap();
    let rot = res.cam_from_obj.rotation_distance(&truth).to_degrees();
    let trans = (res.cam_from_obj.translation() - truth.translation()).norm();
    assert!(
        rot <= (1.5 * cv_rot).max(0.05),
        "{origin}: rotation error {rot:.4} deg, OpenCV {cv_rot:.4}"
    );
    assert!(
        trans <= (1.5 * cv_trans).max(2e-4),
        "{origin}: translation error {:.4} mm, OpenCV {:.4}",
        trans * 1e3,
        cv_trans * 1e3
    );
    // The outliers are flagged: our mask disagrees with the truth no more
    // often than OpenCV's does, plus 0.5% of the matches.
    let cv_wrong = cv["inliers"]
        .as_array()
        .unwrap()
        .iter()
        .zip(&outlier)
        .filter(|(a, o)| a.as_bool().unwrap() == **o)
        .count();
    let wrong = res
        .inliers
        .iter()
        .zip(&outlier)
        .filter(|(a, o)| **a == **o)
        .count();
    assert!(
        wrong <= cv_wrong + pts.len() / 200,
        "{origin}: {wrong} wrong inlier flags, OpenCV {cv_wrong}"
    );
    eprintln!(
        "{origin}: {rot:.4} deg (OpenCV {cv_rot:.4}), {:.4} mm (OpenCV {:.4}), {} iterations",
        trans * 1e3,
        cv_trans * 1e3,
        res.iterations
    );
}

#[test]
fn ransac_is_at_least_as_close_as_opencv() {
    let dir = gsgtrack_tests::fixture("geometry");
    let mut n = 0;
    for i in 1..=3 {
        let p = dir.join(format!("pnp_case{i}.json"));
        check_oracle(
            &std::fs::read_to_string(&p).unwrap(),
            &p.display().to_string(),
        );
        n += 1;
    }
    for p in extra_oracle_files("geometry").unwrap() {
        if p.file_name()
            .and_then(|s| s.to_str())
            .is_some_and(|s| s.starts_with("pnp_"))
        {
            check_oracle(
                &std::fs::read_to_string(&p).unwrap(),
                &p.display().to_string(),
            );
            n += 1;
        }
    }
    assert!(n >= 3);
}
