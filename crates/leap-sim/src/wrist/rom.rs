//! The simulated wrist's range of motion beside the paper's table, and
//! beside the rigid kinematics' own.
//!
//! For each axis and direction, the rigid IK's extreme pose (from
//! `Mechanism::range_of_motion_rigid`) is commanded; the servos go to the IK
//! angles and the platform settles, on six twin HSAs under its own weight,
//! wherever the statics put it. The simulated stroke is the reached
//! excursion along that axis, end to end; the parasitic motion on the other
//! axes is reported too. Where the platform cannot stand at the IK's servo
//! angles (an HSA buckles and the wrist folds), the end is the farthest
//! fraction of the way to them where it still stands, and it is marked.
//! Nothing here is tuned: the twin stands as calibrated.

// Fixed-size per-axis arrays (6 pose axes, 4 features) read clearest with
// index loops.
#![allow(clippy::needless_range_loop)]

use leap_mechanism::{displaced, increment_between, RangeOfMotion};
use serde::{Deserialize, Serialize};

use crate::error::SimError;
use crate::wrist::statics::{WristModel, WristSpec};

/// Range of motion: paper, rigid kinematics, simulated statics.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RangeOfMotionReport {
    pub paper: RangeOfMotion,
    pub rigid: RangeOfMotion,
    pub simulated: RangeOfMotion,
    /// Per axis, the largest excursion on any other axis while commanding it
    /// (m for x, y, z columns; rad for roll, pitch, yaw columns), at either end.
    pub parasitic: [[f64; 6]; 6],
    /// Simulated / paper, per axis.
    pub simulated_over_paper: [f64; 6],
    /// Per axis, per end (+, -): the rigid extreme needs servo angles at
    /// which the platform has no equilibrium on the twin (an HSA buckles
    /// under the load and the wrist folds); the end is then the farthest
    /// fraction of those angles, along the straight servo path from zero,
    /// where the platform still stands (to 1/1024 of the path).
    #[serde(default)]
    pub statics_limited: [[bool; 2]; 6],
}

/// Bisection steps on the fraction of a servo command the wrist can stand.
const STAND_BISECTIONS: usize = 10;

/// Range of motion of the wrist in `spec` (upright, its own weight and payload).
pub fn range_of_motion(spec: &WristSpec) -> Result<RangeOfMotionReport, SimError> {
    let model = WristModel::build(spec)?;
    let m = model.mechanism();
    let rigid = m.range_of_motion_rigid();
    let rest = m.rest_platform_pose();
    let none = |_: &nalgebra::Isometry3<f64>| [0.0; 6];
    let base_eq = model.equilibrium(&vec![0.0; m.actuator_count()], &none, None)?;
    let mut simulated = [0.0; 6];
    let mut parasitic = [[0.0; 6]; 6];
    let mut statics_limited = [[false; 2]; 6];
    let half = rigid.as_array();
    for axis in 0..6 {
        let mut ends = [0.0; 2];
        for (e, sign) in [1.0, -1.0].into_iter().enumerate() {
            // Bisection put the rigid limit at ok <= stroke; find this side's
            // limit again (the stroke's halves need not be equal).
            let (mut ok, mut bad) = (0.0, half[axis] + 1e-6);
            while bad - ok > 1e-6 {
                let mid = 0.5 * (ok + bad);
                if m.reachable_rigid(&displaced(&rest, axis, sign * mid)) {
                    ok = mid;
                } else {
                    bad = mid;
                }
            }
            let target = displaced(&rest, axis, sign * ok);
            let servo = m
                .inverse_kinematics_rigid(&target)
                .map_err(|e| SimError::Mechanism {
                    what: format!("range of motion, axis {axis}"),
                    source: e,
                })?;
            let eq = match model.equilibrium(&servo, &none, Some(&target)) {
                Ok(eq) => eq,
                Err(_) => {
                    // where along the way to those angles it still stands
                    statics_limited[axis][e] = true;
                    let mut good = base_eq.clone();
                    let (mut lo, mut hi) = (0.0, 1.0);
                    for _ in 0..STAND_BISECTIONS {
                        let f = 0.5 * (lo + hi);
                        let part: Vec<f64> = servo.iter().map(|a| f * a).collect();
                        match model.equilibrium(&part, &none, Some(&good.t_base_platform)) {
                            Ok(eq) => {
                                good = eq;
                                lo = f;
                            }
                            Err(_) => hi = f,
                        }
                    }
                    good
                }
            };
            let d = increment_between(&base_eq.t_base_platform, &eq.t_base_platform);
            ends[e] = d[axis];
            for k in 0..6 {
                if k != axis {
                    parasitic[axis][k] = f64::max(parasitic[axis][k], d[k].abs());
                }
            }
        }
        simulated[axis] = ends[0] - ends[1];
    }
    let paper = RangeOfMotion::paper();
    let p = paper.as_array();
    let mut ratio = [0.0; 6];
    for k in 0..6 {
        ratio[k] = simulated[k] / p[k];
    }
    Ok(RangeOfMotionReport {
        paper,
        rigid,
        simulated: RangeOfMotion::from_array(simulated),
        parasitic,
        simulated_over_paper: ratio,
        statics_limited,
    })
}
