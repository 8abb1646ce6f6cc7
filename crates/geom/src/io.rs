//! Atomic file writes: the bytes go to a temporary sibling of the target
//! (`<name>.tmp`), which is then renamed over it, so a reader (or a run
//! killed mid-write) never sees a half-written file. Every writer of the
//! workspace (PLY, PNG, g2o, JSON, CSV, checkpoints, reports) goes through
//! here.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// The temporary sibling a write to `path` goes through: the file name with
/// `.tmp` appended (`model.ply` -> `model.ply.tmp`).
pub fn temporary_path(path: &Path) -> PathBuf {
    let mut name = path
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    name.push(".tmp");
    path.with_file_name(name)
}

/// Writes `bytes` to `path` atomically. On failure the temporary file is
/// removed and the target is left as it was.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    write_atomic_with(path, |w| w.write_all(bytes))
}

/// Writes to `path` atomically through `fill`, which streams into a
/// buffered writer (for encoders that write as they go). On failure the
/// temporary file is removed and the target is left as it was.
pub fn write_atomic_with(
    path: &Path,
    fill: impl FnOnce(&mut BufWriter<File>) -> std::io::Result<()>,
) -> std::io::Result<()> {
    let tmp = temporary_path(path);
    let result = (|| {
        let mut w = BufWriter::new(File::create(&tmp)?);
        fill(&mut w)?;
        w.flush()?;
        drop(w);
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Removes the temporaries ([`temporary_path`]) that a process killed
/// between its write and its rename left in `dir` (not recursive), and
/// returns how many it removed. The targets themselves are untouched: a
/// kill never leaves one half-written, only a `.tmp` beside it. A missing
/// `dir` removes nothing.
pub fn remove_temporaries(dir: &Path) -> std::io::Result<usize> {
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(0),
        Err(e) => return Err(e),
    };
    let mut removed = 0;
    for entry in entries {
        let entry = entry?;
        let is_temporary = entry
            .file_name()
            .to_str()
            .is_some_and(|n| n.len() > ".tmp".len() && n.ends_with(".tmp"));
        if is_temporary && entry.file_type()?.is_file() {
            std::fs::remove_file(entry.path())?;
            removed += 1;
        }
    }
    Ok(removed)
}
