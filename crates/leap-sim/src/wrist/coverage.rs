//! Do the wrist's per-HSA inputs fall inside what a single-HSA model was
//! trained on? LEAP's networks are fitted on single-HSA campaigns; a wrist
//! HSA posed outside that campaign's range is extrapolation, and the study
//! should say so rather than hide it.
//!
//! A pose is summarised by four features in its base frame: length (z of the
//! top), lateral offset of the top, tilt of the top's axis, and twist about
//! the axis (swing-twist). The twist is also given signed by handedness
//! ("handed twist": positive extends), because the single-HSA campaign is
//! counter-clockwise and the paper's wrist is all clockwise: the same lattice
//! motion then has opposite raw twist.

// Fixed-size per-axis arrays (6 pose axes, 4 features) read clearest with
// index loops.
#![allow(clippy::needless_range_loop)]

use nalgebra::{Isometry3, Vector3};
use serde::{Deserialize, Serialize};

/// Names of [`pose_features`], in order.
pub const FEATURE_NAMES: [&str; 4] = ["length_m", "lateral_m", "tilt_rad", "twist_rad"];

/// Length, lateral offset, tilt and twist of a top pose in its base frame.
pub fn pose_features(t: &Isometry3<f64>) -> [f64; 4] {
    let p = t.translation.vector;
    let axis = t.rotation * Vector3::z();
    let tilt = axis.z.clamp(-1.0, 1.0).acos();
    let q = t.rotation.quaternion();
    let twist = if q.w == 0.0 && q.k == 0.0 {
        0.0
    } else {
        let a = 2.0 * q.k.atan2(q.w);
        (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
    };
    [p.z, p.xy().norm(), tilt, twist]
}

/// Per-feature range `[lo, hi]` of a set of poses (between two quantiles).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FeatureRange {
    pub lo: [f64; 4],
    pub hi: [f64; 4],
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i]
}

impl FeatureRange {
    /// The `[q, 1-q]` quantile range of each feature; `twist_sign` multiplies
    /// the twist (pass the handedness sign for handed twist, 1 for raw).
    pub fn of(poses: &[Isometry3<f64>], q: f64, twist_sign: f64) -> FeatureRange {
        let mut cols: [Vec<f64>; 4] = Default::default();
        for t in poses {
            let mut f = pose_features(t);
            f[3] *= twist_sign;
            for k in 0..4 {
                cols[k].push(f[k]);
            }
        }
        let mut lo = [0.0; 4];
        let mut hi = [0.0; 4];
        for k in 0..4 {
            cols[k].sort_by(f64::total_cmp);
            lo[k] = quantile(&cols[k], q);
            hi[k] = quantile(&cols[k], 1.0 - q);
        }
        FeatureRange { lo, hi }
    }
}

/// Fraction of poses inside `range`, per feature and all four at once.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Coverage {
    pub per_feature: [f64; 4],
    pub all: f64,
    /// The poses' own range (same quantiles as the reference's).
    pub observed: FeatureRange,
}

/// How much of `poses` lies inside `reference` (twist scaled by `twist_sign`).
pub fn coverage(
    reference: &FeatureRange,
    poses: &[Isometry3<f64>],
    twist_sign: f64,
    q: f64,
) -> Coverage {
    let mut inside = [0usize; 4];
    let mut all = 0usize;
    for t in poses {
        let mut f = pose_features(t);
        f[3] *= twist_sign;
        let mut ok = true;
        for k in 0..4 {
            if f[k] >= reference.lo[k] && f[k] <= reference.hi[k] {
                inside[k] += 1;
            } else {
                ok = false;
            }
        }
        if ok {
            all += 1;
        }
    }
    let n = poses.len().max(1) as f64;
    Coverage {
        per_feature: inside.map(|c| c as f64 / n),
        all: all as f64 / n,
        observed: FeatureRange::of(poses, q, twist_sign),
    }
}

/// The wrist's per-HSA inputs against a single-HSA campaign's poses.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CoverageReport {
    /// Quantile defining a range (`[q, 1-q]`).
    pub quantile: f64,
    /// Seconds of single-HSA reference data (intact, counter-clockwise,
    /// the training campaign's motions) and of wrist data.
    pub reference_seconds: f64,
    pub wrist_seconds: f64,
    /// Reference ranges, raw twist and handed twist.
    pub reference_raw: FeatureRange,
    pub reference_handed: FeatureRange,
    /// Per wrist actuator: coverage with raw and with handed twist.
    pub per_actuator_raw: Vec<Coverage>,
    pub per_actuator_handed: Vec<Coverage>,
}

/// Record `wrist_seconds` of the wrist with default motions and loads, and
/// three 40 s single-HSA recordings with the campaign's motions, and compare.
pub fn input_coverage(
    wrist: &crate::wrist::WristSpec,
    wrist_seconds: f64,
    seed: u64,
) -> Result<CoverageReport, crate::SimError> {
    use leap_hsa::{HsaSpec, Specimen};
    let q = 0.005;
    let mut reference = Vec::new();
    let mut ref_seconds = 0.0;
    let mut ref_sign = 1.0;
    for k in 0..3u64 {
        let hsa = HsaSpec::intact(Specimen::Seeded(9000 + k));
        ref_sign = hsa.handedness.sign();
        let spec = crate::RecordSpec::new(hsa, format!("reference-{k}"), 40.0, seed + 17 * k);
        let seg = crate::record_segment(&spec)?;
        reference.extend(seg.poses);
        ref_seconds += 40.0;
    }
    let rec_spec = crate::wrist::WristRecordSpec::new(wrist.clone(), wrist_seconds, seed);
    let rec = crate::wrist::record_wrist(&rec_spec)?;
    let inputs = rec.actuator_inputs_true(&wrist.mechanism);
    let reference_raw = FeatureRange::of(&reference, q, 1.0);
    let reference_handed = FeatureRange::of(&reference, q, ref_sign);
    let mut per_actuator_raw = Vec::new();
    let mut per_actuator_handed = Vec::new();
    for (i, poses) in inputs.iter().enumerate() {
        let sign = wrist.hsas[i].handedness.sign();
        per_actuator_raw.push(coverage(&reference_raw, poses, 1.0, q));
        per_actuator_handed.push(coverage(&reference_handed, poses, sign, q));
    }
    Ok(CoverageReport {
        quantile: q,
        reference_seconds: ref_seconds,
        wrist_seconds,
        reference_raw,
        reference_handed,
        per_actuator_raw,
        per_actuator_handed,
    })
}
