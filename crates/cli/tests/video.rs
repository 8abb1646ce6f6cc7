//! The real-data path end to end on a synthetic sequence: an H.264 video
//! of it (lossy, as a phone's), its first mask only (later masks
//! propagated), the pairs from an online worker (`gsgtrack serve-prior`,
//! the simulated prior over the worker protocol), then `eval` against the
//! sequence's ground truth. Needs ffmpeg (scripts/setup_env.sh installs
//! it; under CI=true its absence is a failure).

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

mod common;

use std::process::Command;

use common::{bin, ok, synth_ho3d, tmpdir};

#[test]
fn a_video_with_one_mask_and_a_worker_prior_tracks_end_to_end() {
    if !gsgtrack_lie::testing::tool_or_skip("ffmpeg") {
        return;
    }
    let dir = tmpdir("video");
    let frames = 8;
    let seq = synth_ho3d(&dir, frames, 0, (160, 120));
    let clip = dir.join("clip.mp4");
    ok(Command::new("ffmpeg")
        .args(["-nostdin", "-loglevel", "error", "-framerate", "30", "-i"])
        .arg(seq.join("rgb/%06d.png"))
        .args(["-c:v", "libx264", "-crf", "18", "-pix_fmt", "yuv420p"])
        .arg(&clip)
        .output()
        .unwrap());
    // A video has no depth: the scale is the object's size (as the paper
    // takes the first frame's projected size), here the mesh's diameter.
    let synth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(seq.join("synth.json")).unwrap()).unwrap();
    let diameter = format!("scale.diameter={}", synth["diameter_m"].as_f64().unwrap());
    let small = [
        "crop.size=[48, 48]",
        "init.gaussians=800",
        "init.iterations=40",
        "tracking.iterations=10",
        "mapping.iterations=12",
        "scale.source=\"object_diameter\"",
        &diameter,
    ];
    let sets: Vec<String> = small.iter().map(|s| format!("--set '{s}'")).collect();
    let small = &small[..];
    let worker = format!(
        "worker:'{}' serve-prior --seq '{}' {}",
        env!("CARGO_BIN_EXE_gsgtrack"),
        seq.display(),
        sets.join(" ")
    );
    let out = dir.join("out");
    let mut run = bin();
    run.args(["run", "--quiet", "--renderer", "cpu", "--video"])
        .arg(&clip)
        .arg("--intrinsics")
        .arg(seq.join("cam_K.txt"))
        .arg("--mask")
        .arg(seq.join("masks/000000.png"))
        .arg("--out")
        .arg(&out)
        .args(["--prior", &worker]);
    for s in small {
        run.args(["--set", s]);
    }
    let r = ok(run.output().unwrap());
    let stdout = String::from_utf8_lossy(&r.stdout);
    assert!(
        stdout.contains(&format!("tracked {frames} frames")),
        "{stdout}"
    );
    // The video's times reach the TUM file: 30 fps.
    let tum = std::fs::read_to_string(out.join("trajectory_obj_from_cam.tum")).unwrap();
    let times: Vec<f64> = tum
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| l.split_whitespace().next().unwrap().parse().unwrap())
        .collect();
    assert_eq!(times.len(), frames);
    for (i, t) in times.iter().enumerate() {
        assert!((t - i as f64 / 30.0).abs() < 1e-3, "frame {i}: {t}");
    }
    // Against the sequence's ground truth (frames named alike: 000000...).
    let e = ok(bin()
        .args(["eval", "--json", "--pred"])
        .arg(&out)
        .arg("--gt")
        .arg(&seq)
        .arg("--out")
        .arg(dir.join("report"))
        .output()
        .unwrap());
    let v: serde_json::Value = serde_json::from_slice(&e.stdout).unwrap();
    eprintln!(
        "video + propagated masks + worker: ADD-S {} ADD {} rot {} deg",
        v["adds_auc"], v["add_auc"], v["mean_rotation_error_deg"]
    );
    assert_eq!(v["tracked_frames"], frames);
    assert!(v["adds_auc"].as_f64().unwrap() > 60.0, "{v}");
}
