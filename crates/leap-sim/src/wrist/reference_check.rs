//! The production model checked against the nonlinear reference over the
//! poses the wrist puts its six HSAs through (issue 10 asks for the wrist's
//! poses beside the single-HSA recordings' ones).
//!
//! A wrist recording with the default teleoperation and hand loads is made;
//! at [`WristCheckConfig::pose_hz`] its true platform pose and servo angles
//! give each HSA's top in its base mount, exactly as the wrist's statics
//! evaluate it. There each HSA's production wrench (the least-energy twist
//! branch, what the statics balance) is compared with its own nonlinear
//! reference, warm-started along that HSA's pose sequence
//! ([`crate::reference_check::compare_along`]).
//!
//! Two summaries: the six HSAs' errors pooled per component
//! (`sum rms^2 err / sum rms^2 ref`), and the net wrench the six reference
//! HSAs would leave on the platform at the production model's equilibrium,
//! against the platform's load: how far from standing the wrist's recorded
//! pose is by the reference's mechanics. And the unloaded wrist at rest
//! balanced on both (the reference wrist, [`super::reference_statics`]).

// Six HSAs, six wrench components: index loops read clearest.
#![allow(clippy::needless_range_loop)]

use leap_hsa::reference::CheckResult;
use leap_mechanism::transport_wrench;
use serde::Serialize;

use crate::error::SimError;
use crate::reference_check::{compare_along, CheckedPose};
use crate::wrist::record::{record_wrist, WristRecordSpec};
use crate::wrist::reference_statics::{rest_equilibria, RestEquilibria};
use crate::wrist::statics::{WristModel, WristSpec};
use crate::Progress;

/// Which wrist poses are checked.
#[derive(Clone, Copy, Debug)]
pub struct WristCheckConfig {
    /// Length of the wrist recording the poses are taken from [s].
    pub seconds: f64,
    /// Poses per second along it (the recording itself runs at 100 Hz).
    pub pose_hz: f64,
    /// Seed of the recording (teleoperation, hand loads).
    pub seed: u64,
    /// Keep every pose's two wrenches per HSA.
    pub per_pose: bool,
}

impl Default for WristCheckConfig {
    /// 20 s of teleoperation with hand loads at 5 poses a second: about 100
    /// poses per HSA, 600 reference solves.
    fn default() -> Self {
        WristCheckConfig {
            seconds: 20.0,
            pose_hz: 5.0,
            seed: 0,
            per_pose: false,
        }
    }
}

/// The wrist's HSAs against their references.
#[derive(Clone, Debug, Serialize)]
pub struct WristReferenceCheck {
    pub seconds: f64,
    pub pose_hz: f64,
    pub seed: u64,
    /// One check per HSA slot (its case is "slot N").
    pub per_hsa: Vec<CheckResult>,
    /// rms(production - reference) / rms(reference) per component, pooled
    /// over the six HSAs' poses.
    pub pooled_relative_rms_error: [f64; 6],
    /// Platform poses where every HSA's reference reached equilibrium.
    pub platform_poses: usize,
    /// RMS over those poses of the net wrench the six reference HSAs leave on
    /// the platform at the production equilibrium (base frame, torque about
    /// the base origin) [N, N m] ...
    pub platform_imbalance_rms: [f64; 6],
    /// ... beside the RMS of the platform's load there (weights and hand
    /// load: what the six HSAs carry) [N, N m].
    pub platform_load_rms: [f64; 6],
    /// The unloaded wrist at rest on the production twins and on the
    /// references ([`crate::wrist::reference_statics::rest_equilibria`]).
    pub rest: RestEquilibria,
}

/// Check the HSAs of `wrist` over `cfg.seconds` of its recorded poses.
pub fn check_wrist(
    wrist: &WristSpec,
    cfg: &WristCheckConfig,
    progress: &dyn Progress,
) -> Result<WristReferenceCheck, SimError> {
    let invalid = |message: String| SimError::InvalidSpec {
        what: "wrist reference check".into(),
        message,
    };
    if !(cfg.seconds.is_finite() && cfg.seconds > 0.0) {
        return Err(invalid(format!("seconds must be > 0, got {}", cfg.seconds)));
    }
    let spec = WristRecordSpec::new(wrist.clone(), cfg.seconds, cfg.seed);
    if !(cfg.pose_hz.is_finite() && cfg.pose_hz > 0.0 && cfg.pose_hz <= spec.sample_hz) {
        return Err(invalid(format!(
            "pose_hz must lie in (0, {}], got {}",
            spec.sample_hz, cfg.pose_hz
        )));
    }
    let model = WristModel::build(wrist)?;
    let m = model.mechanism();
    let rec = record_wrist(&spec)?;
    let stride = ((spec.sample_hz / cfg.pose_hz).round() as usize).max(1);
    let samples: Vec<usize> = (0..rec.len()).step_by(stride).collect();
    let n_hsa = m.actuator_count();
    progress.start(
        "wrist reference check (poses)",
        (samples.len() * n_hsa) as u64,
    );
    let mut per_hsa = Vec::with_capacity(n_hsa);
    // per HSA, per checked sample: the reference's wrench on the base mount,
    // by sample index (a pose the reference could not solve is None)
    let mut reference_at = vec![vec![None; rec.len()]; n_hsa];
    for i in 0..n_hsa {
        let hsa = model.hsa(i);
        let mut poses = Vec::with_capacity(samples.len());
        for &k in &samples {
            let top = model.hsa_top_in_mount(i, &rec.t_base_platform_true[k]);
            let servo = rec.servo_true_rad[k][i];
            let twist =
                hsa.lattice_twist_least_energy(&top, servo)
                    .ok_or_else(|| SimError::Mismatch {
                        what: format!("wrist reference check, HSA {i}"),
                        message: format!(
                            "the recorded pose at t = {:.2} s is off the twist grid",
                            rec.t_s[k]
                        ),
                    })?;
            poses.push(CheckedPose {
                t_s: rec.t_s[k],
                top_in_base: top,
                servo_rad: servo,
                lattice_twist_rad: twist,
                production: hsa.wrench_quasi_static(&top, servo),
            });
        }
        let case = format!("slot {i}");
        let r = compare_along(&case, &wrist.hsas[i], hsa, &poses, true, progress);
        if r.is_err() {
            progress.finish();
        }
        let mut r = r?;
        for q in &r.per_pose {
            reference_at[i][samples[q.index]] = Some(q.reference);
        }
        if !cfg.per_pose {
            r.per_pose.clear();
        }
        per_hsa.push(r);
    }
    progress.finish();
    let (mut se, mut sr) = ([0.0; 6], [0.0; 6]);
    for r in &per_hsa {
        let n = r.poses as f64;
        for c in 0..6 {
            se[c] += (r.relative_rms_error[c] * r.reference_rms[c]).powi(2) * n;
            sr[c] += r.reference_rms[c].powi(2) * n;
        }
    }
    let pooled = std::array::from_fn(|c| (se[c] / sr[c].max(1e-300)).sqrt());
    let (mut si, mut sl, mut n_platform) = ([0.0; 6], [0.0; 6], 0usize);
    for &k in &samples {
        let Some(refs) = (0..n_hsa)
            .map(|i| reference_at[i][k])
            .collect::<Option<Vec<[f64; 6]>>>()
        else {
            continue;
        };
        let mut sum = [0.0; 6];
        for (i, w) in refs.iter().enumerate() {
            let wb = transport_wrench(&m.t_base_mount(i), w);
            for c in 0..6 {
                sum[c] += wb[c];
            }
        }
        // At the production equilibrium the six production HSAs' sum is the
        // true base wrench, the platform's load.
        let load = rec.base_wrench_true[k];
        for c in 0..6 {
            si[c] += (sum[c] - load[c]).powi(2);
            sl[c] += load[c].powi(2);
        }
        n_platform += 1;
    }
    let nf = n_platform.max(1) as f64;
    let rest = rest_equilibria(&model)?;
    Ok(WristReferenceCheck {
        seconds: cfg.seconds,
        pose_hz: cfg.pose_hz,
        seed: cfg.seed,
        per_hsa,
        pooled_relative_rms_error: pooled,
        platform_poses: n_platform,
        platform_imbalance_rms: si.map(|v| (v / nf).sqrt()),
        platform_load_rms: sl.map(|v| (v / nf).sqrt()),
        rest,
    })
}
