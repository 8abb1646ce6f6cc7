//! `gsgtrack run` end to end on short synthetic `ho3d` sequences at a small
//! working size: the tracker beats a standing-still baseline by a margin a
//! broken pipeline cannot reach, writes every output, resumes to the same
//! bytes as an uninterrupted run, relocalises after the mask disappears for
//! ten frames, and names what is wrong with bad input.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

mod common;

use std::path::{Path, PathBuf};
use std::process::Output;

use gsgtrack_eval::io::image::write_gray8;

use common::{bin, copy_sequence, ok, synth_ho3d, tmpdir};

/// The small working size and short schedules of the tests (the paper's
/// schedules at 128 x 128 are configs/gsgtrack.toml).
const TEST_CONFIG: &str = r#"
checkpoint_every = 5
# The CPU backend: byte-identical reruns (GPU atomics are not).
renderer = "cpu"
[crop]
size = [64, 64]
[init]
gaussians = 1200
iterations = 150
[tracking]
iterations = 50
[mapping]
iterations = 40
insert_gaussians = 300
"#;

/// A synthetic `ho3d` sequence at 320 x 240 (f = 307): at 160 x 120 the
/// object spans some 30 x 50 noisy pixels and tracking its depth fails.
fn synth(dir: &Path, frames: usize, seed: u64) -> PathBuf {
    synth_ho3d(dir, frames, seed, (320, 240))
}

fn config(dir: &Path) -> PathBuf {
    let p = dir.join("test.toml");
    std::fs::write(&p, TEST_CONFIG).unwrap();
    p
}

fn run(cfg: &Path, seq: &Path, out: &Path, extra: &[&str]) -> Output {
    bin()
        .args(["run", "--quiet", "--config"])
        .arg(cfg)
        .arg("--seq")
        .arg(seq)
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

/// `gsgtrack eval --json` of a prediction folder (ADD/ADD-S AUC up to 10 cm).
fn eval(pred: &Path, seq: &Path, report: &Path) -> serde_json::Value {
    let out = ok(bin()
        .args(["eval", "--json", "--auc-max", "0.1", "--pred"])
        .arg(pred)
        .arg("--gt")
        .arg(seq)
        .arg("--out")
        .arg(report)
        .output()
        .unwrap());
    serde_json::from_slice(&out.stdout).unwrap()
}

fn read_json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

fn frame_names(seq: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(seq.join("rgb"))
        .unwrap()
        .map(|e| {
            e.unwrap()
                .path()
                .file_stem()
                .unwrap()
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    v.sort();
    v
}

#[test]
fn tracks_better_than_standing_still_writes_everything_and_resumes_exactly() {
    let dir = tmpdir("e2e");
    let frames = 24;
    let seq = synth(&dir, frames, 3);
    let cfg = config(&dir);
    let full = dir.join("full");
    let out = ok(run(&cfg, &seq, &full, &[]));
    assert!(String::from_utf8_lossy(&out.stdout).contains(&format!("tracked {frames} frames")));

    // The standing-still baseline: the first frame's true pose everywhere
    // (what a tracker that never moves scores after the first-frame
    // alignment of the evaluation).
    let still = dir.join("still");
    std::fs::create_dir_all(still.join("poses")).unwrap();
    let names = frame_names(&seq);
    for n in &names {
        std::fs::copy(
            seq.join("annotated_poses")
                .join(format!("{}.txt", names[0])),
            still.join("poses").join(format!("{n}.txt")),
        )
        .unwrap();
    }
    let ours = eval(&full, &seq, &dir.join("report"));
    let base = eval(&still, &seq, &dir.join("report-still"));
    let (a, b) = (
        ours["adds_auc"].as_f64().unwrap(),
        base["adds_auc"].as_f64().unwrap(),
    );
    eprintln!(
        "ADD-S AUC@10cm: tracker {a:.1}, standing still {b:.1}; ADD {:.1} vs {:.1}",
        ours["add_auc"], base["add_auc"]
    );
    assert!(
        a > 60.0 && a > b + 20.0,
        "tracker ADD-S AUC {a:.1}, standing still {b:.1}"
    );
    assert!(ours["add_auc"].as_f64().unwrap() > base["add_auc"].as_f64().unwrap() + 15.0);
    assert!(
        ours["psnr"].as_f64().unwrap() > 10.0 && ours["chamfer_cm"].as_f64().unwrap() < 5.0,
        "{ours}"
    );

    // Every output.
    assert_eq!(
        std::fs::read_dir(full.join("poses")).unwrap().count(),
        frames
    );
    assert_eq!(
        std::fs::read_dir(full.join("renders")).unwrap().count(),
        frames
    );
    for f in ["model.ply", "points.ply"] {
        let b = std::fs::read(full.join(f)).unwrap();
        assert!(
            b.starts_with(b"ply\nformat binary_little_endian 1.0\n") && b.len() > 1000,
            "{f}"
        );
    }
    let tum = std::fs::read_to_string(full.join("trajectory_obj_from_cam.tum")).unwrap();
    assert_eq!(tum.lines().filter(|l| !l.starts_with('#')).count(), frames);
    let bop = std::fs::read_to_string(full.join("results_bop.csv")).unwrap();
    assert_eq!(bop.lines().count(), frames + 1);
    let runj = read_json(&full.join("run.json"));
    assert_eq!(runj["per_frame"].as_array().unwrap().len(), frames);
    assert_eq!(runj["per_frame"][0]["status"], "initialised");
    assert!(
        runj["keyframes"].as_u64().unwrap() >= 2,
        "{}",
        runj["keyframes"]
    );
    assert!(
        runj["per_frame"][1]["tracking_iterations"]
            .as_u64()
            .unwrap()
            >= 1
    );
    assert!(
        !full.join("checkpoint.bin").exists(),
        "a finished run keeps no checkpoint"
    );

    // Stop after 10 frames, resume: the same bytes as the uninterrupted run.
    let split = dir.join("split");
    ok(run(&cfg, &seq, &split, &["--frames", "10"]));
    assert!(split.join("checkpoint.bin").is_file());
    assert_eq!(std::fs::read_dir(split.join("poses")).unwrap().count(), 10);
    ok(run(&cfg, &seq, &split, &["--resume"]));
    assert!(!split.join("checkpoint.bin").exists());
    for n in &names {
        let p = format!("poses/{n}.txt");
        assert_eq!(
            std::fs::read_to_string(full.join(&p)).unwrap(),
            std::fs::read_to_string(split.join(&p)).unwrap(),
            "{p} differs after --resume"
        );
    }
    assert!(
        std::fs::read(full.join("model.ply")).unwrap()
            == std::fs::read(split.join("model.ply")).unwrap(),
        "model.ply differs after --resume"
    );
    assert_eq!(read_json(&split.join("run.json"))["resumed_at"], 10);

    // A checkpoint of another configuration is refused.
    ok(run(&cfg, &seq, &split, &["--frames", "6"]));
    let other = dir.join("other.toml");
    std::fs::write(
        &other,
        TEST_CONFIG.replace("iterations = 40", "iterations = 41"),
    )
    .unwrap();
    let out = run(&other, &seq, &split, &["--resume"]);
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("another configuration"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn relocalises_after_the_mask_is_missing_for_ten_frames() {
    let dir = tmpdir("reloc");
    let frames = 26;
    let seq = synth(&dir, frames, 5);
    let names = frame_names(&seq);
    let (w, h) = (320, 240);
    for n in &names[12..22] {
        write_gray8(
            &seq.join("masks").join(format!("{n}.png")),
            w,
            h,
            &vec![0u8; w * h],
        )
        .unwrap();
    }
    let out = dir.join("out");
    ok(run(&config(&dir), &seq, &out, &[]));
    let runj = read_json(&out.join("run.json"));
    let status: Vec<String> = runj["per_frame"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["status"].as_str().unwrap().to_string())
        .collect();
    assert!(status[12..22].iter().all(|s| s == "lost"), "{status:?}");
    assert_eq!(status[22], "relocalised", "{status:?}");
    assert!(status[23..].iter().all(|s| s == "tracked"), "{status:?}");
    assert_eq!(runj["lost"], 10);
    // After recovery the pose is back near the truth (the object rotated
    // some 30 degrees while it was not seen). Relocalisation places the
    // frame against the stored keyframes, so it inherits their errors
    // (on this sequence 10-15 degrees and 2 cm before the mask went
    // missing, with the 2026-12-16 tracking domain): the bounds are 20
    // degrees and 8 cm, and the stale pose's errors must shrink.
    let m = eval(&out, &seq, &dir.join("report"));
    let per = read_json(&dir.join("report/metrics.json"));
    let per = per["per_frame"].as_array().unwrap();
    for f in &per[22..] {
        let r = f["rotation_error_deg"].as_f64().unwrap();
        let t = f["translation_error_m"].as_f64().unwrap();
        assert!(
            r < 20.0 && t < 0.08,
            "frame {}: {r:.1} deg, {:.1} cm after relocalisation ({m})",
            f["frame"],
            100.0 * t
        );
    }
    let lost_err = per[21]["rotation_error_deg"].as_f64().unwrap();
    let back = per[22]["rotation_error_deg"].as_f64().unwrap();
    assert!(
        back < 0.5 * lost_err,
        "relocalised {back:.1} deg, the stale pose {lost_err:.1} deg"
    );
    let lost_t = per[21]["translation_error_m"].as_f64().unwrap();
    let back_t = per[22]["translation_error_m"].as_f64().unwrap();
    assert!(
        back_t < 0.75 * lost_t,
        "relocalised {:.1} cm, the stale pose {:.1} cm",
        100.0 * back_t,
        100.0 * lost_t
    );
    eprintln!("rotation error: {lost_err:.1} deg while lost, {back:.1} deg relocalised");
}

fn stderr_of(out: &Output) -> String {
    assert!(
        !out.status.success(),
        "expected a failure, got stdout {}",
        String::from_utf8_lossy(&out.stdout)
    );
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn bad_inputs_give_clear_errors() {
    let dir = tmpdir("bad");
    let seq = synth(&dir, 3, 1);
    let cfg = config(&dir);
    let names = frame_names(&seq);
    let copy = |tag: &str| -> PathBuf {
        let d = dir.join(tag);
        copy_sequence(&seq, &d);
        d
    };

    // Malformed configuration: the file and the key.
    let bad_cfg = dir.join("bad.toml");
    std::fs::write(&bad_cfg, "[tracking]\nlr = 1\n").unwrap();
    let e = stderr_of(&run(&bad_cfg, &seq, &dir.join("o1"), &[]));
    assert!(e.contains("bad.toml") && e.contains("lr"), "{e}");

    // A missing mask file.
    let s = copy("nomask");
    std::fs::remove_file(s.join("masks").join(format!("{}.png", names[1]))).unwrap();
    let e = stderr_of(&run(&cfg, &s, &dir.join("o2"), &[]));
    assert!(
        e.contains(&format!("masks/{}.png", names[1])) && e.contains("missing"),
        "{e}"
    );

    // An empty mask on the first frame.
    let s = copy("empty0");
    write_gray8(
        &s.join("masks").join(format!("{}.png", names[0])),
        320,
        240,
        &vec![0u8; 320 * 240],
    )
    .unwrap();
    let e = stderr_of(&run(&cfg, &s, &dir.join("o3"), &[]));
    assert!(e.contains("first frame") && e.contains("mask"), "{e}");

    // Frames of different sizes.
    let s = copy("size");
    write_gray8(
        &s.join("rgb").join(format!("{}.png", names[2])),
        80,
        60,
        &vec![100u8; 80 * 60],
    )
    .unwrap();
    let e = stderr_of(&run(&cfg, &s, &dir.join("o4"), &[]));
    assert!(
        e.contains(&format!("rgb/{}.png", names[2])) && e.contains("320"),
        "{e}"
    );

    // Malformed intrinsics.
    let s = copy("camk");
    std::fs::write(s.join("cam_K.txt"), "614 0 319.5\n0 614\n0 0 1\n").unwrap();
    let e = stderr_of(&run(&cfg, &s, &dir.join("o5"), &[]));
    assert!(e.contains("cam_K.txt"), "{e}");

    // No frames at all, an unknown prior, a missing prior folder.
    let s = dir.join("norgb");
    std::fs::create_dir_all(s.join("rgb")).unwrap();
    std::fs::copy(seq.join("cam_K.txt"), s.join("cam_K.txt")).unwrap();
    let e = stderr_of(&run(&cfg, &s, &dir.join("o6"), &[]));
    assert!(e.contains("no .png, .jpg or .jpeg frames"), "{e}");
    let e = stderr_of(&run(&cfg, &seq, &dir.join("o7"), &["--prior", "dust3r"]));
    assert!(e.contains("--prior") && e.contains("dust3r"), "{e}");
    let e = stderr_of(&run(
        &cfg,
        &seq,
        &dir.join("o8"),
        &["--prior", "file:/nonexistent/pairs"],
    ));
    assert!(
        e.contains("/nonexistent/pairs") && e.contains("does not exist"),
        "{e}"
    );
    // A prior folder without the pair the tracker asks for.
    let empty = dir.join("pairs");
    std::fs::create_dir_all(&empty).unwrap();
    let e = stderr_of(&run(
        &cfg,
        &seq,
        &dir.join("o9"),
        &["--prior", &format!("file:{}", empty.display())],
    ));
    assert!(
        e.contains("000000_000000.npz") && e.contains("dust3r_pairs.py"),
        "{e}"
    );
}

/// `tracking.method = "pair_pnp"` (the DUSt3R-like baseline) chains the pose
/// by PnP on the pair prior between consecutive frames: with a noise-free
/// prior the chain stays on the true trajectory without any photometric
/// iteration, and with the reference profile's noise and failures (garbage
/// pairs, symmetry flips, which nothing prunes here) it drifts.
#[test]
fn pair_pnp_chains_consecutive_frames_from_the_prior() {
    let dir = tmpdir("pnp-chain");
    let seq = synth(&dir, 10, 5);
    // TEST_CONFIG's schedule with the baseline's switches.
    let chain = r#"
checkpoint_every = 5
renderer = "cpu"
[crop]
size = [64, 64]
[init]
gaussians = 1200
iterations = 150
[tracking]
method = "pair_pnp"
[graph]
enabled = false
[keyframe]
max_interval = 1
[mapping]
iterations = 40
insert_gaussians = 300
refine_pose = false
"#;
    let clean = r#"
[prior.simulated]
rotation_noise_deg = 0.0
rotation_noise_fraction = 0.0
translation_noise_fraction = 0.0
depth_field_sigma = 0.0
depth_white_sigma = 0.0
garbage_rate = 0.0
flip_rate = 0.0
"#;
    let mut errs = Vec::new();
    for (tag, extra) in [("clean", clean), ("noisy", "")] {
        let cfg = dir.join(format!("{tag}.toml"));
        std::fs::write(&cfg, format!("{chain}{extra}")).unwrap();
        let out = dir.join(tag);
        ok(run(&cfg, &seq, &out, &[]));
        let runj = read_json(&out.join("run.json"));
        let frames = runj["per_frame"].as_array().unwrap();
        assert!(
            frames[1..]
                .iter()
                .all(|f| f["keyframe"] == true && f["tracking_iterations"] == 0),
            "every frame a keyframe, none tracked photometrically"
        );
        let e = eval(&out, &seq, &dir.join(format!("report-{tag}")));
        errs.push(e["mean_rotation_error_deg"].as_f64().unwrap());
        if tag == "clean" {
            assert!(
                e["adds_auc"].as_f64().unwrap() > 90.0,
                "clean prior chain: {e}"
            );
        }
    }
    eprintln!(
        "PnP chain mean rotation error: clean {:.2} deg, noisy {:.2} deg",
        errs[0], errs[1]
    );
    assert!(
        errs[0] < 1.5,
        "clean prior chain rotation error {} deg",
        errs[0]
    );
    assert!(
        errs[1] > errs[0],
        "noise did not make the chain drift: {errs:?}"
    );
}

/// `--renderer wgpu` tracks as `--renderer cpu` does (the backends agree
/// to float rounding, so the poses agree closely but not to the bit), says
/// which adapter it uses, and `--renderer` refuses unknown names. Skipped
/// without a wgpu adapter, except under `CI=true`.
#[test]
fn the_wgpu_backend_tracks_like_the_cpu_backend() {
    let dir = tmpdir("wgpu");
    let frames = 8;
    let seq = synth(&dir, frames, 3);
    let cfg = config(&dir);
    let bad = run(&cfg, &seq, &dir.join("bad"), &["--renderer", "vulkan"]);
    let err = stderr_of(&bad);
    assert!(
        err.contains("unknown renderer 'vulkan': expected cpu, wgpu or auto"),
        "{err}"
    );
    assert!(!dir.join("bad").exists());
    let gpu = run(&cfg, &seq, &dir.join("gpu"), &["--renderer", "wgpu"]);
    if !gpu.status.success() {
        let err = String::from_utf8_lossy(&gpu.stderr);
        assert!(err.contains("no GPU adapter found"), "{err}");
        assert!(
            std::env::var("CI").map_or(true, |v| v != "true"),
            "CI=true but wgpu found no adapter: {err}"
        );
        eprintln!("skipped: {err}");
        return;
    }
    assert!(String::from_utf8_lossy(&gpu.stderr).contains("renderer: wgpu ("));
    ok(run(&cfg, &seq, &dir.join("cpu"), &["--renderer", "cpu"]));
    let name = |d: &str| read_json(&dir.join(d).join("run.json"))["renderer"].clone();
    assert!(name("gpu").as_str().unwrap().starts_with("wgpu ("));
    assert!(name("cpu").as_str().unwrap().starts_with("cpu ("));
    let a = eval(&dir.join("cpu"), &seq, &dir.join("report-cpu"));
    let b = eval(&dir.join("gpu"), &seq, &dir.join("report-gpu"));
    let (ra, rb) = (
        a["mean_rotation_error_deg"].as_f64().unwrap(),
        b["mean_rotation_error_deg"].as_f64().unwrap(),
    );
    eprintln!(
        "cpu: ADD-S {} ADD {} rotation {ra:.3} deg; wgpu: ADD-S {} ADD {} rotation {rb:.3} deg",
        a["adds_auc"], a["add_auc"], b["adds_auc"], b["add_auc"]
    );
    // Both track, and alike. Not closer: lavapipe's float sums vary from
    // run to run, and the tracker's feedback (poses refined with the model,
    // pruning decisions) carries a last-bit difference into every later
    // pose (seen: 2.0 degrees on the CPU, 2.5 to 4.0 on wgpu).
    assert!(ra < 6.0 && rb < 6.0, "rotation error {ra} vs {rb} degrees");
    assert!((ra - rb).abs() < 3.0, "rotation error {ra} vs {rb} degrees");
    let (sa, sb) = (
        a["adds_auc"].as_f64().unwrap(),
        b["adds_auc"].as_f64().unwrap(),
    );
    assert!((sa - sb).abs() < 8.0, "ADD-S AUC {sa} vs {sb}");
}

/// `gsgtrack run --mask FIRST.png`: the later frames' masks are propagated
/// (written to OUT/masks/, their IoU against the sequence's printed); a
/// missing first mask and `--mask` with `--propagate-masks` are refused.
#[test]
fn run_propagates_masks_from_the_first_one() {
    let dir = tmpdir("propagate");
    let seq = synth(&dir, 6, 4);
    let cfg = config(&dir);
    let first = dir.join("first.png");
    std::fs::copy(seq.join("masks/000000.png"), &first).unwrap();
    let out = dir.join("out");
    let o = ok(run(&cfg, &seq, &out, &["--mask", first.to_str().unwrap()]));
    let stdout = String::from_utf8_lossy(&o.stdout);
    let iou: f64 = stdout
        .split("mean IoU ")
        .nth(1)
        .and_then(|t| t.split_whitespace().next())
        .and_then(|t| t.parse().ok())
        .unwrap_or_else(|| panic!("no IoU line in {stdout}"));
    assert!(iou > 0.8, "{stdout}");
    assert!(out.join("masks/000005.png").is_file());
    assert!(
        !out.join("masks/000000.png").exists(),
        "the first mask is given"
    );
    let e = stderr_of(&run(
        &cfg,
        &seq,
        &dir.join("o2"),
        &["--mask", dir.join("none.png").to_str().unwrap()],
    ));
    assert!(e.contains("none.png is missing"), "{e}");
    let e = stderr_of(&run(
        &cfg,
        &seq,
        &dir.join("o3"),
        &["--mask", first.to_str().unwrap(), "--propagate-masks"],
    ));
    assert!(e.contains("cannot be used with"), "{e}");
}
