//! Crash safety, determinism and bounded memory of `gsgtrack run`: a run
//! killed (SIGKILL) at an arbitrary frame and resumed writes the same bytes
//! as an uninterrupted one, and so does one stopped by Ctrl-C (which keeps
//! a checkpoint at the frame it stopped); one thread and two give the same bytes; and
//! 1,000 frames track in bounded memory because the structure graph keeps a
//! fixed number of keyframes.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

mod common;

use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

use common::{bin, ok, synth_ho3d, tmpdir};

/// A short schedule at a 64 x 64 working size, a checkpoint every 2 frames.
const SMALL: &str = r#"
checkpoint_every = 2
# The CPU backend: byte-identical reruns (GPU atomics are not).
renderer = "cpu"
[crop]
size = [64, 64]
[init]
gaussians = 1200
iterations = 100
[tracking]
iterations = 30
[mapping]
iterations = 30
insert_gaussians = 300
"#;

fn run_cmd(cfg: &Path, seq: &Path, out: &Path) -> std::process::Command {
    let mut c = bin();
    c.args(["run", "--quiet", "--config"])
        .arg(cfg)
        .arg("--seq")
        .arg(seq)
        .arg("--out")
        .arg(out);
    c
}

/// The outputs that must not depend on how the run went (run.json and the
/// BOP file hold timings).
fn outputs(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir.join("poses"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    for f in ["model.ply", "points.ply", "trajectory_obj_from_cam.tum"] {
        files.push(dir.join(f));
    }
    files
        .into_iter()
        .map(|p| {
            (
                p.strip_prefix(dir).unwrap().display().to_string(),
                std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display())),
            )
        })
        .collect()
}

/// Asserts that `b` holds the same [`outputs`] as `a`, byte for byte
/// (`after` says what happened to `b`).
fn assert_same_outputs(a: &Path, b: &Path, after: &str) {
    let (a, b) = (outputs(a), outputs(b));
    assert_eq!(a.len(), b.len());
    for ((na, ba), (nb, bb)) in a.iter().zip(&b) {
        assert_eq!(na, nb);
        assert!(ba == bb, "{na} differs after {after}");
    }
}

/// How many pose files a run has written so far (finished ones, not the
/// temporary a write goes through).
fn poses_written(out: &Path) -> usize {
    std::fs::read_dir(out.join("poses")).map_or(0, |d| {
        d.filter(|e| {
            e.as_ref()
                .is_ok_and(|e| e.path().extension().is_some_and(|x| x == "txt"))
        })
        .count()
    })
}

#[test]
fn killed_at_a_random_frame_and_resumed_gives_the_same_bytes() {
    let dir = tmpdir("kill");
    let frames = 12;
    let seq = synth_ho3d(&dir, frames, 0, (320, 240));
    let cfg = dir.join("small.toml");
    std::fs::write(&cfg, SMALL).unwrap();
    let full = dir.join("full");
    ok(run_cmd(&cfg, &seq, &full).output().unwrap());

    // The frame to die at: 4..=9, varied by the process id (printed so a
    // failure can be replayed).
    let kill_after = 4 + (std::process::id() as usize % 6);
    eprintln!("killing after {kill_after} frames");
    let out = dir.join("killed");
    let mut child = run_cmd(&cfg, &seq, &out)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while poses_written(&out) < kill_after {
        assert!(child.try_wait().unwrap().is_none(), "the run ended early");
        assert!(t0.elapsed() < Duration::from_secs(300));
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    assert!(
        !out.join("run.json").exists(),
        "the run finished before it was killed"
    );
    // Nothing half-written: every pose file there is complete. A kill
    // between a write and its rename leaves at most that one temporary,
    // which the resumed run sweeps (the byte comparison below lists every
    // file in poses/).
    let mut temporaries = 0;
    for e in std::fs::read_dir(out.join("poses")).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "tmp") {
            temporaries += 1;
            continue;
        }
        assert!(
            p.extension().is_some_and(|x| x == "txt"),
            "{} left behind",
            p.display()
        );
        let text = std::fs::read_to_string(&p).unwrap();
        assert_eq!(text.split_whitespace().count(), 16, "{}", p.display());
    }
    assert!(temporaries <= 1, "{temporaries} temporaries left behind");
    // As a kill between write and rename would leave one (the sweep is
    // tested whatever the kill hit).
    std::fs::write(out.join("poses").join("000099.txt.tmp"), b"1 0 0").unwrap();
    let resumed = ok(run_cmd(&cfg, &seq, &out).arg("--resume").output().unwrap());
    assert!(
        String::from_utf8_lossy(&resumed.stdout).contains(&format!("tracked {frames} frames")),
        "{}",
        String::from_utf8_lossy(&resumed.stdout)
    );
    let run: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    let at = run["resumed_at"].as_u64().unwrap() as usize;
    assert!(
        at >= 2 && at <= kill_after && at.is_multiple_of(2),
        "resumed at {at} after a kill at {kill_after}"
    );
    assert!(!out.join("checkpoint.bin").exists());
    assert_same_outputs(&full, &out, "the kill and resume");
}

#[test]
fn ctrl_c_stops_before_the_next_frame_with_a_checkpoint_and_resume_goes_on() {
    let dir = tmpdir("sigint");
    let frames = 8;
    let seq = synth_ho3d(&dir, frames, 1, (320, 240));
    let cfg = dir.join("small.toml");
    // No periodic checkpoints: the one to resume from is Ctrl-C's own.
    std::fs::write(
        &cfg,
        SMALL.replace("checkpoint_every = 2", "checkpoint_every = 0"),
    )
    .unwrap();
    let full = dir.join("full");
    ok(run_cmd(&cfg, &seq, &full).output().unwrap());
    let out = dir.join("stopped");
    let child = run_cmd(&cfg, &seq, &out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while poses_written(&out) < 3 {
        assert!(t0.elapsed() < Duration::from_secs(300));
        std::thread::sleep(Duration::from_millis(20));
    }
    let kill = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(130), "{err}");
    let done = poses_written(&out);
    assert!(
        err.contains(&format!("stopped (Ctrl-C) before frame {done};")) && err.contains("--resume"),
        "{err}"
    );
    assert!(done < frames && out.join("checkpoint.bin").is_file());
    assert!(!out.join("run.json").exists());
    ok(run_cmd(&cfg, &seq, &out).arg("--resume").output().unwrap());
    let run: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(run["resumed_at"].as_u64(), Some(done as u64));
    assert_same_outputs(&full, &out, "Ctrl-C and resume");
}

#[test]
fn one_thread_and_two_give_the_same_bytes() {
    let dir = tmpdir("threads");
    let seq = synth_ho3d(&dir, 6, 0, (320, 240));
    let cfg = dir.join("small.toml");
    std::fs::write(
        &cfg,
        SMALL.replace("checkpoint_every = 2", "checkpoint_every = 0"),
    )
    .unwrap();
    let mut runs = Vec::new();
    for t in ["1", "2"] {
        let out = dir.join(format!("t{t}"));
        ok(run_cmd(&cfg, &seq, &out)
            .args(["--threads", t])
            .output()
            .unwrap());
        runs.push(outputs(&out));
    }
    assert_eq!(runs[0].len(), runs[1].len());
    for ((n, a), (_, b)) in runs[0].iter().zip(&runs[1]) {
        assert!(a == b, "{n} differs between 1 and 2 threads");
    }
    let e = bin()
        .args(["--threads", "0", "run", "--config"])
        .arg(&cfg)
        .arg("--seq")
        .arg(&seq)
        .arg("--out")
        .arg(dir.join("t0"))
        .output()
        .unwrap();
    assert!(!e.status.success());
    assert!(String::from_utf8_lossy(&e.stderr).contains("--threads"));
}

/// A schedule small enough for 1,000 frames in seconds: every frame a
/// keyframe, so the keyframe store is what grows.
const TINY: &str = r#"
checkpoint_every = 0
renderer = "cpu"
[crop]
size = [32, 32]
[init]
gaussians = 200
iterations = 5
grid = 4
[tracking]
iterations = 3
[keyframe]
max_interval = 1
max_keyframes = 16
[mapping]
iterations = 2
insert_gaussians = 50
[mapping.density]
max_gaussians = 1000
"#;

/// Peak resident memory stays under this over 1,000 frames (measured:
/// about 21.5 MiB with 16 keyframes kept, 62 MiB when all 1,000 are kept,
/// the final mesh extraction's voxel grid included).
const PEAK_MIB: f64 = 32.0;

#[test]
fn memory_stays_bounded_over_a_thousand_frames() {
    let dir = tmpdir("memory");
    let seq = synth_ho3d(&dir, 1000, 0, (96, 72));
    let mut peaks = Vec::new();
    for (tag, text) in [
        ("capped", TINY.to_string()),
        (
            "unbounded",
            TINY.replace("max_keyframes = 16", "max_keyframes = 0"),
        ),
    ] {
        let cfg = dir.join(format!("{tag}.toml"));
        std::fs::write(&cfg, text).unwrap();
        let out = dir.join(tag);
        ok(run_cmd(&cfg, &seq, &out).output().unwrap());
        let run: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
        assert_eq!(run["frames"], 1000);
        assert_eq!(run["per_frame"].as_array().unwrap().len(), 1000);
        peaks.push(run["peak_rss_mib"].as_f64().unwrap());
    }
    eprintln!(
        "peak RSS over 1000 frames: {:.1} MiB with 16 keyframes kept, {:.1} MiB with all",
        peaks[0], peaks[1]
    );
    assert!(peaks[0] < PEAK_MIB, "peak {:.1} MiB", peaks[0]);
    assert!(
        peaks[1] > peaks[0] + 10.0,
        "the keyframe cap saved nothing: {peaks:?}"
    );
}
