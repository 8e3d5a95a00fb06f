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
//!
//! Where the reference cannot follow the trajectory from its last equilibrium
//! (deep post-buckling with twist, where displacement stepping meets a fold of
//! the buckled branch), it is solved again from the rest state straight to
//! that pose, and the trajectory goes on from there (`restarts_from_rest`).
//! Such a pose may then sit on another stable branch than the hand's history
//! would have left it on; the count says how often that happened.

use std::time::Instant;

use leap_hsa::characterize::{reference_cases, ReferenceCheck, ReferenceError};
use leap_hsa::reference::{CheckResult, PoseComparison, ReferenceSolver};
use leap_hsa::{HsaModel, HsaSpec};
use nalgebra::{Isometry3, UnitQuaternion, Vector3, Vector6};

use crate::error::SimError;
use crate::motion::physics_servo;
use crate::record::{hand_lattice_twist, hand_pose, settle_in_hand, trajectory_for, RecordSpec};
use crate::Progress;

/// Which poses are checked.
#[derive(Clone, Copy, Debug)]
pub struct CheckConfig {
    /// Length of the trajectory the poses are taken from [s].
    pub seconds: f64,
    /// Poses per second along it.
    pub pose_hz: f64,
    /// Seed of the trajectory (a recording's seed).
    pub seed: u64,
    /// Keep every pose's two wrenches in the result ([`CheckResult::per_pose`]).
    pub per_pose: bool,
}

impl Default for CheckConfig {
    /// 20 s of the default motion mix (compression, bending, twist and their
    /// mixes all come up in it; its first 5 s are mostly compression) at 2.5
    /// poses a second: about 50 poses per HSA.
    fn default() -> Self {
        CheckConfig {
            seconds: 20.0,
            pose_hz: 2.5,
            seed: 1,
            per_pose: false,
        }
    }
}

/// The poses of a recording of `spec` (settled in the hand, with the lattice
/// twist the recorder knows), `cfg.pose_hz` per second.
pub fn recorded_poses(
    spec: &HsaSpec,
    model: &HsaModel,
    cfg: &CheckConfig,
) -> Result<Vec<(Isometry3<f64>, f64, f64)>, SimError> {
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

/// One pose to check: where the top is, with the production model's answer
/// there as the recording (or the wrist's statics) computed it.
#[derive(Clone, Debug)]
pub struct CheckedPose {
    /// Time of the pose along its trajectory [s].
    pub t_s: f64,
    pub top_in_base: Isometry3<f64>,
    pub servo_rad: f64,
    /// The lattice twist the production model read at the pose [rad].
    pub lattice_twist_rad: f64,
    pub production: Vector6<f64>,
}

/// Check the production model of `spec` against its reference.
pub fn check(
    case: &str,
    spec: &HsaSpec,
    cfg: &CheckConfig,
    progress: &dyn Progress,
) -> Result<CheckResult, SimError> {
    let what = || format!("reference check of the {case} HSA (\"{}\")", spec.damage);
    let model = HsaModel::build(spec).map_err(|source| SimError::Model {
        what: what(),
        source,
    })?;
    let poses: Vec<CheckedPose> = recorded_poses(spec, &model, cfg)?
        .into_iter()
        .enumerate()
        .map(|(i, (pose, servo, twist))| CheckedPose {
            t_s: i as f64 / cfg.pose_hz,
            production: model.wrench_quasi_static_near(&pose, servo, twist),
            top_in_base: pose,
            servo_rad: servo,
            lattice_twist_rad: twist,
        })
        .collect();
    compare_along(case, spec, &model, &poses, cfg.per_pose, progress)
}

/// The reference of `spec` warm-started along `poses` in order, against the
/// production answers they carry (`model` gives the rest length that says
/// which poses are past buckling).
pub fn compare_along(
    case: &str,
    spec: &HsaSpec,
    model: &HsaModel,
    poses: &[CheckedPose],
    per_pose_wanted: bool,
    progress: &dyn Progress,
) -> Result<CheckResult, SimError> {
    let what = || format!("reference check of the {case} HSA (\"{}\")", spec.damage);
    let mut solver = ReferenceSolver::new(spec).map_err(|source| SimError::Model {
        what: what(),
        source,
    })?;
    let critical_shortening_m = solver
        .buckling()
        .map_err(|source| SimError::Model {
            what: what(),
            source,
        })?
        .critical_shortening_m;
    let started = Instant::now();
    let (mut se, mut sr, mut sp) = ([0.0; 6], [0.0; 6], [0.0; 6]);
    let (mut se_pre, mut sr_pre, mut n_pre) = ([0.0; 6], [0.0; 6], 0usize);
    let (mut iterations, mut cuts, mut switches, mut restarts) = (0, 0, 0, 0);
    let mut failed_poses = Vec::new();
    let mut per_pose = Vec::new();
    let mut compared = 0usize;
    for (i, cp) in poses.iter().enumerate() {
        progress.inc(1);
        let (pose, servo, twist) = (&cp.top_in_base, cp.servo_rad, cp.lattice_twist_rad);
        let wp = cp.production;
        let solved = match solver.solve(pose, servo) {
            Err(e) => {
                let mut fresh = solver.clone();
                fresh.reset();
                match fresh.solve(pose, servo) {
                    Ok(w) => {
                        solver = fresh;
                        restarts += 1;
                        Ok(w)
                    }
                    Err(_) => Err(e),
                }
            }
            ok => ok,
        };
        let wr: Vector6<f64> = match solved {
            Ok(w) => w,
            Err(source) => {
                failed_poses.push(format!(
                    "pose {i} (t = {:.2} s, p = {:?} m, lattice twist {:.1} deg): {source}",
                    cp.t_s,
                    pose.translation.vector.as_slice(),
                    twist.to_degrees()
                ));
                continue;
            }
        };
        if !wp.iter().all(|v| v.is_finite()) {
            return Err(SimError::Mismatch {
                what: what(),
                message: format!(
                    "the production model has no wrench at pose {i} (t = {:.2} s, p = {:?} m)",
                    cp.t_s,
                    pose.translation.vector.as_slice()
                ),
            });
        }
        compared += 1;
        iterations += solver.last.iterations;
        cuts += solver.last.cuts;
        switches += solver.last.branch_switches;
        let shortening = model.rest_length_m(twist) - pose.translation.vector.z;
        let buckled = shortening > critical_shortening_m;
        if per_pose_wanted {
            let untwisted = pose.rotation
                * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), twist).inverse();
            let r = untwisted.scaled_axis();
            let p = pose.translation.vector;
            per_pose.push(PoseComparison {
                index: i,
                t_s: cp.t_s,
                position_m: [p.x, p.y, p.z],
                tilt_rad: [r.x, r.y, r.z],
                lattice_twist_rad: twist,
                shortening_m: shortening,
                reference: wr.into(),
                production: wp.into(),
            });
        }
        for c in 0..6 {
            se[c] += (wp[c] - wr[c]).powi(2);
            sr[c] += wr[c].powi(2);
            sp[c] += wp[c].powi(2);
            if !buckled {
                se_pre[c] += (wp[c] - wr[c]).powi(2);
                sr_pre[c] += wr[c].powi(2);
            }
        }
        if !buckled {
            n_pre += 1;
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
    let mut rel_pre = [0.0; 6];
    for c in 0..6 {
        rel[c] = e[c] / r[c].max(1e-300);
        rel_pre[c] = (se_pre[c] / sr_pre[c].max(1e-300)).sqrt();
    }
    Ok(CheckResult {
        case: case.to_string(),
        damage: spec.damage.to_string(),
        poses: compared,
        failed_poses,
        relative_rms_error: rel,
        reference_rms: r,
        production_rms: p,
        poses_past_buckling: compared - n_pre,
        critical_shortening_m,
        relative_rms_error_before_buckling: (n_pre > 0).then_some(rel_pre),
        branch_switches: switches,
        restarts_from_rest: restarts,
        newton_iterations: iterations,
        step_cuts: cuts,
        reference_seconds: started.elapsed().as_secs_f64(),
        per_pose,
    })
}

/// The four cases of `leap sim characterize` (specimen 0 of seed `seed`
/// intact, cut, burned, repaired; see `leap_hsa::characterize::reference_cases`).
pub fn check_all(
    seed: u64,
    cfg: &CheckConfig,
    progress: &dyn Progress,
) -> Result<(ReferenceError, ReferenceCheck), SimError> {
    let mut cases = Vec::new();
    let per_case = (cfg.seconds * cfg.pose_hz).floor() as u64 + 1;
    progress.start("reference check (poses)", 4 * per_case);
    for (name, spec) in reference_cases(seed) {
        progress.message(name);
        let r = check(name, &spec, cfg, progress);
        if r.is_err() {
            progress.finish();
        }
        cases.push(r?);
    }
    progress.finish();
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

    /// Where no buckling is involved, the production model's linear law is
    /// what the nonlinear reference answers in the axial channels, which
    /// carry the signal there (measured 2026-12-17 on the intact specimen 0
    /// of seed 1, 1 s of trajectory: fz 0.04%, tz 0.6% over the 7 of 11
    /// poses short of the buckling shortening). Past it the two part: the
    /// production model caps the axial force at the Euler formula's load and
    /// lets the coupled torque grow, the reference buckles (see docs/twin.md).
    #[test]
    fn before_buckling_the_production_models_axial_wrench_is_the_references() {
        let cfg = CheckConfig {
            seconds: 1.0,
            pose_hz: 10.0,
            seed: 1,
            per_pose: true,
        };
        let (name, spec) = &reference_cases(1)[0];
        let r = check(name, spec, &cfg, &crate::NoProgress).unwrap();
        assert_eq!(r.poses, 11);
        // the per-pose wrenches are what the summary was computed from
        assert_eq!(r.per_pose.len(), r.poses);
        for c in 0..6 {
            let (mut se, mut sr) = (0.0, 0.0);
            for q in &r.per_pose {
                se += (q.production[c] - q.reference[c]).powi(2);
                sr += q.reference[c].powi(2);
            }
            let rel = (se / sr).sqrt();
            assert!(
                (rel - r.relative_rms_error[c]).abs() <= 1e-12 * rel.max(1.0),
                "component {c}: {rel} from the poses, {} in the summary",
                r.relative_rms_error[c]
            );
        }
        let past = r
            .per_pose
            .iter()
            .filter(|q| q.shortening_m > r.critical_shortening_m)
            .count();
        assert_eq!(past, r.poses_past_buckling);
        assert!(r.relative_rms_error.iter().all(|e| e.is_finite()), "{r:?}");
        assert!(r.reference_rms.iter().all(|v| *v > 0.0), "{r:?}");
        assert!(r.critical_shortening_m > 1e-4 && r.critical_shortening_m < 2e-3);
        let pre = r
            .relative_rms_error_before_buckling
            .expect("some poses short of buckling");
        assert!(r.poses - r.poses_past_buckling >= 3, "{r:?}");
        for c in [2, 5] {
            assert!(
                pre[c] < 0.02,
                "component {c}: {} before buckling ({r:?})",
                pre[c]
            );
        }
    }

    #[test]
    #[ignore = "slow: four HSAs over 20 s of recorded poses (about a minute in release)"]
    fn the_four_reference_cases_solve_along_a_recording() {
        let (table, check) = check_all(1, &CheckConfig::default(), &crate::NoProgress).unwrap();
        assert_eq!(check.cases.len(), 4);
        for v in [
            table.intact,
            table.one_vertical_cut,
            table.burned,
            table.repaired,
        ] {
            assert!(v.iter().all(|e| e.is_finite()), "{v:?}");
        }
        // The production model's state against the reference along the default
        // recording (docs/twin.md sections 8-9; measured 2026-12-17: fz 7.1, 18.6,
        // 7.8, 7.7% and tz 22.6, 15.6, 21.4, 21.5% for intact, cut, burned,
        // repaired): a change that makes the axial force or torque worse fails.
        // (Short of buckling the two do not agree to the small-strain limit either:
        // fz differs by 7-19% there, in tension at large twist.)
        for c in &check.cases {
            let e = c.relative_rms_error;
            assert!(e[2] < 0.2 && e[5] < 0.25, "{}: {e:?}", c.case);
            assert!(c.poses_past_buckling < c.poses, "{}", c.case);
            assert!(
                c.relative_rms_error_before_buckling.is_some(),
                "{}: no pose short of buckling",
                c.case
            );
        }
    }
}
