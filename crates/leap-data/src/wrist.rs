//! The wrist dataset: recordings of a parallel mechanism of HSAs (the paper's
//! 6-DoF soft wrist), one row per camera frame.
//!
//! Per row: `t_s`; the platform pose in the base (F/T) frame, `px_m, py_m,
//! pz_m, qw, qx, qy, qz`; one servo angle per HSA slot, `servo0_rad ...
//! servo{N-1}_rad`; the total wrench on the base F/T sensor, `fx_n ... tz_nm`
//! (base frame, torque about the base origin); and per slot the HSA's labels,
//! `hsa{i}_specimen`, `hsa{i}_damage` (paper notation, empty for intact) and
//! `hsa{i}_repairs` (glued links, paper notation). The per-HSA poses LEAP
//! needs are derived from the platform pose and servo angles with the
//! mechanism file; they are never stored twice.
//!
//! Consecutive rows with the same labels form one [`WristSegment`]; time must
//! increase within it. Reading checks what the single-HSA reader checks
//! (numbers finite, quaternions unit to 1e-3, times increasing) and names
//! file, line, column and value; the slot count comes from the header's
//! servo columns, which must be numbered 0..N without gaps. Files are written
//! to a temporary file and renamed into place.

use std::io::Write;
use std::path::Path;

use nalgebra::Isometry3;

use crate::atomic::{persist, temp_beside};
use crate::error::{DataError, Location};
use crate::row::{checked_unit_quaternion, pose_from, pose_parts, QUATERNION_NORM_TOLERANCE};

/// What is known about one HSA of the mechanism during a segment.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct HsaLabel {
    pub specimen: String,
    pub damage: String,
    pub repairs: String,
}

/// Consecutive rows of one wrist with unchanged HSAs.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct WristSegment {
    /// One label per slot.
    pub hsas: Vec<HsaLabel>,
    pub t_s: Vec<f64>,
    pub t_base_platform: Vec<Isometry3<f64>>,
    /// Per row, one angle per slot.
    pub servo_rad: Vec<Vec<f64>>,
    pub base_wrench: Vec<[f64; 6]>,
}

impl WristSegment {
    pub fn len(&self) -> usize {
        self.t_s.len()
    }

    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }

    pub fn slots(&self) -> usize {
        self.hsas.len()
    }
}

const POSE_COLUMNS: [&str; 8] = ["t_s", "px_m", "py_m", "pz_m", "qw", "qx", "qy", "qz"];
const WRENCH_COLUMNS: [&str; 6] = ["fx_n", "fy_n", "fz_n", "tx_nm", "ty_nm", "tz_nm"];

/// The header for `slots` HSAs, in the order written.
pub fn wrist_header(slots: usize) -> Vec<String> {
    let mut h: Vec<String> = POSE_COLUMNS.iter().map(|s| s.to_string()).collect();
    h.extend((0..slots).map(|i| format!("servo{i}_rad")));
    h.extend(WRENCH_COLUMNS.iter().map(|s| s.to_string()));
    for i in 0..slots {
        h.push(format!("hsa{i}_specimen"));
        h.push(format!("hsa{i}_damage"));
        h.push(format!("hsa{i}_repairs"));
    }
    h
}

fn bad_value(
    path: &Path,
    location: Location,
    column: &str,
    value: String,
    reason: String,
) -> DataError {
    DataError::BadValue {
        path: path.to_path_buf(),
        location,
        column: column.to_string(),
        value,
        reason,
    }
}

fn check_segment(path: &Path, k: usize, s: &WristSegment) -> Result<(), DataError> {
    let n = s.t_s.len();
    let mismatch = |what: &str, len: usize| DataError::Csv {
        path: path.to_path_buf(),
        line: None,
        message: format!("wrist segment {k}: {n} times but {len} {what}"),
    };
    if s.t_base_platform.len() != n {
        return Err(mismatch("poses", s.t_base_platform.len()));
    }
    if s.servo_rad.len() != n {
        return Err(mismatch("servo rows", s.servo_rad.len()));
    }
    if s.base_wrench.len() != n {
        return Err(mismatch("wrenches", s.base_wrench.len()));
    }
    Ok(())
}

/// Write wrist segments as CSV (temporary file, renamed into place). All
/// segments must have the same slot count; values are validated as on read.
pub fn write_wrist_csv(path: &Path, segments: &[WristSegment]) -> Result<(), DataError> {
    let slots = segments.first().map(|s| s.slots()).unwrap_or(0);
    let tmp = temp_beside(path)?;
    let mut w = csv::WriterBuilder::new().from_writer(std::io::BufWriter::new(tmp));
    let csv_err = |e: csv::Error| DataError::Csv {
        path: path.to_path_buf(),
        line: None,
        message: e.to_string(),
    };
    w.write_record(wrist_header(slots)).map_err(csv_err)?;
    let mut row_no = 0u64;
    let mut buf = ryu::Buffer::new();
    for (k, s) in segments.iter().enumerate() {
        check_segment(path, k, s)?;
        if s.slots() != slots {
            return Err(DataError::Csv {
                path: path.to_path_buf(),
                line: None,
                message: format!(
                    "wrist segment {k} has {} HSA slots, the first has {slots}",
                    s.slots()
                ),
            });
        }
        let mut previous = f64::NEG_INFINITY;
        for r in 0..s.len() {
            row_no += 1;
            let loc = Location::Row(row_no);
            let (p, q) = pose_parts(&s.t_base_platform[r]);
            if s.servo_rad[r].len() != slots {
                return Err(bad_value(
                    path,
                    loc,
                    "servo*_rad",
                    format!("{:?}", s.servo_rad[r]),
                    format!("has {} angles for {slots} slots", s.servo_rad[r].len()),
                ));
            }
            let mut fields: Vec<String> = Vec::with_capacity(14 + 4 * slots);
            let mut numbers: Vec<(String, f64)> = vec![("t_s".into(), s.t_s[r])];
            numbers.extend(
                POSE_COLUMNS[1..4]
                    .iter()
                    .zip(p)
                    .map(|(c, v)| (c.to_string(), v)),
            );
            numbers.extend(
                POSE_COLUMNS[4..]
                    .iter()
                    .zip(q)
                    .map(|(c, v)| (c.to_string(), v)),
            );
            numbers.extend(
                s.servo_rad[r]
                    .iter()
                    .enumerate()
                    .map(|(i, v)| (format!("servo{i}_rad"), *v)),
            );
            numbers.extend(
                WRENCH_COLUMNS
                    .iter()
                    .zip(s.base_wrench[r])
                    .map(|(c, v)| (c.to_string(), v)),
            );
            for (col, v) in numbers {
                if !v.is_finite() {
                    return Err(bad_value(
                        path,
                        loc,
                        &col,
                        v.to_string(),
                        "is not finite".into(),
                    ));
                }
                fields.push(buf.format(v).to_string());
            }
            if s.t_s[r] <= previous {
                return Err(DataError::NonMonotonicTime {
                    path: path.to_path_buf(),
                    location: loc,
                    t_s: s.t_s[r],
                    previous,
                    specimen: s
                        .hsas
                        .iter()
                        .map(|h| h.specimen.as_str())
                        .collect::<Vec<_>>()
                        .join("+"),
                    damage: s
                        .hsas
                        .iter()
                        .map(|h| h.damage.as_str())
                        .collect::<Vec<_>>()
                        .join(" / "),
                });
            }
            previous = s.t_s[r];
            for h in &s.hsas {
                fields.push(h.specimen.clone());
                fields.push(h.damage.clone());
                fields.push(h.repairs.clone());
            }
            w.write_record(&fields).map_err(csv_err)?;
        }
    }
    let inner = w.into_inner().map_err(|e| DataError::Csv {
        path: path.to_path_buf(),
        line: None,
        message: e.to_string(),
    })?;
    let mut tmp = inner
        .into_inner()
        .map_err(|e| DataError::io(path, e.into_error()))?;
    tmp.flush().map_err(|e| DataError::io(path, e))?;
    persist(tmp, path)
}

fn parse_number(text: &str) -> Result<f64, String> {
    let t = text.trim();
    if t.is_empty() {
        return Err("is empty, a number is required".into());
    }
    let v: f64 = t.parse().map_err(|_| "is not a number".to_string())?;
    if !v.is_finite() {
        return Err("is not finite".into());
    }
    Ok(v)
}

/// Read a wrist CSV file written by [`write_wrist_csv`] (or by a lab's own
/// exporter with the same header; columns may come in any order, unknown
/// columns are ignored).
pub fn read_wrist_csv(path: &Path) -> Result<Vec<WristSegment>, DataError> {
    let file = std::fs::File::open(path).map_err(|e| DataError::io(path, e))?;
    read_wrist_csv_from(std::io::BufReader::new(file), path)
}

/// [`read_wrist_csv`] of a file already in memory (a fuzzer's input), with the
/// same checks; `name` only names the file in errors.
pub fn read_wrist_csv_bytes(bytes: &[u8], name: &Path) -> Result<Vec<WristSegment>, DataError> {
    read_wrist_csv_from(bytes, name)
}

fn read_wrist_csv_from<R: std::io::Read>(
    input: R,
    path: &Path,
) -> Result<Vec<WristSegment>, DataError> {
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .flexible(false)
        .from_reader(input);
    let csv_err = |e: csv::Error| DataError::Csv {
        path: path.to_path_buf(),
        line: e.position().map(|p| p.line()),
        message: e.to_string(),
    };
    let header = reader.headers().map_err(csv_err)?.clone();
    let header_text = crate::error::shown_header(&header.iter().collect::<Vec<_>>().join(","));
    let find = |name: &str| header.iter().position(|h| h.trim() == name);
    let mut slots = 0;
    while find(&format!("servo{slots}_rad")).is_some() {
        slots += 1;
    }
    if slots == 0 {
        return Err(DataError::MissingColumn {
            path: path.to_path_buf(),
            column: "servo0_rad",
            header: header_text,
        });
    }
    let mut numeric_names: Vec<String> = POSE_COLUMNS.iter().map(|s| s.to_string()).collect();
    numeric_names.extend((0..slots).map(|i| format!("servo{i}_rad")));
    numeric_names.extend(WRENCH_COLUMNS.iter().map(|s| s.to_string()));
    let mut label_names = Vec::new();
    for i in 0..slots {
        for what in ["specimen", "damage", "repairs"] {
            label_names.push(format!("hsa{i}_{what}"));
        }
    }
    let mut numeric = Vec::new();
    let mut labels = Vec::new();
    for (names, out) in [(&numeric_names, &mut numeric), (&label_names, &mut labels)] {
        for name in names.iter() {
            match find(name) {
                Some(i) => out.push(i),
                None => {
                    return Err(DataError::Csv {
                        path: path.to_path_buf(),
                        line: Some(1),
                        message: format!(
                            "missing required column `{name}` for {slots} HSA slots (header: {header_text})"
                        ),
                    })
                }
            }
        }
    }
    let mut segments: Vec<WristSegment> = Vec::new();
    let mut rec = csv::StringRecord::new();
    loop {
        match reader.read_record(&mut rec) {
            Ok(true) => {}
            Ok(false) => break,
            Err(e) => return Err(csv_err(e)),
        }
        let line = rec.position().map(|p| p.line()).unwrap_or(0);
        let loc = Location::Line(line);
        let mut v = Vec::with_capacity(numeric.len());
        for (name, &i) in numeric_names.iter().zip(&numeric) {
            v.push(
                parse_number(&rec[i])
                    .map_err(|r| bad_value(path, loc, name, rec[i].to_string(), r))?,
            );
        }
        let q = checked_unit_quaternion([v[4], v[5], v[6], v[7]]).map_err(|norm| {
            bad_value(
                path,
                loc,
                "qw,qx,qy,qz",
                format!("{},{},{},{}", v[4], v[5], v[6], v[7]),
                format!("has norm {norm}, not a unit quaternion (tolerance {QUATERNION_NORM_TOLERANCE})"),
            )
        })?;
        let hsas: Vec<HsaLabel> = (0..slots)
            .map(|i| HsaLabel {
                specimen: rec[labels[3 * i]].to_string(),
                damage: rec[labels[3 * i + 1]].trim().to_string(),
                repairs: rec[labels[3 * i + 2]].trim().to_string(),
            })
            .collect();
        let t = v[0];
        let same = segments.last().map(|s| s.hsas == hsas).unwrap_or(false);
        if !same {
            segments.push(WristSegment {
                hsas,
                ..WristSegment::default()
            });
        }
        let seg = segments.last_mut().expect("pushed above");
        if let Some(&prev) = seg.t_s.last() {
            if t <= prev {
                return Err(DataError::NonMonotonicTime {
                    path: path.to_path_buf(),
                    location: loc,
                    t_s: t,
                    previous: prev,
                    specimen: seg
                        .hsas
                        .iter()
                        .map(|h| h.specimen.as_str())
                        .collect::<Vec<_>>()
                        .join("+"),
                    damage: seg
                        .hsas
                        .iter()
                        .map(|h| h.damage.as_str())
                        .collect::<Vec<_>>()
                        .join(" / "),
                });
            }
        }
        seg.t_s.push(t);
        seg.t_base_platform.push(pose_from([v[1], v[2], v[3]], q));
        seg.servo_rad.push(v[8..8 + slots].to_vec());
        let w = &v[8 + slots..14 + slots];
        seg.base_wrench.push([w[0], w[1], w[2], w[3], w[4], w[5]]);
    }
    Ok(segments)
}
