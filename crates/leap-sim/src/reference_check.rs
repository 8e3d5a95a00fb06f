//! The production model checked against the nonlinear reference
//! (`leap_hsa::reference`) over the poses recordings actually produce.
//!
//! Each checked HSA gets the hand trajectory a recording of it would get (the
//! recorder's own generator, feasibility test and hand holder, default
//! motion mix); poses are taken along it at [`CheckConfig::pose_hz`] and the
//! reference is warm-started from one to the next, so it follows the
//! trajectory's twist as the lattice would. At each pose the production
//! model's fully relaxed wrench (`wrench_quasi_static_near`, the twist branch
//! the recorder knows) is compared with the reference's. The error of a
//! component is `rms(production - reference) / rms(reference)` over the poses.

use std::time::Instant;

use leap_hsa::characterize::{reference_cases, ReferenceCheck, ReferenceError};
use leap_hsa::reference::{CheckResult, ReferenceSolver};
use leap_hsa::{HsaModel, HsaSpec};
use nalgebra::Vector6;

use crate::error::SimError;
use crate::motion::physics_servo;
use crate::record::{hand_lattice_twist, hand_pose, settle_in_hand, trajectory_for, RecordSpec};

/// Which poses are checked.
#[derive(Clone, Copy, Debug)]
pub struct CheckConfig {
    /// Length of the trajectory the poses are taken from [s].
    pub seconds: f64,
    /// Poses per second along it.
    pub pose_hz: f64,
    /// Seed of the trajectory (a recording's seed).
    pub seed: u64,
}

impl Default for CheckConfig {
    fn default() -> Self {
        CheckConfig {
            seconds: 20.0,
            pose_hz: 10.0,
            seed: 1,
        }
    }
}

/// The poses of a recording of `spec` (settled in the hand, with the lattice
/// twist the recorder knows), `cfg.pose_hz` per second.
pub fn recorded_poses(
    spec: &HsaSpec,
    model: &HsaModel,
    cfg: &CheckConfig,
) -> Result<Vec<(nalgebra::Isometry3<f64>, f64, f64)>, SimError> {
    let rspec = RecordSpec::new(spec.clone(), "reference check", cfg.seconds, cfg.seed);
    let mut traj = trajectory_for(&rspec, model, 1.0)?;
    let servo = physics_servo(&rspec.motion);
    let gain = rspec.motion.bend_tilt_gain;
    let n = (cfg.seconds * cfg.pose_hz).floor() as usize + 1;
    let mut phi_prev = 0.0;
    let mut out = Vec::with_capacity(n);
    for k in 0..n {
        let t = k as f64 / cfg.pose_hz;
        let q = traj.coords_at(t);
        let pose = hand_pose(model, &q, servo, gain);
        let hint = hand_lattice_twist(model, &q);
        let (pose, phi) = settle_in_hand(&rspec, model, &pose, servo, hint, phi_prev);
        phi_prev = phi;
        out.push((pose, servo, hint + phi));
    }
    Ok(out)
}

/// Check the production model of `spec` against its reference.
pub fn check(case: &str, spec: &HsaSpec, cfg: &CheckConfig) -> Result<CheckResult, SimError> {
    let what = || format!("reference check of \"{}\"", spec.damage);
    let model = HsaModel::build(spec).map_err(|source| SimError::Model {
        what: what(),
        source,
    })?;
    let poses = recorded_poses(spec, &model, cfg)?;
    let mut solver = ReferenceSolver::new(spec).map_err(|source| SimError::Model {
        what: what(),
        source,
    })?;
    let started = Instant::now();
    let (mut se, mut sr, mut sp) = ([0.0; 6], [0.0; 6], [0.0; 6]);
    let (mut iterations, mut cuts) = (0, 0);
    let mut failed_poses = Vec::new();
    let mut compared = 0usize;
    for (i, (pose, servo, twist)) in poses.iter().enumerate() {
        let wp = model.wrench_quasi_static_near(pose, *servo, *twist);
        let wr: Vector6<f64> = match solver.solve(pose, *servo) {
            Ok(w) => w,
            Err(source) => {
                failed_poses.push(format!(
                    "pose {i} (t = {:.2} s, p = {:?} m, lattice twist {:.1} deg): {source}",
                    i as f64 / cfg.pose_hz,
                    pose.translation.vector.as_slice(),
                    twist.to_degrees()
                ));
                continue;
            }
        };
        compared += 1;
        iterations += solver.last.iterations;
        cuts += solver.last.cuts;
        for c in 0..6 {
            se[c] += (wp[c] - wr[c]).powi(2);
            sr[c] += wr[c].powi(2);
            sp[c] += wp[c].powi(2);
        }
    }
    // More than a tenth of the poses without a reference: the comparison
    // would describe a different set of poses than the recordings hold.
    if compared == 0 || failed_poses.len() * 10 > poses.len() {
        return Err(SimError::Mismatch {
            what: what(),
            message: format!(
                "the nonlinear reference found no equilibrium at {} of {} poses (first: {})",
                failed_poses.len(),
                poses.len(),
                failed_poses.first().map(String::as_str).unwrap_or("none")
            ),
        });
    }
    let n = compared as f64;
    let rms = |s: [f64; 6]| s.map(|v| (v / n).sqrt());
    let (e, r, p) = (rms(se), rms(sr), rms(sp));
    let mut rel = [0.0; 6];
    for c in 0..6 {
        rel[c] = e[c] / r[c].max(1e-300);
    }
    Ok(CheckResult {
        case: case.to_string(),
        damage: spec.damage.to_string(),
        poses: compared,
        failed_poses,
        relative_rms_error: rel,
        reference_rms: r,
        production_rms: p,
        newton_iterations: iterations,
        step_cuts: cuts,
        reference_seconds: started.elapsed().as_secs_f64(),
    })
}

/// The four cases of `leap sim characterize` (specimen 0 of seed `seed`
/// intact, cut, burned, repaired; see `leap_hsa::characterize::reference_cases`).
pub fn check_all(
    seed: u64,
    cfg: &CheckConfig,
) -> Result<(ReferenceError, ReferenceCheck), SimError> {
    let mut cases = Vec::new();
    for (name, spec) in reference_cases(seed) {
        cases.push(check(name, &spec, cfg)?);
    }
    let e = |i: usize| cases[i].relative_rms_error;
    let table = ReferenceError {
        intact: e(0),
        one_vertical_cut: e(1),
        burned: e(2),
        repaired: e(3),
    };
    Ok((
        table,
        ReferenceCheck {
            seconds: cfg.seconds,
            pose_hz: cfg.pose_hz,
            trajectory_seed: cfg.seed,
            cases,
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Measured on 2026-12-17 (`leap sim characterize --reference-seconds 1`,
    /// intact specimen 0 of seed 1, 11 poses): 89, 94, 52, 268, 81, 90 % per
    /// component. The bound is that plus a quarter: it says how far the
    /// production model is from the reference today (the 5% target is not
    /// met), and fails if either model moves much.
    const MEASURED_INTACT_1S: [f64; 6] = [0.890, 0.942, 0.523, 2.680, 0.810, 0.899];

    #[test]
    fn the_production_models_error_against_the_reference_is_what_was_measured() {
        let cfg = CheckConfig {
            seconds: 1.0,
            pose_hz: 10.0,
            seed: 1,
        };
        let (name, spec) = &reference_cases(1)[0];
        let r = check(name, spec, &cfg).unwrap();
        assert_eq!(r.poses, 11);
        for (c, measured) in MEASURED_INTACT_1S.iter().enumerate() {
            let e = r.relative_rms_error[c];
            assert!(
                e.is_finite() && r.reference_rms[c] > 0.0,
                "component {c}: {r:?}"
            );
            assert!(
                (e - measured).abs() <= 0.25 * measured,
                "component {c}: relative rms error {e} vs measured {measured}"
            );
        }
    }

    #[test]
    #[ignore = "slow: four HSAs over 20 s of recorded poses (about a minute in release)"]
    fn the_four_reference_cases_solve_along_a_recording() {
        let (table, check) = check_all(1, &CheckConfig::default()).unwrap();
        assert_eq!(check.cases.len(), 4);
        for v in [
            table.intact,
            table.one_vertical_cut,
            table.burned,
            table.repaired,
        ] {
            assert!(v.iter().all(|e| e.is_finite()), "{v:?}");
        }
    }
}
