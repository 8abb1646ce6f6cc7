//! `gsgtrack bench track` end to end on tiny sequences: one row per object
//! and seed beside the standing-still peer, the mean row, the JSON rows.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

mod common;

use common::{bin, tmpdir};

#[test]
fn bench_track_runs_every_seed_and_prints_rows_and_json() {
    let dir = tmpdir("bench-track");
    let run = |extra: &[&str]| {
        let out = bin()
            .args([
                "bench",
                "track",
                "--frames",
                "3",
                "--objects",
                "006_mustard_bottle_textured.gltf",
                "--seeds",
                "0,1",
                "--motion",
                "stop_go",
                "--set",
                "init.iterations=20",
                "--set",
                "tracking.iterations=5",
                "--set",
                "mapping.iterations=5",
                "--set",
                "checkpoint_every=0",
                "--out",
            ])
            .arg(&dir)
            .args(extra)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let table = run(&[]);
    assert!(table.contains("stop_go motion"), "{table}");
    let rows: Vec<&str> = table
        .lines()
        .filter(|l| l.starts_with("| 006_mustard_bottle_textured"))
        .collect();
    assert_eq!(rows.len(), 2, "{table}");
    assert!(rows[0].starts_with("| 006_mustard_bottle_textured | 0 | 3 |"));
    assert!(rows[1].starts_with("| 006_mustard_bottle_textured | 1 | 3 |"));
    assert!(table.lines().any(|l| l.starts_with("| mean |")), "{table}");
    // One sequence folder per object, motion and seed.
    for seed in [0, 1] {
        assert!(
            dir.join(format!(
                "006_mustard_bottle_textured-stop_go-{seed}/sequence/cam_K.txt"
            ))
            .is_file()
        );
    }
    let json: serde_json::Value = serde_json::from_str(&run(&["--json"])).unwrap();
    let rows = json.as_array().unwrap();
    assert_eq!(rows.len(), 2);
    for (row, seed) in rows.iter().zip([0, 1]) {
        assert_eq!(row["seed"], seed);
        assert_eq!(row["motion"], "stop_go");
        assert_eq!(row["object"], "006_mustard_bottle_textured");
        assert_eq!(row["frames"], 3);
        for key in [
            "adds_auc_10cm",
            "add_auc_10cm",
            "mean_rotation_error_deg",
            "fps",
            "still_adds_auc_10cm",
            "still_add_auc_10cm",
            "still_mean_rotation_error_deg",
        ] {
            let v = row[key].as_f64().unwrap_or(f64::NAN);
            assert!(v.is_finite() && v >= 0.0, "{key}: {}", row[key]);
        }
        // The standing-still peer holds the first pose: on 3 frames of a
        // slow start it is close but not perfect.
        assert!(row["still_mean_rotation_error_deg"].as_f64().unwrap() > 0.0);
    }
    let _ = std::fs::remove_dir_all(&dir);
}
