//! The CSV form of the dataset: what people open in a spreadsheet or export
//! from ROS 2, and what the README documents.
//!
//! Header (written in this order; read in any order, by name):
//! `t_s,px_m,py_m,pz_m,qw,qx,qy,qz,fx_n,fy_n,fz_n,tx_nm,ty_nm,tz_nm[,servo_rad],specimen,damage`.
//! Floats are written in Rust's shortest round-trip form (ryu), so a value read
//! back is bit-identical to the value written. `damage` uses the paper's
//! notation and is quoted when it holds commas; it is empty for intact.
//!
//! Reading: all 14 numeric columns and `specimen`, `damage` are required (a
//! missing one is an error naming it; an unlabelled recording would otherwise be
//! taken as intact). `servo_rad` is optional; an empty servo cell means "no
//! servo" for that row. Columns the schema does not know are ignored, so files
//! from other tools with extra channels still load. Numbers may have
//! surrounding spaces. Errors give file, line (header = line 1), column, value.

use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};

use csv::ByteRecord;
use tempfile::NamedTempFile;

use crate::atomic::{persist, temp_beside};
use crate::error::{DataError, Location};
use crate::row::{
    checked_unit_quaternion, pose_from, push_checked, validate_row, Assembler, Row, DAMAGE_COLUMN,
    NUMERIC_COLUMNS, QUATERNION_NORM_TOLERANCE, SERVO_COLUMN, SPECIMEN_COLUMN,
};
use crate::sink::{RowSink, TimeCheck};

const BUFFER_BYTES: usize = 1 << 17;

/// Streaming CSV writer into a temporary file, renamed into place by `finish`.
pub(crate) struct CsvSink {
    path: PathBuf,
    writer: csv::Writer<NamedTempFile>,
    /// Decided by the first row: whether the header has `servo_rad`.
    servo_column: Option<bool>,
    /// The header gets `servo_rad` even if the first row has no servo angle (a writer
    /// that knows all its rows: later segments may have one).
    servo_declared: bool,
    record: ByteRecord,
    rows: u64,
    time: TimeCheck,
}

impl CsvSink {
    pub(crate) fn create(path: &Path) -> Result<CsvSink, DataError> {
        let tmp = temp_beside(path)?;
        let writer = csv::WriterBuilder::new()
            .buffer_capacity(BUFFER_BYTES)
            .from_writer(tmp);
        Ok(CsvSink {
            path: path.to_path_buf(),
            writer,
            servo_column: None,
            servo_declared: false,
            record: ByteRecord::new(),
            rows: 0,
            time: TimeCheck::default(),
        })
    }

    /// A header with `servo_rad` whatever the first row (empty cells where a row has no
    /// servo angle).
    pub(crate) fn with_servo_column(mut self, servo: bool) -> CsvSink {
        self.servo_declared = servo;
        self
    }

    fn csv_err(&self, e: csv::Error) -> DataError {
        csv_error(&self.path, e)
    }
}

impl RowSink for CsvSink {
    fn push(&mut self, row: &Row) -> Result<(), DataError> {
        let location = Location::Row(self.rows + 1);
        let q = validate_row(row, &self.path, location)?;
        self.time.check(row, &self.path, location)?;
        let servo_column = match self.servo_column {
            Some(s) => s,
            None => {
                let s = row.servo_rad.is_some() || self.servo_declared;
                let mut header: Vec<&str> = NUMERIC_COLUMNS.to_vec();
                if s {
                    header.push(SERVO_COLUMN);
                }
                header.extend([SPECIMEN_COLUMN, DAMAGE_COLUMN]);
                self.writer
                    .write_record(&header)
                    .map_err(|e| self.csv_err(e))?;
                self.servo_column = Some(s);
                s
            }
        };
        if row.servo_rad.is_some() && !servo_column {
            return Err(DataError::ServoColumnMissing {
                path: self.path.clone(),
                location,
            });
        }
        let mut buf = ryu::Buffer::new();
        let rec = &mut self.record;
        rec.clear();
        let numbers = std::iter::once(row.t_s)
            .chain(row.p_m)
            .chain(q)
            .chain(row.wrench);
        for v in numbers {
            rec.push_field(buf.format_finite(v).as_bytes());
        }
        if servo_column {
            match row.servo_rad {
                Some(v) => rec.push_field(buf.format_finite(v).as_bytes()),
                None => rec.push_field(b""),
            }
        }
        rec.push_field(row.specimen.as_bytes());
        rec.push_field(row.damage.as_bytes());
        self.writer
            .write_byte_record(&self.record)
            .map_err(|e| csv_error(&self.path, e))?;
        self.rows += 1;
        Ok(())
    }

    fn finish(self: Box<Self>) -> Result<(), DataError> {
        let mut this = *self;
        if this.servo_column.is_none() {
            // No rows: still a valid file with a header.
            let mut header: Vec<&str> = NUMERIC_COLUMNS.to_vec();
            if this.servo_declared {
                header.push(SERVO_COLUMN);
            }
            header.extend([SPECIMEN_COLUMN, DAMAGE_COLUMN]);
            this.writer
                .write_record(&header)
                .map_err(|e| csv_error(&this.path, e))?;
        }
        let path = this.path;
        let tmp = this
            .writer
            .into_inner()
            .map_err(|e| DataError::io(&path, std::io::Error::other(e.to_string())))?;
        persist(tmp, &path)
    }
}

fn csv_error(path: &Path, e: csv::Error) -> DataError {
    let line = e.position().map(|p| p.line());
    let message = e.to_string();
    match e.into_kind() {
        csv::ErrorKind::Io(source) => DataError::io(path, source),
        _ => DataError::Csv {
            path: path.to_path_buf(),
            line,
            message,
        },
    }
}

/// Column positions of the schema in one file's header.
struct Columns {
    numeric: [usize; 14],
    servo: Option<usize>,
    specimen: usize,
    damage: usize,
}

fn locate_columns(path: &Path, header: &ByteRecord) -> Result<Columns, DataError> {
    let names: Vec<String> = header
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let s = String::from_utf8_lossy(f);
            let s = if i == 0 {
                s.trim_start_matches('\u{feff}').to_string()
            } else {
                s.into_owned()
            };
            s.trim().to_string()
        })
        .collect();
    let find = |col: &'static str| -> Result<Option<usize>, DataError> {
        let mut hits = names.iter().enumerate().filter(|(_, n)| n.as_str() == col);
        let first = hits.next().map(|(i, _)| i);
        if hits.next().is_some() {
            return Err(DataError::DuplicateColumn {
                path: path.to_path_buf(),
                column: col.to_string(),
            });
        }
        Ok(first)
    };
    let require = |col: &'static str| -> Result<usize, DataError> {
        find(col)?.ok_or_else(|| DataError::MissingColumn {
            path: path.to_path_buf(),
            column: col,
            header: crate::error::shown_header(&names.join(",")),
        })
    };
    let mut numeric = [0usize; 14];
    for (slot, col) in numeric.iter_mut().zip(NUMERIC_COLUMNS) {
        *slot = require(col)?;
    }
    Ok(Columns {
        numeric,
        servo: find(SERVO_COLUMN)?,
        specimen: require(SPECIMEN_COLUMN)?,
        damage: require(DAMAGE_COLUMN)?,
    })
}

/// Read and validate a whole CSV dataset.
pub(crate) fn read_csv(path: &Path) -> Result<Vec<crate::Segment>, DataError> {
    let file = File::open(path).map_err(|e| DataError::io(path, e))?;
    read_csv_from(BufReader::with_capacity(BUFFER_BYTES, file), path)
}

/// Read from any source; errors name `path`.
pub(crate) fn read_csv_from<R: std::io::Read>(
    r: R,
    path: &Path,
) -> Result<Vec<crate::Segment>, DataError> {
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .flexible(false)
        .buffer_capacity(BUFFER_BYTES)
        .from_reader(r);
    let header = reader
        .byte_headers()
        .map_err(|e| csv_error(path, e))?
        .clone();
    let cols = locate_columns(path, &header)?;
    let mut asm = Assembler::new(path);
    let mut rec = ByteRecord::new();
    loop {
        match reader.read_byte_record(&mut rec) {
            Ok(true) => {}
            Ok(false) => break,
            Err(e) => return Err(csv_error(path, e)),
        }
        let line = rec.position().map(|p| p.line()).unwrap_or(0);
        let location = Location::Line(line);
        let bad = |column: &str, value: &[u8], reason: String| DataError::BadValue {
            path: path.to_path_buf(),
            location,
            column: column.to_string(),
            value: String::from_utf8_lossy(value).into_owned(),
            reason,
        };
        let mut v = [0f64; 14];
        for ((slot, &i), col) in v.iter_mut().zip(&cols.numeric).zip(NUMERIC_COLUMNS) {
            *slot = parse_number(&rec[i]).map_err(|r| bad(col, &rec[i], r))?;
        }
        let servo = match cols.servo {
            Some(i) if !rec[i].iter().all(u8::is_ascii_whitespace) => {
                Some(parse_number(&rec[i]).map_err(|r| bad(SERVO_COLUMN, &rec[i], r))?)
            }
            _ => None,
        };
        let q = checked_unit_quaternion([v[4], v[5], v[6], v[7]]).map_err(|norm| {
            let text: Vec<String> = cols.numeric[4..8]
                .iter()
                .map(|&i| String::from_utf8_lossy(&rec[i]).into_owned())
                .collect();
            DataError::BadValue {
                path: path.to_path_buf(),
                location,
                column: "qw,qx,qy,qz".to_string(),
                value: text.join(","),
                reason: format!(
                    "has norm {norm}, not a unit quaternion (tolerance {QUATERNION_NORM_TOLERANCE})"
                ),
            }
        })?;
        let specimen = std::str::from_utf8(&rec[cols.specimen]).map_err(|_| {
            bad(
                SPECIMEN_COLUMN,
                &rec[cols.specimen],
                "is not UTF-8".to_string(),
            )
        })?;
        let damage = std::str::from_utf8(&rec[cols.damage])
            .map_err(|_| bad(DAMAGE_COLUMN, &rec[cols.damage], "is not UTF-8".to_string()))?;
        let seg = asm.segment_for(specimen, damage, servo.is_some());
        push_checked(
            seg,
            path,
            location,
            v[0],
            pose_from([v[1], v[2], v[3]], q),
            [v[8], v[9], v[10], v[11], v[12], v[13]],
            servo,
        )?;
    }
    Ok(asm.finish())
}

fn parse_number(field: &[u8]) -> Result<f64, String> {
    let text = std::str::from_utf8(field).map_err(|_| "is not UTF-8".to_string())?;
    let text = text.trim();
    if text.is_empty() {
        return Err("is empty, a number is required".to_string());
    }
    let v: f64 = text.parse().map_err(|_| "is not a number".to_string())?;
    if !v.is_finite() {
        return Err("is not finite".to_string());
    }
    Ok(v)
}
