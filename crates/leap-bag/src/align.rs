//! Time alignment: streams recorded at different rates (360 Hz mocap and F/T, 100 Hz camera,
//! servo feedback) resampled onto one common grid, the form LEAP's dataset rows need (one
//! pose, one wrench, one servo angle per instant).
//!
//! Why these choices:
//! - Poses interpolate on SE(3) (slerp of the rotation, linear translation), never
//!   component-wise on quaternions, which would leave the unit sphere.
//! - Wrenches and servo angles interpolate linearly: at 360 Hz input against a 100 Hz grid the
//!   signal between samples is smooth to well below sensor noise.
//! - A grid instant is only produced when every stream has samples on both sides of it no
//!   farther apart than that stream's maximum gap (default 3 x its median period). A dropout
//!   therefore splits the output into separate runs instead of being bridged by a straight
//!   line that no sensor measured; each gap is reported.
//! - Timestamps are integer nanoseconds until the interpolation fraction, so a 10-minute bag at
//!   epoch time keeps sub-nanosecond grid placement.

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};

/// A value that can be interpolated between two samples.
pub trait Interpolate: Clone {
    /// The value at fraction `u` in [0, 1] of the way from `a` to `b`.
    fn interpolate(a: &Self, b: &Self, u: f64) -> Self;
}

impl Interpolate for f64 {
    fn interpolate(a: &Self, b: &Self, u: f64) -> Self {
        a + (b - a) * u
    }
}

impl Interpolate for [f64; 6] {
    fn interpolate(a: &Self, b: &Self, u: f64) -> Self {
        std::array::from_fn(|i| a[i] + (b[i] - a[i]) * u)
    }
}

impl Interpolate for Isometry3<f64> {
    fn interpolate(a: &Self, b: &Self, u: f64) -> Self {
        let t = a.translation.vector.lerp(&b.translation.vector, u);
        // Slerp takes the shorter arc; `try_slerp` is None only for (nearly) opposite
        // rotations 180 degrees apart, where any path is as good: fall back to nlerp.
        let r = a
            .rotation
            .try_slerp(&b.rotation, u, 1e-9)
            .unwrap_or_else(|| a.rotation.nlerp(&b.rotation, u));
        Isometry3::from_parts(Translation3::from(t), r)
    }
}

/// One stream's samples, time-sorted after [`Series::clean`].
#[derive(Debug, Clone)]
pub struct Series<T> {
    /// Name used in reports: a topic, or a tf edge `parent->child`.
    pub name: String,
    pub t_ns: Vec<i64>,
    pub values: Vec<T>,
}

/// What to do with samples whose time does not increase.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum NonMonotonic {
    /// Sort by timestamp (a bag's log order is not always stamp order).
    #[default]
    Sort,
    /// Keep only samples later than every sample before them.
    Drop,
}

/// Per-stream counts from cleaning and gap detection.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct StreamStats {
    pub name: String,
    /// Samples used after cleaning.
    pub samples: u64,
    /// Samples that arrived earlier than one before them (sorted or dropped, per config).
    pub out_of_order: u64,
    /// Samples dropped because of `non_monotonic = "drop"`.
    pub dropped_out_of_order: u64,
    /// Samples dropped because another had the same timestamp.
    pub duplicate_stamps: u64,
    pub median_period_s: f64,
    /// Longest interval between samples that is interpolated across.
    pub max_gap_s: f64,
    pub gaps: u64,
}

/// An interval in which one stream had no samples for longer than its maximum gap.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Gap {
    pub stream: String,
    /// Last sample before and first sample after the gap, seconds on the output clock
    /// (0 = first grid instant).
    pub from_s: f64,
    pub to_s: f64,
}

impl<T> Series<T> {
    pub fn new(name: impl Into<String>) -> Self {
        Self {
            name: name.into(),
            t_ns: Vec::new(),
            values: Vec::new(),
        }
    }

    pub fn push(&mut self, t_ns: i64, value: T) {
        self.t_ns.push(t_ns);
        self.values.push(value);
    }

    pub fn len(&self) -> usize {
        self.t_ns.len()
    }

    pub fn is_empty(&self) -> bool {
        self.t_ns.is_empty()
    }

    /// Makes time strictly increasing, per `policy`, and returns the counts.
    pub fn clean(&mut self, policy: NonMonotonic) -> StreamStats {
        let mut stats = StreamStats {
            name: self.name.clone(),
            ..Default::default()
        };
        stats.out_of_order = self.t_ns.windows(2).filter(|w| w[1] < w[0]).count() as u64;
        let n = self.t_ns.len();
        let mut pairs: Vec<(i64, T)> = self.t_ns.drain(..).zip(self.values.drain(..)).collect();
        match policy {
            NonMonotonic::Sort => {
                // Stable: equal stamps keep arrival order, and the first of them is kept below.
                pairs.sort_by_key(|p| p.0);
            }
            NonMonotonic::Drop => {
                let mut last = i64::MIN;
                let before = pairs.len();
                pairs.retain(|p| {
                    // Equal stamps are left for the duplicate pass to count.
                    if p.0 >= last {
                        last = p.0;
                        true
                    } else {
                        false
                    }
                });
                stats.dropped_out_of_order = (before - pairs.len()) as u64;
            }
        }
        let mut last = None;
        for (t, v) in pairs {
            if last == Some(t) {
                stats.duplicate_stamps += 1;
                continue;
            }
            last = Some(t);
            self.t_ns.push(t);
            self.values.push(v);
        }
        debug_assert!(self.t_ns.len() <= n);
        stats.samples = self.t_ns.len() as u64;
        stats
    }

    /// Median interval between consecutive samples, in ns (None with fewer than 2 samples).
    pub fn median_period_ns(&self) -> Option<i64> {
        let mut d: Vec<i64> = self.t_ns.windows(2).map(|w| w[1] - w[0]).collect();
        if d.is_empty() {
            return None;
        }
        let mid = d.len() / 2;
        Some(*d.select_nth_unstable(mid).1)
    }
}

/// A resampling cursor over one cleaned series: grid instants must be asked in increasing order.
struct Cursor<'a, T> {
    s: &'a Series<T>,
    max_gap_ns: i64,
    i: usize,
}

impl<'a, T: Interpolate> Cursor<'a, T> {
    fn new(s: &'a Series<T>, max_gap_ns: i64) -> Self {
        Self {
            s,
            max_gap_ns,
            i: 0,
        }
    }

    /// The value at `t`, or None when `t` is outside the series or inside a gap.
    fn at(&mut self, t: i64) -> Option<T> {
        let ts = &self.s.t_ns;
        while self.i + 1 < ts.len() && ts[self.i + 1] < t {
            self.i += 1;
        }
        let (a, b) = (self.i, self.i + 1);
        if b >= ts.len() {
            // A single sample that lands exactly on t still counts.
            return (ts.get(a) == Some(&t)).then(|| self.s.values[a].clone());
        }
        // A grid instant on a sample needs no neighbour, even at the edge of a gap.
        if t == ts[a] {
            return Some(self.s.values[a].clone());
        }
        if t == ts[b] {
            return Some(self.s.values[b].clone());
        }
        if t < ts[a] || t > ts[b] || ts[b] - ts[a] > self.max_gap_ns {
            return None;
        }
        let u = (t - ts[a]) as f64 / (ts[b] - ts[a]) as f64;
        Some(T::interpolate(&self.s.values[a], &self.s.values[b], u))
    }
}

/// Settings of the common grid.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct AlignConfig {
    /// Output rate, Hz.
    pub grid_hz: f64,
    /// A stream's maximum interpolated interval is this times its median period...
    pub max_gap_factor: f64,
    /// ...unless given here explicitly, seconds (applies to every stream).
    pub max_gap_s: Option<f64>,
    /// Runs between gaps shorter than this many grid instants are dropped (and counted).
    pub min_run_samples: usize,
    pub non_monotonic: NonMonotonic,
}

impl Default for AlignConfig {
    fn default() -> Self {
        Self {
            grid_hz: 100.0,
            max_gap_factor: 3.0,
            max_gap_s: None,
            min_run_samples: 2,
            non_monotonic: NonMonotonic::Sort,
        }
    }
}

/// One factor of a pose chain: the pose is the product of its factors, left to right.
#[derive(Debug, Clone)]
pub enum PoseFactor {
    Static(Isometry3<f64>),
    /// Index into [`AlignInput::pose_series`]; `inverse` when the chain walks the edge upward.
    Dynamic {
        series: usize,
        inverse: bool,
    },
}

/// Everything to resample. Series must be cleaned ([`Series::clean`]) first.
pub struct AlignInput<'a> {
    pub pose_series: Vec<&'a Series<Isometry3<f64>>>,
    pub pose_chain: Vec<PoseFactor>,
    pub wrench: &'a Series<[f64; 6]>,
    pub servo: Option<&'a Series<f64>>,
}

/// A run of consecutive grid instants with every stream present.
#[derive(Debug, Clone, Default)]
pub struct AlignedRun {
    pub t_s: Vec<f64>,
    pub poses: Vec<Isometry3<f64>>,
    pub wrenches: Vec<[f64; 6]>,
    pub servo_rad: Option<Vec<f64>>,
}

/// Result of resampling.
#[derive(Debug, Clone, Default)]
pub struct Aligned {
    pub runs: Vec<AlignedRun>,
    /// Absolute time (ns on the bag's clock after offsets) of output t = 0.
    pub t0_ns: i64,
    /// Grid instants inside the common span that were not produced (inside a gap).
    pub grid_instants_in_gaps: u64,
    /// Runs shorter than `min_run_samples`, dropped.
    pub short_runs_dropped: u64,
    pub gaps: Vec<Gap>,
    /// (name, max gap ns) per stream, in the order pose series, wrench, servo.
    pub max_gap_ns: Vec<(String, i64)>,
}

/// Why the streams cannot be aligned at all.
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
pub enum AlignError {
    #[error("stream {stream} has {samples} usable samples; at least 2 are needed to interpolate")]
    TooFewSamples { stream: String, samples: usize },
    #[error("grid rate {0} Hz is not a positive finite number")]
    BadGridRate(f64),
    #[error("the streams never overlap in time: {0}")]
    NoOverlap(String),
    #[error(
        "the common span of {span_s} s at {grid_hz} Hz is {instants} grid instants, more than \
         {MAX_GRID_INSTANTS_PER_SAMPLE} per sample of the densest stream ({samples} samples): \
         the stamps are far apart or wrong (a clock jump?); import the parts separately or lower \
         [time] grid_hz"
    )]
    GridTooLarge {
        span_s: f64,
        grid_hz: f64,
        instants: f64,
        samples: usize,
    },
}

/// Grid instants allowed per sample of the densest pose or wrench stream. Resampling
/// interpolates between samples; far more instants than samples means stamps far apart (a clock
/// jump, a corrupt stamp, a bag of two messages hours apart), and walking or storing such a grid
/// would cost time and memory out of all proportion to the bag (a 7 kB bag once made a 940 MB
/// grid). 50 still allows a 2 Hz stream on the default 100 Hz grid.
pub const MAX_GRID_INSTANTS_PER_SAMPLE: usize = 50;

fn max_gap_for<T>(s: &Series<T>, cfg: &AlignConfig) -> Result<i64, AlignError> {
    let med = s
        .median_period_ns()
        .ok_or_else(|| AlignError::TooFewSamples {
            stream: s.name.clone(),
            samples: s.len(),
        })?;
    Ok(match cfg.max_gap_s {
        Some(g) => (g * 1e9).round() as i64,
        None => (cfg.max_gap_factor * med as f64).round() as i64,
    })
}

fn gaps_of<T>(s: &Series<T>, max_gap_ns: i64, t0: i64) -> Vec<Gap> {
    s.t_ns
        .windows(2)
        .filter(|w| w[1] - w[0] > max_gap_ns)
        .map(|w| Gap {
            stream: s.name.clone(),
            from_s: (w[0] - t0) as f64 / 1e9,
            to_s: (w[1] - t0) as f64 / 1e9,
        })
        .collect()
}

/// Resamples every stream onto the common grid; see the module doc for the rules.
pub fn align(input: &AlignInput<'_>, cfg: &AlignConfig) -> Result<Aligned, AlignError> {
    if !(cfg.grid_hz.is_finite() && cfg.grid_hz > 0.0) {
        return Err(AlignError::BadGridRate(cfg.grid_hz));
    }
    let pose_gaps: Vec<i64> = input
        .pose_series
        .iter()
        .map(|s| max_gap_for(s, cfg))
        .collect::<Result<_, _>>()?;
    let wrench_gap = max_gap_for(input.wrench, cfg)?;
    let servo_gap = input.servo.map(|s| max_gap_for(s, cfg)).transpose()?;

    // Common span: the latest start and earliest end over all streams.
    let mut spans: Vec<(String, i64, i64)> = Vec::new();
    let mut add_span = |name: &str, t: &[i64]| spans.push((name.to_string(), t[0], t[t.len() - 1]));
    for s in &input.pose_series {
        add_span(&s.name, &s.t_ns);
    }
    add_span(&input.wrench.name, &input.wrench.t_ns);
    if let Some(s) = input.servo {
        add_span(&s.name, &s.t_ns);
    }
    let start = spans.iter().map(|s| s.1).max().unwrap_or(0);
    let end = spans.iter().map(|s| s.2).min().unwrap_or(0);
    if start > end {
        let list = spans
            .iter()
            .map(|(n, a, b)| format!("{n} [{a} ns, {b} ns]"))
            .collect::<Vec<_>>()
            .join(", ");
        return Err(AlignError::NoOverlap(list));
    }
    let t0 = start;
    let instants = ((end - start) as f64 * cfg.grid_hz / 1e9).floor() + 1.0;
    let densest = input
        .pose_series
        .iter()
        .map(|s| s.len())
        .chain([input.wrench.len()])
        .max()
        .unwrap_or(0);
    if instants > (MAX_GRID_INSTANTS_PER_SAMPLE * densest) as f64 {
        return Err(AlignError::GridTooLarge {
            span_s: (end - start) as f64 / 1e9,
            grid_hz: cfg.grid_hz,
            instants,
            samples: densest,
        });
    }

    let mut gaps = Vec::new();
    let mut max_gap_ns = Vec::new();
    for (s, g) in input.pose_series.iter().zip(&pose_gaps) {
        gaps.extend(gaps_of(s, *g, t0));
        max_gap_ns.push((s.name.clone(), *g));
    }
    gaps.extend(gaps_of(input.wrench, wrench_gap, t0));
    max_gap_ns.push((input.wrench.name.clone(), wrench_gap));
    if let (Some(s), Some(g)) = (input.servo, servo_gap) {
        gaps.extend(gaps_of(s, g, t0));
        max_gap_ns.push((s.name.clone(), g));
    }

    let mut pose_cursors: Vec<Cursor<'_, Isometry3<f64>>> = input
        .pose_series
        .iter()
        .zip(&pose_gaps)
        .map(|(s, g)| Cursor::new(s, *g))
        .collect();
    let mut wrench_cursor = Cursor::new(input.wrench, wrench_gap);
    let mut servo_cursor = input.servo.zip(servo_gap).map(|(s, g)| Cursor::new(s, g));

    let mut out = Aligned {
        t0_ns: t0,
        gaps,
        max_gap_ns,
        ..Default::default()
    };
    let mut run = AlignedRun::default();
    let new_run = || AlignedRun {
        servo_rad: input.servo.map(|_| Vec::new()),
        ..Default::default()
    };
    run.servo_rad = input.servo.map(|_| Vec::new());
    let close_run = |run: &mut AlignedRun, out: &mut Aligned| {
        if run.t_s.is_empty() {
            return;
        }
        let r = std::mem::replace(run, new_run());
        if r.t_s.len() < cfg.min_run_samples {
            out.short_runs_dropped += 1;
        } else {
            out.runs.push(r);
        }
    };
    let period_ns = 1e9 / cfg.grid_hz;
    let mut dynamic = vec![Isometry3::identity(); pose_cursors.len()];
    for k in 0u64.. {
        let t = t0 + (k as f64 * period_ns).round() as i64;
        if t > end {
            break;
        }
        let mut ok = true;
        for (c, d) in pose_cursors.iter_mut().zip(dynamic.iter_mut()) {
            match c.at(t) {
                Some(p) => *d = p,
                None => ok = false,
            }
        }
        let w = wrench_cursor.at(t);
        let sv = servo_cursor.as_mut().map(|c| c.at(t));
        let (Some(w), true) = (w, ok) else {
            out.grid_instants_in_gaps += 1;
            close_run(&mut run, &mut out);
            continue;
        };
        if matches!(sv, Some(None)) {
            out.grid_instants_in_gaps += 1;
            close_run(&mut run, &mut out);
            continue;
        }
        let mut pose = Isometry3::identity();
        for f in &input.pose_chain {
            pose *= match f {
                PoseFactor::Static(p) => *p,
                PoseFactor::Dynamic { series, inverse } => {
                    let p = dynamic[*series];
                    if *inverse {
                        p.inverse()
                    } else {
                        p
                    }
                }
            };
        }
        // Products of many unit quaternions drift off the unit sphere by rounding.
        pose.rotation = UnitQuaternion::new_normalize(pose.rotation.into_inner());
        run.t_s.push((t - t0) as f64 / 1e9);
        run.poses.push(pose);
        run.wrenches.push(w);
        if let (Some(v), Some(Some(s))) = (run.servo_rad.as_mut(), sv) {
            v.push(s);
        }
    }
    close_run(&mut run, &mut out);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn series<T: Clone>(name: &str, t_ms: &[i64], f: impl Fn(f64) -> T) -> Series<T> {
        let mut s = Series::new(name);
        for &t in t_ms {
            s.push(t * 1_000_000, f(t as f64 * 1e-3));
        }
        s
    }

    fn pose_at(t: f64) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(t, 2.0 * t, 0.1),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.5 * t),
        )
    }

    #[test]
    fn slerp_interpolates_on_the_geodesic() {
        let a = pose_at(0.0);
        let b = pose_at(1.0);
        let m = Isometry3::interpolate(&a, &b, 0.5);
        assert!((m.rotation.angle() - 0.25).abs() < 1e-12);
        assert!((m.translation.vector - Vector3::new(0.5, 1.0, 0.1)).norm() < 1e-12);
    }

    #[test]
    fn resamples_onto_grid_and_splits_at_gap() {
        // 360 Hz-ish (every ~3 ms) pose and wrench over 0..1 s, wrench missing 400..600 ms.
        let t: Vec<i64> = (0..=333).map(|i| i * 3).collect();
        let pose = series("pose", &t, pose_at);
        let tw: Vec<i64> = t
            .iter()
            .copied()
            .filter(|&x| !(400..600).contains(&x))
            .collect();
        let wrench = series("wrench", &tw, |t| [t, -t, 1.0, 0.0, 0.0, 2.0 * t]);
        let input = AlignInput {
            pose_series: vec![&pose],
            pose_chain: vec![PoseFactor::Dynamic {
                series: 0,
                inverse: false,
            }],
            wrench: &wrench,
            servo: None,
        };
        let out = align(&input, &AlignConfig::default()).unwrap();
        assert_eq!(out.runs.len(), 2, "gap must split the output");
        assert_eq!(out.gaps.len(), 1);
        assert_eq!(out.gaps[0].stream, "wrench");
        assert!((out.gaps[0].from_s - 0.399).abs() < 1e-9);
        assert!((out.gaps[0].to_s - 0.600).abs() < 1e-9);
        // Grid 0, 10, ..., 390 ms then 600 .. 990 ms.
        assert_eq!(out.runs[0].t_s.len(), 40);
        assert!((out.runs[1].t_s[0] - 0.600).abs() < 1e-12);
        assert_eq!(*out.runs[1].t_s.last().unwrap(), 0.99);
        assert_eq!(out.grid_instants_in_gaps, 20);
        for run in &out.runs {
            for (i, &ts) in run.t_s.iter().enumerate() {
                // Linear signals are reproduced exactly by linear interpolation.
                assert!((run.wrenches[i][0] - ts).abs() < 1e-12);
                let p = pose_at(ts);
                assert!((run.poses[i].translation.vector - p.translation.vector).norm() < 1e-12);
                assert!(run.poses[i].rotation.angle_to(&p.rotation) < 1e-9);
            }
        }
    }

    #[test]
    fn chain_composes_with_inverse() {
        // world->base static-ish dynamic, world->top dynamic: base->top = inv(W_B) * W_T
        let t: Vec<i64> = (0..=100).collect();
        let wb = Isometry3::from_parts(
            Translation3::new(1.0, 0.0, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 0.3),
        );
        let s_wb = series("world->base", &t, |_| wb);
        let s_wt = series("world->top", &t, |t| wb * pose_at(t));
        let w = series("w", &t, |_| [0.0; 6]);
        let input = AlignInput {
            pose_series: vec![&s_wb, &s_wt],
            pose_chain: vec![
                PoseFactor::Dynamic {
                    series: 0,
                    inverse: true,
                },
                PoseFactor::Dynamic {
                    series: 1,
                    inverse: false,
                },
            ],
            wrench: &w,
            servo: None,
        };
        let out = align(&input, &AlignConfig::default()).unwrap();
        let run = &out.runs[0];
        assert_eq!(run.t_s.len(), 11);
        for (p, &ts) in run.poses.iter().zip(&run.t_s) {
            let e = pose_at(ts);
            assert!((p.translation.vector - e.translation.vector).norm() < 1e-9);
        }
    }

    #[test]
    fn cleaning_sorts_or_drops_and_counts() {
        let mut s = series("x", &[0, 2, 1, 3, 3, 4], |t| t);
        let st = s.clone().clean(NonMonotonic::Sort);
        assert_eq!(
            (st.out_of_order, st.duplicate_stamps, st.samples),
            (1, 1, 5)
        );
        let st = s.clean(NonMonotonic::Drop);
        assert_eq!(st.dropped_out_of_order, 1);
        assert_eq!(st.duplicate_stamps, 1);
        assert_eq!(s.t_ns, vec![0, 2_000_000, 3_000_000, 4_000_000]);
    }

    #[test]
    fn errors_on_no_overlap_and_short_streams() {
        let p = series("p", &[0, 1, 2], pose_at);
        let w = series("w", &[10, 11], |_| [0.0; 6]);
        let chain = vec![PoseFactor::Dynamic {
            series: 0,
            inverse: false,
        }];
        let input = AlignInput {
            pose_series: vec![&p],
            pose_chain: chain.clone(),
            wrench: &w,
            servo: None,
        };
        assert!(matches!(
            align(&input, &AlignConfig::default()),
            Err(AlignError::NoOverlap(_))
        ));
        let w1 = series("w", &[1], |_| [0.0; 6]);
        let input = AlignInput {
            pose_series: vec![&p],
            pose_chain: chain,
            wrench: &w1,
            servo: None,
        };
        assert!(matches!(
            align(&input, &AlignConfig::default()),
            Err(AlignError::TooFewSamples { .. })
        ));
    }
}
