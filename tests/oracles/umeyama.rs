//! Umeyama alignment against scikit-image's `_umeyama` (to 1e-9), with and
//! without scale (`tests/fixtures/geometry/umeyama_case*.json`); every
//! `umeyama_case*.json` in `$GSGTRACK_ORACLE_DIR/geometry/` too.

use gsgtrack_geom::align::{umeyama, umeyama_se3};
use gsgtrack_lie::testing::extra_oracle_files;
use nalgebra::{Matrix4, Vector3};
use serde_json::Value;

fn points(v: &Value) -> Vec<Vector3<f64>> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|p| {
            Vector3::new(
                p[0].as_f64().unwrap(),
                p[1].as_f64().unwrap(),
                p[2].as_f64().unwrap(),
            )
        })
        .collect()
}

fn mat4(v: &Value) -> Matrix4<f64> {
    let f: Vec<f64> = v
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|r| r.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()))
        .collect();
    Matrix4::from_row_slice(&f)
}

fn check(text: &str, origin: &str) {
    let d: Value = serde_json::from_str(text).unwrap();
    let (src, dst) = (points(&d["src"]), points(&d["dst"]));
    let s = umeyama(&src, &dst, None, true).unwrap();
    let e = (s.to_matrix4() - mat4(&d["expected_sim3"])).amax();
    assert!(e < 1e-9, "{origin}: Sim3 differs by {e:e}");
    let r = umeyama_se3(&src, &dst, None).unwrap();
    let e = (r.to_matrix4() - mat4(&d["expected_se3"])).amax();
    assert!(e < 1e-9, "{origin}: SE3 differs by {e:e}");
}

#[test]
fn matches_scikit_image() {
    for (n, t) in [
        (
            "umeyama_case1",
            include_str!("../fixtures/geometry/umeyama_case1.json"),
        ),
        (
            "umeyama_case2",
            include_str!("../fixtures/geometry/umeyama_case2.json"),
        ),
        (
            "umeyama_case3",
            include_str!("../fixtures/geometry/umeyama_case3.json"),
        ),
    ] {
        check(t, n);
    }
    for f in extra_oracle_files("geometry").unwrap_or_else(|e| panic!("{e}")) {
        if f.file_name()
            .is_some_and(|n| n.to_string_lossy().starts_with("umeyama"))
        {
            check(
                &std::fs::read_to_string(&f).unwrap(),
                &f.display().to_string(),
            );
        }
    }
}
