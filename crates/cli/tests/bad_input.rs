//! The bad-input suite: for each subcommand, inputs users really produce by
//! mistake. Each must exit non-zero with a message naming the file (with
//! its line) or the key and saying what was expected, before any output is
//! written. (More cases of `run` are in track.rs, of `ablate` in
//! ablate.rs, of `eval` in synth_eval.rs, of `solve-g2o` in solve_g2o.rs.)

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

mod common;

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::Output;
use std::sync::OnceLock;

use gsgtrack_eval::io::image::{write_gray8, write_gray16, write_rgb8};

use common::{bin, copy_sequence, mustard, synth_ho3d, tmpdir};

/// One 3-frame sequence (320 x 240) shared by the cases, each of which
/// breaks a copy of it.
fn base() -> &'static Path {
    static SEQ: OnceLock<PathBuf> = OnceLock::new();
    SEQ.get_or_init(|| synth_ho3d(&tmpdir("bad-input-base"), 3, 0, (320, 240)))
}

/// A copy of the base sequence, to break.
fn copy(tag: &str) -> (PathBuf, PathBuf) {
    let dir = tmpdir(tag);
    let d = dir.join("seq");
    copy_sequence(base(), &d);
    (dir, d)
}

const CONFIG: &str = "[crop]\nsize = [64, 64]\n[init]\niterations = 5\n[tracking]\niterations = 2\n[mapping]\niterations = 2\n";

fn config(dir: &Path, text: &str) -> PathBuf {
    let p = dir.join("cfg.toml");
    std::fs::write(&p, text).unwrap();
    p
}

/// Runs `gsgtrack run --quiet EXTRA --seq SEQ --out DIR/out` and returns
/// its stderr, asserting that it failed and left no output folder.
fn run_with_fails(dir: &Path, seq: &Path, extra: &[&OsStr]) -> String {
    let out = dir.join("out");
    let o = bin()
        .args(["run", "--quiet"])
        .args(extra)
        .arg("--seq")
        .arg(seq)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    fails(&o, &out)
}

/// [`run_with_fails`] with the configuration `cfg_text`.
fn run_fails(dir: &Path, seq: &Path, cfg_text: &str) -> String {
    let cfg = config(dir, cfg_text);
    run_with_fails(dir, seq, &["--config".as_ref(), cfg.as_os_str()])
}

fn fails(o: &Output, out: &Path) -> String {
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(
        !o.status.success(),
        "accepted; stdout: {}",
        String::from_utf8_lossy(&o.stdout)
    );
    assert!(err.contains("error: "), "{err}");
    assert!(!out.exists(), "{} was left behind ({err})", out.display());
    err
}

const W: usize = 320;
const H: usize = 240;

#[test]
fn run_refuses_bad_sequences_before_writing_anything() {
    // A missing folder.
    let dir = tmpdir("bad-missing");
    let e = run_fails(&dir, &dir.join("no-such-seq"), CONFIG);
    assert!(
        e.contains("no-such-seq") && e.contains("does not exist"),
        "{e}"
    );

    // A frame that is no image (named .png).
    let (dir, seq) = copy("bad-frame");
    std::fs::write(seq.join("rgb/000001.png"), b"GIF89a not a frame").unwrap();
    let e = run_fails(&dir, &seq, CONFIG);
    assert!(
        e.contains("rgb/000001.png") && e.contains("not a PNG or JPEG"),
        "{e}"
    );

    // An all-ones mask (inverted, or a box around everything) on a later frame.
    let (dir, seq) = copy("bad-ones");
    write_gray8(&seq.join("masks/000002.png"), W, H, &vec![255; W * H]).unwrap();
    let e = run_fails(&dir, &seq, CONFIG);
    assert!(
        e.contains("masks/000002.png") && e.contains("whole image"),
        "{e}"
    );

    // An empty first mask.
    let (dir, seq) = copy("bad-empty");
    write_gray8(&seq.join("masks/000000.png"), W, H, &vec![0; W * H]).unwrap();
    let e = run_fails(&dir, &seq, CONFIG);
    assert!(
        e.contains("masks/000000.png") && e.contains("first frame"),
        "{e}"
    );

    // A mask of another size than its image.
    let (dir, seq) = copy("bad-masksize");
    write_gray8(&seq.join("masks/000001.png"), 160, 120, &vec![0; 160 * 120]).unwrap();
    let e = run_fails(&dir, &seq, CONFIG);
    assert!(
        e.contains("masks/000001.png") && e.contains("160x120") && e.contains("320x240"),
        "{e}"
    );

    // An 8-bit depth map (the simulated prior and the scale need millimetres
    // in 16 bits).
    let (dir, seq) = copy("bad-depth8");
    write_gray8(&seq.join("depth/000000.png"), W, H, &vec![90; W * H]).unwrap();
    let e = run_fails(&dir, &seq, CONFIG);
    assert!(
        e.contains("depth/000000.png") && e.contains("16-bit single-channel"),
        "{e}"
    );

    // Depth as a 16-bit RGB-sized image of the wrong size.
    let (dir, seq) = copy("bad-depthsize");
    write_gray16(&seq.join("depth/000002.png"), 64, 48, &vec![500; 64 * 48]).unwrap();
    let e = run_fails(&dir, &seq, CONFIG);
    assert!(e.contains("depth/000002.png") && e.contains("64x48"), "{e}");

    // A NaN, and a matrix that is not a rotation, in a pose file.
    let (dir, seq) = copy("bad-nan");
    std::fs::write(
        seq.join("annotated_poses/000001.txt"),
        "1 0 0 0\n0 NaN 0 0\n0 0 1 0.5\n0 0 0 1\n",
    )
    .unwrap();
    let e = run_fails(&dir, &seq, CONFIG);
    assert!(
        e.contains("annotated_poses/000001.txt:") && e.contains("finite"),
        "{e}"
    );
    let (dir, seq) = copy("bad-shear");
    std::fs::write(
        seq.join("annotated_poses/000002.txt"),
        "1 0.3 0 0\n0 1 0 0\n0 0 1 0.5\n0 0 0 1\n",
    )
    .unwrap();
    let e = run_fails(&dir, &seq, CONFIG);
    assert!(
        e.contains("annotated_poses/000002.txt:1") && e.contains("not a rotation"),
        "{e}"
    );

    // A negative focal length.
    let (dir, seq) = copy("bad-focal");
    std::fs::write(seq.join("cam_K.txt"), "-614 0 319.5\n0 614 239.5\n0 0 1\n").unwrap();
    let e = run_fails(&dir, &seq, CONFIG);
    assert!(
        e.contains("cam_K.txt:1") && e.contains("focal lengths must be positive"),
        "{e}"
    );

    // A frame that is a broken PNG, and one that is a broken JPEG.
    let (dir, seq) = copy("bad-png");
    let png = std::fs::read(seq.join("rgb/000002.png")).unwrap();
    std::fs::write(seq.join("rgb/000002.png"), &png[..20]).unwrap();
    let e = run_fails(&dir, &seq, CONFIG);
    assert!(
        e.contains("rgb/000002.png") && e.contains("not a readable PNG"),
        "{e}"
    );
    std::fs::write(seq.join("rgb/000002.png"), png).unwrap();
    std::fs::write(
        seq.join("rgb/000001.png"),
        [0xFF, 0xD8, 0xFF, 0xE0, 0, 16, b'J', b'F', b'I', b'F', 0],
    )
    .unwrap();
    let e = run_fails(&dir, &seq, CONFIG);
    assert!(
        e.contains("rgb/000001.png") && e.contains("not a readable JPEG"),
        "{e}"
    );
}

#[test]
fn run_refuses_bad_configurations_naming_the_key() {
    let dir = tmpdir("bad-config");
    let seq = base();
    let e = run_fails(&dir, seq, "[tracking]\nmax_iter = 3\n");
    assert!(
        e.contains("cfg.toml") && e.contains("max_iter") && e.contains("iterations"),
        "{e}"
    );
    let e = run_fails(&dir, seq, "[mapping]\nlr_means = -1.0\n");
    assert!(
        e.contains("cfg.toml") && e.contains("mapping.lr_means must be positive"),
        "{e}"
    );
    let e = run_fails(&dir, seq, "[tracking]\niterations = -3\n");
    assert!(e.contains("cfg.toml") && e.contains("iterations"), "{e}");
    let e = run_fails(&dir, seq, "[crop]\nsize = [8, 8]\n");
    assert!(e.contains("crop.size must be at least 16"), "{e}");
    let e = run_fails(&dir, seq, "[scale]\nsource = \"laser\"\n");
    assert!(e.contains("laser"), "{e}");
    let e = run_fails(&dir, seq, "[tracking\nenabled = true\n");
    assert!(e.contains("cfg.toml") && e.contains("line 1"), "{e}");
    let e = run_fails(&dir, seq, "renderer = \"gpu\"\n");
    assert!(
        e.contains("cfg.toml") && e.contains("gpu") && e.contains("`cpu`, `wgpu`, `auto`"),
        "{e}"
    );
    // --set: unknown keys and bad values are refused by name, without
    // --config too.
    let set_fails = |set: &str| run_with_fails(&dir, seq, &["--set".as_ref(), set.as_ref()]);
    let e = set_fails("tracking.max_iter=3");
    assert!(
        e.contains("--set tracking.max_iter=3") && e.contains("iterations"),
        "{e}"
    );
    let e = set_fails("mapping.lr_means=-1");
    assert!(e.contains("mapping.lr_means must be positive"), "{e}");
    let e = set_fails("renderer=gpu");
    assert!(
        e.contains("--set renderer=gpu") && e.contains("`cpu`, `wgpu`, `auto`"),
        "{e}"
    );
}

/// Grey and 16-bit colour frames are not mistakes the tracker must refuse:
/// they are converted (grey replicated, 16 bits scaled to [0, 1]) and run.
#[test]
fn grey_and_16_bit_frames_are_converted() {
    let (dir, seq) = copy("grey");
    write_gray8(&seq.join("rgb/000001.png"), W, H, &vec![128; W * H]).unwrap();
    write_gray16(&seq.join("rgb/000002.png"), W, H, &vec![30000; W * H]).unwrap();
    // 16-bit masks are masks too.
    write_gray16(
        &seq.join("masks/000002.png"),
        W,
        H,
        &(0..W * H)
            .map(|i| if i % W > 100 && i % W < 200 { 65535 } else { 0 })
            .collect::<Vec<_>>(),
    )
    .unwrap();
    let out = dir.join("out");
    let o = bin()
        .args(["run", "--quiet", "--config"])
        .arg(config(&dir, CONFIG))
        .arg("--seq")
        .arg(&seq)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read_dir(out.join("poses")).unwrap().count(), 3);
}

#[test]
fn eval_refuses_bad_predictions_before_writing_the_report() {
    let seq = base();
    let dir = tmpdir("bad-eval");
    let pred = dir.join("pred");
    std::fs::create_dir_all(pred.join("poses")).unwrap();
    for f in ["000000", "000001", "000002"] {
        std::fs::copy(
            seq.join(format!("annotated_poses/{f}.txt")),
            pred.join(format!("poses/{f}.txt")),
        )
        .unwrap();
    }
    std::fs::write(
        pred.join("poses/000001.txt"),
        "1 0 0 0\n0 1 0 0\n0 0 1 inf\n0 0 0 1\n",
    )
    .unwrap();
    let report = dir.join("report");
    let eval = |pred: &Path| {
        bin()
            .args(["eval", "--pred"])
            .arg(pred)
            .arg("--gt")
            .arg(seq)
            .arg("--model")
            .arg(mustard())
            .arg("--out")
            .arg(&report)
            .output()
            .unwrap()
    };
    let e = fails(&eval(&pred), &report);
    assert!(
        e.contains("poses/000001.txt:") && e.contains("finite"),
        "{e}"
    );
    std::fs::write(pred.join("poses/000001.txt"), "1 0 0\n0 1 0\n").unwrap();
    let e = fails(&eval(&pred), &report);
    assert!(e.contains("poses/000001.txt") && e.contains("16"), "{e}");
    // A prediction folder without poses.
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let e = fails(&eval(&empty), &report);
    assert!(e.contains("poses/"), "{e}");
    // A render of the wrong size.
    std::fs::write(
        pred.join("poses/000001.txt"),
        std::fs::read(seq.join("annotated_poses/000001.txt")).unwrap(),
    )
    .unwrap();
    std::fs::create_dir_all(pred.join("renders")).unwrap();
    write_rgb8(
        &pred.join("renders/000000.png"),
        32,
        24,
        &vec![0.5; 32 * 24 * 3],
    )
    .unwrap();
    let e = fails(&eval(&pred), &report);
    assert!(
        e.contains("renders/000000.png") && e.contains("32x24"),
        "{e}"
    );
}

#[test]
fn solve_g2o_refuses_bad_graphs_without_writing_the_output() {
    let dir = tmpdir("bad-g2o");
    let out = dir.join("out.g2o");
    let solve = |text: &str| {
        let p = dir.join("in.g2o");
        std::fs::write(&p, text).unwrap();
        bin()
            .arg("solve-g2o")
            .arg(&p)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap()
    };
    // An edge to a vertex without a VERTEX line is chained (GTSAM's rule);
    // a FIX of a vertex nothing defines or reaches is not.
    let e = fails(
        &solve("VERTEX_SE2 0 0 0 0\nEDGE_SE2 0 5 1 0 0 1 0 0 1 0 1\nFIX 6\n"),
        &out,
    );
    assert!(e.contains("in.g2o:3") && e.contains("vertex 6"), "{e}");
    let e = fails(
        &solve("VERTEX_SE2 0 0 0 0\nEDGE_SE2 0 5 1 0 0 1 2 0 1 0 1\n"),
        &out,
    );
    assert!(
        e.contains("in.g2o:2") && e.contains("positive definite"),
        "{e}"
    );
    let e = fails(&solve("VERTEX_SE2 0 0 0 nan\n"), &out);
    assert!(e.contains("in.g2o:1"), "{e}");
    let e = fails(&solve("VERTEX_SE3:QUAT 0 0 0 0 0 0 0\n"), &out);
    assert!(e.contains("in.g2o:1"), "{e}");
    let e = fails(&solve("VERTEX_SE2 0 0 0 0\nVERTEX_SE2 0 1 0 0\n"), &out);
    assert!(e.contains("in.g2o:2"), "{e}");
}

#[test]
fn synth_and_demo_refuse_bad_objects_and_parameters() {
    let dir = tmpdir("bad-synth");
    let out = dir.join("seq");
    let synth = |obj: &Path, extra: &[&str]| {
        bin()
            .args(["synth", "--object"])
            .arg(obj)
            .args(extra)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap()
    };
    let e = fails(&synth(&dir.join("no.gltf"), &[]), &out);
    assert!(e.contains("no.gltf"), "{e}");
    let junk = dir.join("junk.gltf");
    std::fs::write(&junk, "{ not json").unwrap();
    let e = fails(&synth(&junk, &[]), &out);
    assert!(e.contains("junk.gltf"), "{e}");
    let e = fails(&synth(&mustard(), &["--preset", "kitchen"]), &out);
    assert!(e.contains("kitchen") && e.contains("ho3d"), "{e}");
    let e = fails(&synth(&mustard(), &["--frames", "0"]), &out);
    assert!(e.contains("frames"), "{e}");
    // demo: the same checks, before its folder is made.
    let demo = dir.join("demo");
    let o = bin()
        .args(["demo", "--frames", "0", "--out"])
        .arg(&demo)
        .output()
        .unwrap();
    let e = fails(&o, &demo);
    assert!(e.contains("frames > 0"), "{e}");
    let o = bin()
        .args(["demo", "--object"])
        .arg(dir.join("none.gltf"))
        .arg("--out")
        .arg(&demo)
        .output()
        .unwrap();
    let e = fails(&o, &demo);
    assert!(e.contains("none.gltf"), "{e}");
}
