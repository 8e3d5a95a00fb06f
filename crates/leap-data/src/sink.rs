//! Where rows go: the streaming writer interface the simulator records into.
//!
//! A campaign produces hours of 100 Hz data per specimen, so rows are pushed one
//! at a time and written through a bounded buffer instead of being collected.
//! Writers validate each row exactly as the readers will, so a file that could
//! be written can always be read back, and write to a temporary file that only
//! `finish` renames into place: an error or a dropped writer leaves nothing.

use std::path::{Path, PathBuf};

use crate::error::{DataError, Location};
use crate::row::{validate_row, Assembler, Row, Segment};

/// On-disk form of a dataset.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Format {
    /// Text with a header; see [`crate::csv_io`] docs in the crate root.
    Csv,
    /// `.leapbin`: chunked little-endian columns with checksums, for millions of rows.
    Binary,
}

impl Format {
    /// The file extension without the dot.
    pub fn extension(self) -> &'static str {
        match self {
            Format::Csv => "csv",
            Format::Binary => "leapbin",
        }
    }

    /// Format named by a file's extension (case-insensitive), if any.
    pub fn from_path(path: &Path) -> Option<Format> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "csv" => Some(Format::Csv),
            "leapbin" => Some(Format::Binary),
            _ => None,
        }
    }
}

impl std::str::FromStr for Format {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "csv" => Ok(Format::Csv),
            "binary" | "bin" | "leapbin" => Ok(Format::Binary),
            _ => Err(format!(
                "unknown dataset format `{s}`: expected csv or binary"
            )),
        }
    }
}

impl std::fmt::Display for Format {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Format::Csv => "csv",
            Format::Binary => "binary",
        })
    }
}

/// Destination of recorded rows.
pub trait RowSink {
    /// Validate and append one row (rejects non-finite values, non-unit
    /// quaternions and time that does not increase within a segment).
    fn push(&mut self, row: &Row) -> Result<(), DataError>;
    /// Complete the output (for files: flush, sync, rename into place).
    fn finish(self: Box<Self>) -> Result<(), DataError>;
}

/// A writer for `path` in `format`. Nothing appears at `path` until `finish`
/// succeeds; missing parent directories are created.
pub fn create_writer(path: &Path, format: Format) -> Result<Box<dyn RowSink>, DataError> {
    Ok(match format {
        Format::Csv => Box::new(crate::csv_io::CsvSink::create(path)?),
        Format::Binary => Box::new(crate::binary::BinarySink::create(path)?),
    })
}

/// Write whole segments to a file (convenience over [`create_writer`]).
///
/// A CSV gets the `servo_rad` column when any segment has servo angles, not only when
/// the first does: the reader accepts a file whose first segment has none and a later
/// one has, so this writes back everything the reader reads.
pub fn write_segments(path: &Path, format: Format, segments: &[Segment]) -> Result<(), DataError> {
    let mut w: Box<dyn RowSink> = match format {
        Format::Csv => {
            let servo = segments.iter().any(|s| s.servo_rad.is_some());
            Box::new(crate::csv_io::CsvSink::create(path)?.with_servo_column(servo))
        }
        Format::Binary => create_writer(path, format)?,
    };
    for seg in segments {
        for row in seg.rows() {
            w.push(&row)?;
        }
    }
    w.finish()
}

/// Collects rows into validated segments in memory, for short recordings that
/// go straight to the method. Same checks as the file writers.
#[derive(Debug)]
pub struct MemorySink {
    asm: Assembler<'static>,
    rows: u64,
}

impl Default for MemorySink {
    fn default() -> Self {
        MemorySink {
            asm: Assembler::new(Path::new("<memory>")),
            rows: 0,
        }
    }
}

impl MemorySink {
    pub fn new() -> MemorySink {
        MemorySink::default()
    }

    /// The segments so far, as assembled (not yet split at time gaps).
    pub fn segments(&self) -> &[Segment] {
        self.asm.segments()
    }

    /// Take the segments out, leaving the sink empty; split at time gaps as a
    /// reader of the same rows from a file would ([`crate::split_at_time_gaps`]).
    pub fn take_segments(&mut self) -> Vec<Segment> {
        self.rows = 0;
        std::mem::take(self.asm.segments_mut())
            .into_iter()
            .flat_map(crate::split_at_time_gaps)
            .collect()
    }
}

impl RowSink for MemorySink {
    fn push(&mut self, row: &Row) -> Result<(), DataError> {
        let location = Location::Row(self.rows + 1);
        let q = validate_row(row, Path::new("<memory>"), location)?;
        self.asm.push(row, q, location)?;
        self.rows += 1;
        Ok(())
    }

    fn finish(self: Box<Self>) -> Result<(), DataError> {
        Ok(())
    }
}

/// Tracks the segment key and last time of a writer, so writers refuse rows
/// that the readers would refuse.
#[derive(Debug, Default)]
pub(crate) struct TimeCheck {
    last: Option<(String, String, bool, f64)>,
}

impl TimeCheck {
    pub(crate) fn check(
        &mut self,
        row: &Row,
        path: &Path,
        location: Location,
    ) -> Result<(), DataError> {
        let servo = row.servo_rad.is_some();
        match &mut self.last {
            Some((s, d, sv, t)) if *s == row.specimen && *d == row.damage && *sv == servo => {
                if row.t_s.is_nan() || row.t_s <= *t {
                    return Err(DataError::NonMonotonicTime {
                        path: PathBuf::from(path),
                        location,
                        t_s: row.t_s,
                        previous: *t,
                        specimen: row.specimen.clone(),
                        damage: row.damage.clone(),
                    });
                }
                *t = row.t_s;
            }
            _ => {
                self.last = Some((row.specimen.clone(), row.damage.clone(), servo, row.t_s));
            }
        }
        Ok(())
    }
}
