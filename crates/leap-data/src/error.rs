//! Errors of reading and writing datasets.
//!
//! A dataset may hold millions of rows from a motion-capture rig; "invalid
//! data" is useless there. Every error names the file and, where one exists,
//! the place in it (CSV line, binary row or byte offset), the column and the
//! offending value, so the user can open the file at that spot.

use std::fmt;
use std::path::PathBuf;

use thiserror::Error;

/// Where in a file something is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Location {
    /// 1-based line of a CSV file, the header being line 1.
    Line(u64),
    /// 1-based data row (binary files, rows pushed to a writer).
    Row(u64),
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Location::Line(n) => write!(f, "line {n}"),
            Location::Row(n) => write!(f, "row {n}"),
        }
    }
}

/// Everything that can go wrong with a dataset file.
#[derive(Debug, Error)]
pub enum DataError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: malformed CSV{}: {message}", line.map(|l| format!(" at line {l}")).unwrap_or_default())]
    Csv {
        path: PathBuf,
        line: Option<u64>,
        message: String,
    },
    #[error("{path}: missing required column `{column}` (header: {header})")]
    MissingColumn {
        path: PathBuf,
        column: &'static str,
        header: String,
    },
    #[error("{path}: column `{column}` appears more than once in the header")]
    DuplicateColumn { path: PathBuf, column: String },
    #[error("{path}: {location}, column `{column}`: value `{value}` {reason}")]
    BadValue {
        path: PathBuf,
        location: Location,
        column: String,
        value: String,
        reason: String,
    },
    #[error(
        "{path}: {location}: t_s {t_s} is not after the previous t_s {previous} of segment \
         (specimen `{specimen}`, damage `{damage}`); time must increase within a segment"
    )]
    NonMonotonicTime {
        path: PathBuf,
        location: Location,
        t_s: f64,
        previous: f64,
        specimen: String,
        damage: String,
    },
    #[error("{path}: corrupt binary dataset at byte {offset}: {message}")]
    Corrupt {
        path: PathBuf,
        offset: u64,
        message: String,
    },
    #[error("{path}: binary dataset version {version} is not supported (this build reads version {supported})")]
    UnsupportedVersion {
        path: PathBuf,
        version: u32,
        supported: u32,
    },
    #[error(
        "{path}: {location}: row has servo_rad but the CSV header was already written without \
         that column (the first row decides; give the first row a servo angle)"
    )]
    ServoColumnMissing { path: PathBuf, location: Location },
    #[error("{path}: no dataset files (.csv or .leapbin) in this directory")]
    EmptyDirectory { path: PathBuf },
}

impl DataError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> DataError {
        DataError::Io {
            path: path.into(),
            source,
        }
    }
}

/// A header line as an error shows it: control characters escaped (a binary file given
/// as CSV must not write raw bytes to the terminal or into a document) and cut at 200
/// characters (its "first line" may be megabytes long).
pub(crate) fn shown_header(header: &str) -> String {
    let escaped: String = header.escape_debug().collect();
    match escaped.char_indices().nth(200) {
        Some((i, _)) => format!("{}... ({} bytes in all)", &escaped[..i], header.len()),
        None => escaped,
    }
}
