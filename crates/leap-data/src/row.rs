//! Rows and segments: the two shapes of a dataset.
//!
//! A file is a flat sequence of rows (what sensors produce and what CSV holds);
//! the method wants contiguous recordings of one specimen in one damage state.
//! [`Segment`] is that: consecutive rows with the same specimen, damage and
//! servo-angle presence, stored column-wise so the method can take slices.

use std::path::Path;

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

use crate::error::{DataError, Location};

/// Column names of the numeric part of the schema, in file order.
pub const NUMERIC_COLUMNS: [&str; 14] = [
    "t_s", "px_m", "py_m", "pz_m", "qw", "qx", "qy", "qz", "fx_n", "fy_n", "fz_n", "tx_nm",
    "ty_nm", "tz_nm",
];
/// Optional servo angle column (the wrist twists the HSA's base), after the numeric ones.
pub const SERVO_COLUMN: &str = "servo_rad";
/// Metadata columns, last in the file.
pub const SPECIMEN_COLUMN: &str = "specimen";
pub const DAMAGE_COLUMN: &str = "damage";

/// A quaternion whose norm differs from 1 by more than this is an error, not noise.
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-3;
/// Below this |norm^2 - 1| a quaternion is taken as is, so unit quaternions read
/// back bit-identical; above it (and within the tolerance) it is renormalised.
const QUATERNION_EXACT: f64 = 1e-12;

/// One sample: the pose of the HSA top in the base frame, the wrench at the base
/// in the base frame, and labels.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// Time in s.
    pub t_s: f64,
    /// Position of the top in the base frame, m.
    pub p_m: [f64; 3],
    /// Orientation of the top in the base frame, unit quaternion (w, x, y, z).
    pub q_wxyz: [f64; 4],
    /// `[fx, fy, fz, tx, ty, tz]` in N and N m, at the base, in the base frame.
    pub wrench: [f64; 6],
    /// Servo angle twisting the base, rad, where the setup has one.
    pub servo_rad: Option<f64>,
    /// Which physical (or simulated) HSA.
    pub specimen: String,
    /// Damage state in the paper's notation, empty for intact.
    pub damage: String,
}

impl Row {
    /// The pose as an isometry; the quaternion is used as stored (it is unit
    /// after validation), so no bits change.
    pub fn pose(&self) -> Isometry3<f64> {
        pose_from(self.p_m, self.q_wxyz)
    }

    /// Fill position and orientation from an isometry.
    pub fn set_pose(&mut self, pose: &Isometry3<f64>) {
        let (p, q) = pose_parts(pose);
        self.p_m = p;
        self.q_wxyz = q;
    }
}

/// The pose of position `p_m` and quaternion `q_wxyz` under the schema's rule:
/// within [`QUATERNION_NORM_TOLERANCE`] of unit it is renormalised (bit-exact
/// when already unit), so arrays from other tools (numpy, ROS messages) map to
/// the same isometry as the same numbers read from a file. `Err(norm)` otherwise.
pub fn checked_pose(p_m: [f64; 3], q_wxyz: [f64; 4]) -> Result<Isometry3<f64>, f64> {
    checked_unit_quaternion(q_wxyz).map(|q| pose_from(p_m, q))
}

pub(crate) fn pose_from(p: [f64; 3], q: [f64; 4]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(p[0], p[1], p[2]),
        UnitQuaternion::new_unchecked(Quaternion::new(q[0], q[1], q[2], q[3])),
    )
}

pub(crate) fn pose_parts(pose: &Isometry3<f64>) -> ([f64; 3], [f64; 4]) {
    let t = &pose.translation.vector;
    let q = pose.rotation.quaternion();
    ([t.x, t.y, t.z], [q.w, q.i, q.j, q.k])
}

/// Contiguous data of one specimen in one damage state, column-wise.
#[derive(Clone, Debug, PartialEq)]
pub struct Segment {
    pub specimen: String,
    pub damage: String,
    pub t_s: Vec<f64>,
    pub poses: Vec<Isometry3<f64>>,
    pub wrenches: Vec<[f64; 6]>,
    /// Present for every row of the segment or for none.
    pub servo_rad: Option<Vec<f64>>,
}

impl Segment {
    /// An empty segment; `with_servo` fixes whether its rows carry a servo angle.
    pub fn new(
        specimen: impl Into<String>,
        damage: impl Into<String>,
        with_servo: bool,
    ) -> Segment {
        Segment {
            specimen: specimen.into(),
            damage: damage.into(),
            t_s: Vec::new(),
            poses: Vec::new(),
            wrenches: Vec::new(),
            servo_rad: with_servo.then(Vec::new),
        }
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t_s.len()
    }

    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }

    /// Duration from first to last sample, s (0 for fewer than two samples).
    pub fn duration_s(&self) -> f64 {
        match (self.t_s.first(), self.t_s.last()) {
            (Some(a), Some(b)) => b - a,
            _ => 0.0,
        }
    }

    /// Row `i` as a [`Row`].
    pub fn row(&self, i: usize) -> Option<Row> {
        let (p_m, q_wxyz) = pose_parts(self.poses.get(i)?);
        Some(Row {
            t_s: self.t_s[i],
            p_m,
            q_wxyz,
            wrench: self.wrenches[i],
            servo_rad: self.servo_rad.as_ref().map(|s| s[i]),
            specimen: self.specimen.clone(),
            damage: self.damage.clone(),
        })
    }

    /// The rows back, in order.
    pub fn rows(&self) -> impl Iterator<Item = Row> + '_ {
        (0..self.len()).filter_map(move |i| self.row(i))
    }

    /// Whether `row` belongs to this segment (same specimen, damage and servo presence).
    pub fn accepts(&self, row: &Row) -> bool {
        self.specimen == row.specimen
            && self.damage == row.damage
            && self.servo_rad.is_some() == row.servo_rad.is_some()
    }

    /// Append a sample without checks; use [`segments_from_rows`] or a reader
    /// for validated data.
    pub fn push_unchecked(&mut self, row: &Row) {
        self.t_s.push(row.t_s);
        self.poses.push(row.pose());
        self.wrenches.push(row.wrench);
        if let (Some(s), Some(v)) = (self.servo_rad.as_mut(), row.servo_rad) {
            s.push(v);
        }
    }

    /// The servo angles, or zeros where the setup has none (a single HSA on a
    /// fixed base has servo angle 0).
    pub fn servo_or_zero(&self) -> Vec<f64> {
        self.servo_rad
            .clone()
            .unwrap_or_else(|| vec![0.0; self.len()])
    }
}

/// Validate rows and group consecutive ones into segments, as a reader of a file
/// holding these rows would (split at time gaps included).
pub fn segments_from_rows<'a, I>(rows: I) -> Result<Vec<Segment>, DataError>
where
    I: IntoIterator<Item = &'a Row>,
{
    let mut asm = Assembler::new(Path::new("<rows>"));
    for (i, row) in rows.into_iter().enumerate() {
        let location = Location::Row(i as u64 + 1);
        let q = validate_row(row, Path::new("<rows>"), location)?;
        asm.push(row, q, location)?;
    }
    Ok(asm.finish())
}

/// Check one row's numbers and return its quaternion, normalised; shared by
/// writers and readers so that whatever can be written reads back identically.
pub(crate) fn validate_row(
    row: &Row,
    path: &Path,
    location: Location,
) -> Result<[f64; 4], DataError> {
    let bad = |column: &str, value: f64, reason: &str| DataError::BadValue {
        path: path.to_path_buf(),
        location,
        column: column.to_string(),
        value: value.to_string(),
        reason: reason.to_string(),
    };
    let numbers = std::iter::once(row.t_s)
        .chain(row.p_m)
        .chain(row.q_wxyz)
        .chain(row.wrench);
    for (value, column) in numbers.zip(NUMERIC_COLUMNS) {
        if !value.is_finite() {
            return Err(bad(column, value, "is not finite"));
        }
    }
    if let Some(s) = row.servo_rad {
        if !s.is_finite() {
            return Err(bad(SERVO_COLUMN, s, "is not finite"));
        }
    }
    checked_unit_quaternion(row.q_wxyz).map_err(|norm| DataError::BadValue {
        path: path.to_path_buf(),
        location,
        column: "qw,qx,qy,qz".to_string(),
        value: format!(
            "({}, {}, {}, {})",
            row.q_wxyz[0], row.q_wxyz[1], row.q_wxyz[2], row.q_wxyz[3]
        ),
        reason: format!(
            "has norm {norm}, not a unit quaternion (tolerance {QUATERNION_NORM_TOLERANCE})"
        ),
    })
}

/// The quaternion, renormalised if needed; `Err(norm)` when it is too far from unit.
pub(crate) fn checked_unit_quaternion(q: [f64; 4]) -> Result<[f64; 4], f64> {
    let n2 = q.iter().map(|v| v * v).sum::<f64>();
    let norm = n2.sqrt();
    if norm.is_nan() || (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
        return Err(norm);
    }
    if (n2 - 1.0).abs() <= QUATERNION_EXACT {
        return Ok(q);
    }
    Ok(q.map(|v| v / norm))
}

/// Groups validated rows into segments and enforces increasing time within each.
#[derive(Debug)]
pub(crate) struct Assembler<'p> {
    path: &'p Path,
    segments: Vec<Segment>,
}

impl<'p> Assembler<'p> {
    pub(crate) fn new(path: &'p Path) -> Self {
        Assembler {
            path,
            segments: Vec::new(),
        }
    }

    /// Open a new segment unless the last one has this key; returns it.
    pub(crate) fn segment_for(
        &mut self,
        specimen: &str,
        damage: &str,
        with_servo: bool,
    ) -> &mut Segment {
        let same = self.segments.last().is_some_and(|s| {
            s.specimen == specimen && s.damage == damage && s.servo_rad.is_some() == with_servo
        });
        if !same {
            self.segments
                .push(Segment::new(specimen, damage, with_servo));
        }
        self.segments.last_mut().expect("just ensured a segment")
    }

    /// Append a validated row whose normalised quaternion is `q`.
    pub(crate) fn push(
        &mut self,
        row: &Row,
        q: [f64; 4],
        location: Location,
    ) -> Result<(), DataError> {
        let path = self.path;
        let seg = self.segment_for(&row.specimen, &row.damage, row.servo_rad.is_some());
        push_checked(
            seg,
            path,
            location,
            row.t_s,
            pose_from(row.p_m, q),
            row.wrench,
            row.servo_rad,
        )
    }

    pub(crate) fn segments(&self) -> &[Segment] {
        &self.segments
    }

    pub(crate) fn segments_mut(&mut self) -> &mut Vec<Segment> {
        &mut self.segments
    }

    /// The segments, each split at its time gaps (see [`split_at_time_gaps`]).
    pub(crate) fn finish(self) -> Vec<Segment> {
        self.segments
            .into_iter()
            .flat_map(split_at_time_gaps)
            .collect()
    }
}

/// A step in time longer than this many median sample periods of its segment
/// splits the segment: training batches and the adaptation window treat the
/// rows of a segment as evenly sampled, and a dropout (a paused recording, a
/// corrupt stretch of a bag skipped on import) would otherwise join two motions
/// that never met.
pub const TIME_GAP_FACTOR: f64 = 5.0;

/// `seg` split wherever consecutive samples are more than [`TIME_GAP_FACTOR`]
/// times its median sample period apart (the lower median of its steps, so a
/// single gap cannot raise the reference). Segments of fewer than three samples
/// have no reliable period and stay whole; the pieces keep specimen, damage and
/// servo presence.
pub fn split_at_time_gaps(seg: Segment) -> Vec<Segment> {
    let n = seg.len();
    if n < 3 {
        return vec![seg];
    }
    let mut steps: Vec<f64> = seg.t_s.windows(2).map(|w| w[1] - w[0]).collect();
    steps.sort_by(f64::total_cmp);
    let limit = TIME_GAP_FACTOR * steps[(steps.len() - 1) / 2];
    let cuts: Vec<usize> = (1..n)
        .filter(|&i| seg.t_s[i] - seg.t_s[i - 1] > limit)
        .collect();
    if cuts.is_empty() {
        return vec![seg];
    }
    let mut out = Vec::with_capacity(cuts.len() + 1);
    let bounds = std::iter::once(0).chain(cuts).chain(std::iter::once(n));
    let bounds: Vec<usize> = bounds.collect();
    for w in bounds.windows(2) {
        let (a, b) = (w[0], w[1]);
        out.push(Segment {
            specimen: seg.specimen.clone(),
            damage: seg.damage.clone(),
            t_s: seg.t_s[a..b].to_vec(),
            poses: seg.poses[a..b].to_vec(),
            wrenches: seg.wrenches[a..b].to_vec(),
            servo_rad: seg.servo_rad.as_ref().map(|s| s[a..b].to_vec()),
        });
    }
    out
}

/// Append one sample to `seg`, requiring time to increase.
pub(crate) fn push_checked(
    seg: &mut Segment,
    path: &Path,
    location: Location,
    t_s: f64,
    pose: Isometry3<f64>,
    wrench: [f64; 6],
    servo: Option<f64>,
) -> Result<(), DataError> {
    if let Some(&previous) = seg.t_s.last() {
        if t_s.is_nan() || t_s <= previous {
            return Err(DataError::NonMonotonicTime {
                path: path.to_path_buf(),
                location,
                t_s,
                previous,
                specimen: seg.specimen.clone(),
                damage: seg.damage.clone(),
            });
        }
    }
    seg.t_s.push(t_s);
    seg.poses.push(pose);
    seg.wrenches.push(wrench);
    if let (Some(s), Some(v)) = (seg.servo_rad.as_mut(), servo) {
        s.push(v);
    }
    Ok(())
}
