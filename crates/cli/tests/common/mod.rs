//! Helpers shared by the CLI's end-to-end tests.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use std::path::PathBuf;
use std::process::Command;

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
