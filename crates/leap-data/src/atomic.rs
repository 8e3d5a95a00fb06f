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

/// A temporary file in the directory that will hold `path`; deleted on drop.
pub(crate) fn temp_beside(path: &Path) -> Result<NamedTempFile, DataError> {
    let dir = parent_dir(path);
    std::fs::create_dir_all(&dir).map_err(|e| DataError::io(&dir, e))?;
    tempfile::Builder::new()
        .prefix(".leap-tmp-")
        .tempfile_in(&dir)
        .map_err(|e| DataError::io(&dir, e))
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
