//! The exact Euclidean distance transform (`gsgtrack_splat::loss::edt`)
//! against scipy's `ndimage.distance_transform_edt`
//! (`tests/fixtures/edt/edt_case*.json`, and every file in
//! `$GSGTRACK_ORACLE_DIR/edt/` when that variable is set): inside and
//! outside distances to 1e-6 relative (at least 1e-6 absolute).

use gsgtrack_lie::testing::extra_oracle_files;
use gsgtrack_splat::loss::edt;
use serde_json::Value;

fn check_edt(text: &str, origin: &str) {
    let d: Value = serde_json::from_str(text).unwrap();
    let (w, h) = (
        d["width"].as_u64().unwrap() as usize,
        d["height"].as_u64().unwrap() as usize,
    );
    let flat = |k: &str| -> Vec<f64> {
        d[k].as_array()
            .unwrap()
            .iter()
            .flat_map(|r| r.as_array().unwrap().iter().map(|v| v.as_f64().unwrap()))
            .collect()
    };
    let mask: Vec<bool> = flat("mask").iter().map(|v| *v != 0.0).collect();
    let (inside, outside) = edt::inside_outside(&mask, w, h);
    for (name, got, want) in [
        ("edt_inside", inside, flat("edt_inside")),
        ("edt_outside", outside, flat("edt_outside")),
    ] {
        for (p, (g, wv)) in got.iter().zip(&want).enumerate() {
            // Exact: squared distances are integers; f32 sqrt to 1e-6 relative.
            assert!(
                (f64::from(*g) - wv).abs() <= 1e-6 * wv.max(1.0),
                "{origin} {name} pixel {p}: {g} vs {wv}"
            );
        }
    }
}

#[test]
fn edt_matches_scipy() {
    check_edt(include_str!("../fixtures/edt/edt_case1.json"), "edt_case1");
    check_edt(include_str!("../fixtures/edt/edt_case2.json"), "edt_case2");
    for f in extra_oracle_files("edt").unwrap_or_else(|e| panic!("{e}")) {
        check_edt(
            &std::fs::read_to_string(&f).unwrap(),
            &f.display().to_string(),
        );
    }
}
