//! Helpers shared by the CLI's end-to-end tests.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report
#![allow(dead_code)] // each test binary uses some of the helpers

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The `gsgtrack` binary under test.
pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_gsgtrack"))
}

/// A fresh, empty temporary folder for this test process and `tag`.
pub fn tmpdir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("gsg-cli-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `out`, after asserting that the command succeeded (its stdout and stderr
/// are the failure message).
pub fn ok(out: Output) -> Output {
    assert!(
        out.status.success(),
        "stdout: {}\nstderr: {}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// The shipped mustard bottle (glTF).
pub fn mustard() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/ycb/006_mustard_bottle_textured.gltf")
}

/// `gsgtrack synth` of an `ho3d` sequence of the mustard bottle into
/// `dir/seq`: `frames` frames of `width x height` (f = 614 scaled with the
/// width) from `seed`.
pub fn synth_ho3d(
    dir: &Path,
    frames: usize,
    seed: u64,
    (width, height): (usize, usize),
) -> PathBuf {
    let seq = dir.join("seq");
    ok(bin()
        .args(["synth", "--preset", "ho3d"])
        .args(["--frames", &frames.to_string(), "--seed", &seed.to_string()])
        .args([
            "--width",
            &width.to_string(),
            "--height",
            &height.to_string(),
        ])
        .arg("--object")
        .arg(mustard())
        .arg("--out")
        .arg(&seq)
        .output()
        .unwrap());
    seq
}

/// Copies a sequence folder (rgb/, masks/, depth/, annotated_poses/,
/// cam_K.txt) from `src` to `dst`, for a test to break the copy.
pub fn copy_sequence(src: &Path, dst: &Path) {
    for sub in ["rgb", "masks", "depth", "annotated_poses"] {
        std::fs::create_dir_all(dst.join(sub)).unwrap();
        for e in std::fs::read_dir(src.join(sub)).unwrap() {
            let p = e.unwrap().path();
            std::fs::copy(&p, dst.join(sub).join(p.file_name().unwrap())).unwrap();
        }
    }
    std::fs::copy(src.join("cam_K.txt"), dst.join("cam_K.txt")).unwrap();
}
