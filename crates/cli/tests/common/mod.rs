//! Helpers shared by the CLI's end-to-end tests.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report
#![allow(dead_code)] // each test binary uses some of the helpers

use std::path::PathBuf;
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
