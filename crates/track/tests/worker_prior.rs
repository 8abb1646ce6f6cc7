//! The worker prior's protocol (`gsgtrack-prior/1`): a run whose pairs come
//! from `scripts/replay_worker.py`, answering with the simulated prior's
//! recorded replies, gives the in-process run's poses bit for bit; a
//! worker that crashes, hangs, refuses or sends a wrong shape stops the
//! run with an error naming the pair. Needs `GSGTRACK_PYTHON` (a Python
//! with numpy; scripts/test.sh sets it).

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

mod common;

use std::path::{Path, PathBuf};
use std::time::Duration;

use gsgtrack_splat::CpuRenderer;
use gsgtrack_track::prior::{PairPrediction, PairPrior, WorkerPrior, encode_reply};
use gsgtrack_track::{TrackError, Tracker, TrackerConfig, View};

fn python() -> Option<std::ffi::OsString> {
    gsgtrack_lie::testing::python_or_skip("numpy")
}

fn small() -> TrackerConfig {
    let mut cfg = TrackerConfig::default();
    cfg.crop.size = [40, 40];
    cfg.init.iterations = 20;
    cfg.tracking.iterations = 4;
    cfg.mapping.iterations = 8;
    cfg.keyframe.max_interval = 2;
    cfg
}

/// A prior that records every reply of `inner` in the protocol's wire
/// form, for the replay worker.
struct Recorder<P> {
    inner: P,
    dir: PathBuf,
    pairs: Vec<(usize, usize)>,
}

impl<P: PairPrior> PairPrior for Recorder<P> {
    fn name(&self) -> String {
        self.inner.name()
    }

    fn infer(&mut self, u: &View, v: &View) -> Result<PairPrediction, TrackError> {
        let p = self.inner.infer(u, v)?;
        let bytes = encode_reply(
            (u.frame, v.frame),
            (u.width(), u.height()),
            (v.width(), v.height()),
            &p,
        );
        std::fs::write(
            self.dir
                .join(format!("{:06}_{:06}.reply", u.frame, v.frame)),
            bytes,
        )
        .unwrap();
        self.pairs.push((u.frame, v.frame));
        Ok(p)
    }
}

fn worker_command(py: &std::ffi::OsStr, dir: &Path, extra: &str) -> String {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scripts/replay_worker.py");
    format!(
        "'{}' '{}' '{}' {extra}",
        py.to_string_lossy(),
        script.display(),
        dir.display()
    )
}

/// The ids of running processes whose command line names `dir` and
/// `flag` (read from /proc; zombies, which have an empty command line,
/// do not count).
#[cfg(target_os = "linux")]
fn processes_naming(dir: &Path, flag: &str) -> Vec<u32> {
    let dir = dir.display().to_string();
    let mut found = Vec::new();
    for entry in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(cmdline) = std::fs::read(entry.path().join("cmdline")) else {
            continue;
        };
        let cmdline = String::from_utf8_lossy(&cmdline).replace('\0', " ");
        if cmdline.contains(&dir) && cmdline.contains(flag) {
            found.push(pid);
        }
    }
    found
}

fn tmpdir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("gsg-worker-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn a_run_through_the_replay_worker_equals_the_in_process_prior() {
    let Some(py) = python() else { return };
    let cfg = small();
    let dir = tmpdir("replay");
    let (frames, prior) = common::mustard(6, 0, true, &cfg);
    let recorder = Recorder {
        inner: prior,
        dir: dir.clone(),
        pairs: Vec::new(),
    };
    let mut tracker = Tracker::new(cfg.clone(), Box::new(recorder), CpuRenderer::new()).unwrap();
    let direct: Vec<_> = frames
        .iter()
        .map(|f| tracker.step(f).unwrap().cam_from_obj)
        .collect();
    let recorded = std::fs::read_dir(&dir).unwrap().count();
    assert!(recorded >= 3, "only {recorded} pairs recorded");

    let worker =
        WorkerPrior::spawn(&worker_command(&py, &dir, ""), Duration::from_secs(60)).unwrap();
    assert!(worker.name().contains("replay of"), "{}", worker.name());
    let mut tracker = Tracker::new(cfg, Box::new(worker), CpuRenderer::new()).unwrap();
    for (f, want) in frames.iter().zip(&direct) {
        let got = tracker.step(f).unwrap().cam_from_obj;
        assert_eq!(got, *want, "frame {}", f.index);
    }
    eprintln!(
        "{recorded} pairs through the worker, {} frames equal",
        frames.len()
    );
}

/// The first pair the tracker asks for, and its two views.
fn first_pair_views() -> (View, View) {
    let cfg = small();
    let (frames, _) = common::mustard(2, 0, true, &cfg);
    let u = View::of(&frames[0], cfg.crop.size, cfg.crop.margin).unwrap();
    let v = View::of(&frames[1], cfg.crop.size, cfg.crop.margin).unwrap();
    (u, v)
}

#[test]
fn worker_failures_name_the_pair() {
    let Some(py) = python() else { return };
    let dir = tmpdir("fail");
    let (u, v) = first_pair_views();
    let ask = |extra: &str, timeout: u64| {
        let mut w = WorkerPrior::spawn(
            &worker_command(&py, &dir, extra),
            Duration::from_secs(timeout),
        )
        .unwrap();
        let e = w.infer(&u, &v).unwrap_err().to_string();
        // A failed worker stays failed: the next call repeats the error.
        assert_eq!(w.infer(&u, &v).unwrap_err().to_string(), e);
        e
    };
    let e = ask("--crash-at 0,1", 60);
    assert!(
        e.contains("pair (0, 1)") && e.contains("exit") && e.contains("crashing on pair (0, 1)"),
        "{e}"
    );
    let e = ask("--hang-at 0,1", 2);
    assert!(
        e.contains("pair (0, 1)") && e.contains("no answer within 2 s"),
        "{e}"
    );
    // Stopping the hung worker stops the Python program that `sh -c`
    // started, not only the shell.
    #[cfg(target_os = "linux")]
    {
        // A killed process leaves /proc a moment after the signal.
        let mut alive = processes_naming(&dir, "--hang-at");
        for _ in 0..100 {
            if alive.is_empty() {
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
            alive = processes_naming(&dir, "--hang-at");
        }
        assert!(alive.is_empty(), "left running: {alive:?}");
    }
    let e = ask("--garbage-at 0,1", 60);
    assert!(
        e.contains("pair (0, 1)") && e.contains("'pts_u' has shape"),
        "{e}"
    );
    let e = ask("--refuse-at 0,1", 60);
    assert!(
        e.contains("pair (0, 1)") && e.contains("could not predict"),
        "{e}"
    );
    // A command that is not a worker: no greeting.
    let e = WorkerPrior::spawn("echo hello", Duration::from_secs(10))
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("greeting") && e.contains("hello"), "{e}");
    let e = WorkerPrior::spawn("exit 7", Duration::from_secs(10))
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("greeting") && e.contains("exit"), "{e}");
}

#[test]
fn the_dust3r_canvas_geometry_and_perspective_crop_hold() {
    // scripts/dust3r_common.py (the worker's and the pair script's) places
    // the crop on DUSt3R's canvas through a perspective crop and samples
    // the pointmaps back; its self-test checks that with numpy alone on a
    // plane seen off-centre: warped, the true points come back; unwarped,
    // they are turned by the crop's rotation.
    let Some(py) = python() else { return };
    let scripts = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scripts");
    let out = std::process::Command::new(&py)
        .arg(scripts.join("dust3r_worker.py"))
        .arg("--self-test")
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success()
            && text.contains("dust3r_common self-test: ok")
            && text.contains("14.0 degree turn"),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // The offline script takes the pairs a missing-pair error names.
    let out = std::process::Command::new(&py)
        .arg(scripts.join("dust3r_pairs.py"))
        .arg("--help")
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success() && text.contains("--pairs"), "{text}");
}
