//! The LEAP dataset schema: poses and wrenches of HSAs, labelled with specimen
//! and damage, in CSV and in a compact binary form.
//!
//! Everything that enters or leaves the method as data passes through here:
//! simulator recordings, campaigns, real recordings exported from ROS 2. One
//! schema for all keeps real and simulated data on the same pipeline.
//!
//! # Schema
//! Per row: `t_s` (s); the pose of the HSA top in the base frame as position
//! `px_m, py_m, pz_m` (m) and unit quaternion `qw, qx, qy, qz`; the wrench the
//! HSA exerts on its base, in the base frame, torque about the base origin,
//! `fx_n, fy_n, fz_n` (N), `tx_nm, ty_nm, tz_nm` (N m); optionally `servo_rad`
//! (rad, the wrist's servo twisting the base); and the labels `specimen` and
//! `damage` (the paper's notation, e.g. `VC A1, HC B3`; empty for intact).
//!
//! Consecutive rows with the same specimen, damage and servo presence form one
//! [`Segment`]; time must strictly increase within a segment. A time step more
//! than [`TIME_GAP_FACTOR`] (5) times the segment's median sample period splits
//! it into separate segments on read ([`split_at_time_gaps`]), because the
//! method assumes even sampling within a segment.
//!
//! # Validation (on read and on write, identically)
//! Non-finite numbers, unparseable numbers and quaternions whose norm is off by
//! more than 1e-3 are errors naming the file, line or row, column and value.
//! Quaternions within the tolerance are renormalised, unless already unit to
//! 1e-12 in squared norm, which keeps stored values bit-identical on read-back.
//! Physical plausibility (poses an HSA cannot reach) is the HSA model's business.
//!
//! # Files
//! * CSV (`.csv`): see [`csv_io`] for the exact header and reading rules.
//! * Binary (`.leapbin`): see [`binary`] for the layout. Reads back bit-identical
//!   to what was written and identical to the CSV of the same rows.
//!
//! * Wrist recordings (a platform pose, one servo angle per HSA, the base
//!   wrench, per-HSA labels): see [`wrist`].
//!
//! Writers ([`create_writer`], [`write_atomic`]) write to a temporary file in
//! the destination directory and rename it into place when complete.

pub mod atomic;
pub mod binary;
pub mod csv_io;
pub mod error;
pub mod row;
pub mod sink;
pub mod text;
pub mod wrist;

use std::io::Read;
use std::path::{Path, PathBuf};

pub use atomic::write_atomic;
pub use error::{DataError, Location};
pub use row::{
    checked_pose, segments_from_rows, split_at_time_gaps, Row, Segment, DAMAGE_COLUMN,
    NUMERIC_COLUMNS, QUATERNION_NORM_TOLERANCE, SERVO_COLUMN, SPECIMEN_COLUMN, TIME_GAP_FACTOR,
};
pub use sink::{create_writer, write_segments, Format, MemorySink, RowSink};
pub use text::read_text_capped;

/// Read one dataset file: `.csv` or `.leapbin` by extension; any other name by
/// its first bytes (binary magic, else CSV).
pub fn read_dataset(path: &Path) -> Result<Vec<Segment>, DataError> {
    let format = match Format::from_path(path) {
        Some(f) => f,
        None => sniff(path)?,
    };
    match format {
        Format::Csv => csv_io::read_csv(path),
        Format::Binary => binary::read_binary(path),
    }
}

/// [`read_dataset`] of a file already in memory (a fuzzer's input, an upload):
/// the same validation and segments; the format is told by the magic bytes, and
/// `name` only names the file in errors.
pub fn read_dataset_bytes(bytes: &[u8], name: &Path) -> Result<Vec<Segment>, DataError> {
    if binary::has_magic(bytes) {
        binary::read_binary_from(bytes, bytes.len() as u64, name)
    } else {
        csv_io::read_csv_from(bytes, name)
    }
}

fn sniff(path: &Path) -> Result<Format, DataError> {
    let mut head = [0u8; 8];
    let mut f = std::fs::File::open(path).map_err(|e| DataError::io(path, e))?;
    let mut got = 0;
    while got < head.len() {
        let n = f
            .read(&mut head[got..])
            .map_err(|e| DataError::io(path, e))?;
        if n == 0 {
            break;
        }
        got += n;
    }
    Ok(if binary::has_magic(&head[..got]) {
        Format::Binary
    } else {
        Format::Csv
    })
}

/// The dataset files (`.csv`, `.leapbin`) directly inside `dir`, sorted by name
/// so that the order (and everything computed from it) is deterministic.
pub fn dataset_files(dir: &Path) -> Result<Vec<PathBuf>, DataError> {
    let entries = std::fs::read_dir(dir).map_err(|e| DataError::io(dir, e))?;
    let mut files = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| DataError::io(dir, e))?;
        let path = entry.path();
        if path.is_file() && Format::from_path(&path).is_some() {
            files.push(path);
        }
    }
    files.sort();
    Ok(files)
}

/// Read every dataset file directly inside `dir` (not recursive), in name
/// order. A directory without any is an error: it is almost always a wrong path.
pub fn read_dir(dir: &Path) -> Result<Vec<Segment>, DataError> {
    let files = dataset_files(dir)?;
    if files.is_empty() {
        return Err(DataError::EmptyDirectory {
            path: dir.to_path_buf(),
        });
    }
    let mut out = Vec::new();
    for f in files {
        out.extend(read_dataset(&f)?);
    }
    Ok(out)
}
