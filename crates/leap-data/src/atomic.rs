//! Files that appear whole or not at all.
//!
//! A crash, a full disk or a bad row half-way through a recording must not leave
//! a truncated dataset or report that looks complete. Everything is written to a
//! temporary file in the destination directory (same file system, so the final
//! rename is atomic) and renamed over the destination only when complete.

use std::io::Write;
use std::path::{Path, PathBuf};

use tempfile::NamedTempFile;

use crate::error::DataError;

/// Write `bytes` to `path` atomically (for JSON reports, PNG plots, manifests).
/// Creates missing parent directories.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), DataError> {
    let mut tmp = temp_beside(path)?;
    tmp.write_all(bytes)
        .map_err(|e| DataError::io(tmp.path(), e))?;
    persist(tmp, path)
}

/// Name prefix of the temporaries; the writer's PID follows it.
pub const TEMP_PREFIX: &str = ".leap-tmp-";

/// A temporary file in the directory that will hold `path`; deleted on drop
/// (but not when the process is killed: see [`remove_stale_temporaries`]).
pub(crate) fn temp_beside(path: &Path) -> Result<NamedTempFile, DataError> {
    let dir = parent_dir(path);
    std::fs::create_dir_all(&dir).map_err(|e| DataError::io(&dir, e))?;
    remove_stale_temporaries(&dir);
    tempfile::Builder::new()
        .prefix(&format!("{TEMP_PREFIX}{}-", std::process::id()))
        .tempfile_in(&dir)
        .map_err(|e| DataError::io(&dir, e))
}

/// Removes the temporaries that a writer killed in the middle of a write left
/// in `dir` (`.leap-tmp-PID-*` of a PID that no longer runs), so a recorder
/// killed again and again does not fill its output folder with them. Only on
/// Linux, where `/proc/PID` tells whether the writer still runs; a live
/// writer's files are left alone, and any error leaves the file where it is.
pub fn remove_stale_temporaries(dir: &Path) {
    if !cfg!(target_os = "linux") {
        return;
    }
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let file = entry.file_name();
        let Some(rest) = file.to_str().and_then(|f| f.strip_prefix(TEMP_PREFIX)) else {
            continue;
        };
        let Some(pid) = rest.split('-').next().and_then(|p| p.parse::<u32>().ok()) else {
            continue;
        };
        if pid != std::process::id() && !Path::new(&format!("/proc/{pid}")).exists() {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

/// Flush to disk and rename over `path`.
pub(crate) fn persist(tmp: NamedTempFile, path: &Path) -> Result<(), DataError> {
    tmp.as_file()
        .sync_all()
        .map_err(|e| DataError::io(path, e))?;
    tmp.persist(path)
        .map_err(|e| DataError::io(path, e.error))?;
    Ok(())
}

fn parent_dir(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}
