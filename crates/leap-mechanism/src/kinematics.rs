//! Rigid kinematics of the mechanism: the paper's "rigid approximation of the
//! inverse kinematics" that turns a commanded platform pose into servo angles
//! (each HSA a rigid leg whose length the servo sets through the HSA's
//! twist-extension, linear over the servo range), its numerical inverse
//! (forward kinematics by Newton on the leg lengths), the rigid range of
//! motion, and wrench transport between frames.
//!
//! Pose increments are `(v, w)` in the base frame, applied as
//! `T <- (exp(w), v) * T` about the platform origin: `t += v`, `R = exp(w) R`.

// Fixed-size per-axis arrays (6 pose axes, 4 features) read clearest with
// index loops.
#![allow(clippy::needless_range_loop)]

use nalgebra::{Isometry3, Matrix6, Point3, Translation3, UnitQuaternion, Vector3, Vector6};
use serde::{Deserialize, Serialize};

use crate::error::MechanismError;
use crate::mechanism::Mechanism;

/// Forward kinematics stops when every leg is within this of its target [m].
pub const FK_TOLERANCE_M: f64 = 1e-10;
/// Newton iterations of the forward kinematics.
pub const FK_MAX_ITERATIONS: usize = 50;

/// Apply a base-frame increment `[vx vy vz wx wy wz]` to a platform pose.
pub fn apply_increment(t: &Isometry3<f64>, d: &Vector6<f64>) -> Isometry3<f64> {
    let w = Vector3::new(d[3], d[4], d[5]);
    let rot = UnitQuaternion::from_scaled_axis(w) * t.rotation;
    let tr = t.translation.vector + Vector3::new(d[0], d[1], d[2]);
    Isometry3::from_parts(Translation3::from(tr), rot)
}

/// The base-frame increment that takes `from` to `to` (inverse of [`apply_increment`]).
pub fn increment_between(from: &Isometry3<f64>, to: &Isometry3<f64>) -> Vector6<f64> {
    let v = to.translation.vector - from.translation.vector;
    let w = (to.rotation * from.rotation.inverse()).scaled_axis();
    Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z)
}

/// Carry a wrench `[f, tau]` expressed in frame B (torque about B's origin)
/// into frame A, torque about A's origin, where `t_a_b` is B in A (the dual
/// adjoint). Used to move each HSA's wrench into the F/T frame.
pub fn transport_wrench(t_a_b: &Isometry3<f64>, w_b: &[f64; 6]) -> [f64; 6] {
    let f = t_a_b.rotation * Vector3::new(w_b[0], w_b[1], w_b[2]);
    let tau =
        t_a_b.rotation * Vector3::new(w_b[3], w_b[4], w_b[5]) + t_a_b.translation.vector.cross(&f);
    [f.x, f.y, f.z, tau.x, tau.y, tau.z]
}

pub(crate) fn leg_lengths(
    lower: &[Vector3<f64>],
    upper: &[Vector3<f64>],
    t: &Isometry3<f64>,
) -> Vec<f64> {
    lower
        .iter()
        .zip(upper)
        .map(|(l, u)| ((t * Point3::from(*u)).coords - l).norm())
        .collect()
}

/// Jacobian of the leg lengths w.r.t. the base-frame increment (rows: legs).
pub(crate) fn leg_jacobian(
    lower: &[Vector3<f64>],
    upper: &[Vector3<f64>],
    t: &Isometry3<f64>,
) -> Matrix6<f64> {
    let mut j = Matrix6::zeros();
    let origin = t.translation.vector;
    for (i, (l, u)) in lower.iter().zip(upper).take(6).enumerate() {
        let ub = (t * Point3::from(*u)).coords;
        let n = (ub - l).normalize();
        let r = ub - origin;
        let m = r.cross(&n);
        for k in 0..3 {
            j[(i, k)] = n[k];
            j[(i, 3 + k)] = m[k];
        }
    }
    j
}

/// Newton on the platform pose until the legs have the target lengths.
pub(crate) fn solve_leg_lengths(
    lower: &[Vector3<f64>],
    upper: &[Vector3<f64>],
    target_m: &[f64],
    start: &Isometry3<f64>,
) -> Result<Isometry3<f64>, MechanismError> {
    if lower.len() != 6 {
        return Err(MechanismError::Input {
            what: "mechanism".into(),
            message: format!(
                "forward kinematics handles six legs, this mechanism has {}",
                lower.len()
            ),
        });
    }
    let mut t = *start;
    let mut residual = f64::INFINITY;
    for _ in 0..FK_MAX_ITERATIONS {
        let lengths = leg_lengths(lower, upper, &t);
        let r = Vector6::from_iterator(lengths.iter().zip(target_m).map(|(l, g)| g - l));
        residual = r.amax();
        if residual < FK_TOLERANCE_M {
            return Ok(t);
        }
        let j = leg_jacobian(lower, upper, &t);
        let Some(d) = j.lu().solve(&r) else {
            return Err(MechanismError::NotConverged {
                iterations: FK_MAX_ITERATIONS,
                residual_m: residual,
                message: "singular leg Jacobian".into(),
            });
        };
        // Limit the step to a few millimetres / tenths of a radian so that
        // Newton stays on the assembly branch it started on.
        let scale = (0.005 / d.fixed_rows::<3>(0).norm())
            .min(0.1 / d.fixed_rows::<3>(3).norm())
            .min(1.0);
        t = apply_increment(&t, &(d * scale));
        if !t.translation.vector.iter().all(|v| v.is_finite()) {
            break;
        }
    }
    Err(MechanismError::NotConverged {
        iterations: FK_MAX_ITERATIONS,
        residual_m: residual,
        message: "the leg lengths have no nearby assembly".into(),
    })
}

/// Rigid stroke of the platform along each of the paper's six axes, every
/// other coordinate held at rest, servos inside their range [m, rad].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RangeOfMotion {
    pub x_m: f64,
    pub y_m: f64,
    pub z_m: f64,
    pub roll_rad: f64,
    pub pitch_rad: f64,
    pub yaw_rad: f64,
}

impl RangeOfMotion {
    pub fn as_array(&self) -> [f64; 6] {
        [
            self.x_m,
            self.y_m,
            self.z_m,
            self.roll_rad,
            self.pitch_rad,
            self.yaw_rad,
        ]
    }

    pub fn from_array(a: [f64; 6]) -> RangeOfMotion {
        RangeOfMotion {
            x_m: a[0],
            y_m: a[1],
            z_m: a[2],
            roll_rad: a[3],
            pitch_rad: a[4],
            yaw_rad: a[5],
        }
    }

    /// The paper's table "Platform Range of Motion".
    pub fn paper() -> RangeOfMotion {
        RangeOfMotion {
            x_m: 0.0155,
            y_m: 0.015,
            z_m: 0.0075,
            roll_rad: 0.08,
            pitch_rad: 0.1,
            yaw_rad: 0.2,
        }
    }
}

/// Platform pose displaced from `rest` along one of the six axes: x, y, z in
/// the base frame, roll / pitch / yaw about the platform origin's base axes.
pub fn displaced(rest: &Isometry3<f64>, axis: usize, amount: f64) -> Isometry3<f64> {
    let mut d = Vector6::zeros();
    d[axis] = amount;
    apply_increment(rest, &d)
}

impl Mechanism {
    pub fn check_servo_angles(&self, servo_rad: &[f64]) -> Result<(), MechanismError> {
        if servo_rad.len() != self.actuator_count() {
            return Err(MechanismError::Input {
                what: "servo angles".into(),
                message: format!(
                    "{} given, the mechanism has {} servos",
                    servo_rad.len(),
                    self.actuator_count()
                ),
            });
        }
        let (lo, hi) = self.servo_range_rad();
        for (i, s) in servo_rad.iter().enumerate() {
            if !s.is_finite() {
                return Err(MechanismError::Input {
                    what: format!("servo angle {i}"),
                    message: format!("not finite ({s})"),
                });
            }
            if *s < lo - 1e-9 || *s > hi + 1e-9 {
                return Err(MechanismError::Unreachable {
                    message: format!(
                        "servo {i} at {s:.4} rad is outside its range [{lo:.4}, {hi:.4}] rad"
                    ),
                });
            }
        }
        Ok(())
    }

    /// Rigid servo angle that gives HSA `i` the leg length `l` [rad] (not range-checked).
    pub fn servo_for_length(&self, i: usize, length_m: f64) -> f64 {
        self.handedness(i).servo_extension_sign() * (length_m - self.rest_length_m(i))
            / self.travel_per_rad_m()
    }

    /// Rigid leg length HSA `i` has at a servo angle [m].
    pub fn length_for_servo(&self, i: usize, servo_rad: f64) -> f64 {
        self.rest_length_m(i)
            + self.handedness(i).servo_extension_sign() * servo_rad * self.travel_per_rad_m()
    }

    /// Rigid inverse kinematics: servo angles for a platform pose, or
    /// `Unreachable` naming the servo and the angle it would need.
    pub fn inverse_kinematics_rigid(
        &self,
        t_base_platform: &Isometry3<f64>,
    ) -> Result<Vec<f64>, MechanismError> {
        let v = t_base_platform.translation.vector;
        let q = t_base_platform.rotation.quaternion();
        if !(v.iter().all(|x| x.is_finite()) && q.coords.iter().all(|x| x.is_finite())) {
            return Err(MechanismError::Input {
                what: "platform pose".into(),
                message: "not finite".into(),
            });
        }
        let (lo, hi) = self.servo_range_rad();
        let lengths = self.leg_lengths_m(t_base_platform);
        let mut out = Vec::with_capacity(lengths.len());
        for (i, l) in lengths.iter().enumerate() {
            let s = self.servo_for_length(i, *l);
            if s < lo - 1e-9 || s > hi + 1e-9 {
                return Err(MechanismError::Unreachable {
                    message: format!(
                        "platform pose (x {:.2} mm, y {:.2} mm, z {:.2} mm, rotation {:.4} rad) needs HSA {i} at {:.2} mm, servo {s:.3} rad, outside [{lo:.3}, {hi:.3}] rad",
                        v.x * 1e3,
                        v.y * 1e3,
                        v.z * 1e3,
                        t_base_platform.rotation.angle(),
                        l * 1e3
                    ),
                });
            }
            out.push(s.clamp(lo, hi));
        }
        Ok(out)
    }

    /// Rigid forward kinematics: the platform pose whose leg lengths match the
    /// servo angles, by Newton from the rest pose.
    pub fn forward_kinematics_rigid(
        &self,
        servo_rad: &[f64],
    ) -> Result<Isometry3<f64>, MechanismError> {
        self.forward_kinematics_rigid_from(servo_rad, &self.rest_platform_pose())
    }

    /// Forward kinematics started from a nearby pose (the previous sample's).
    pub fn forward_kinematics_rigid_from(
        &self,
        servo_rad: &[f64],
        start: &Isometry3<f64>,
    ) -> Result<Isometry3<f64>, MechanismError> {
        self.check_servo_angles(servo_rad)?;
        let target: Vec<f64> = servo_rad
            .iter()
            .enumerate()
            .map(|(i, s)| self.length_for_servo(i, *s))
            .collect();
        let lower: Vec<Vector3<f64>> = (0..self.actuator_count())
            .map(|i| self.lower_anchor_in_base_m(i))
            .collect();
        let upper: Vec<Vector3<f64>> = (0..self.actuator_count())
            .map(|i| self.upper_anchor_in_platform_m(i))
            .collect();
        solve_leg_lengths(&lower, &upper, &target, start)
    }

    /// Whether rigid IK reaches a pose with every servo in range.
    pub fn reachable_rigid(&self, t_base_platform: &Isometry3<f64>) -> bool {
        self.inverse_kinematics_rigid(t_base_platform).is_ok()
    }

    /// Rigid range of motion: along each axis from the rest pose, the largest
    /// excursions either way that rigid IK reaches (bisection to 1 um / 1 urad),
    /// summed into a stroke as the paper's table gives it.
    pub fn range_of_motion_rigid(&self) -> RangeOfMotion {
        let rest = self.rest_platform_pose();
        let mut out = [0.0; 6];
        for (axis, o) in out.iter_mut().enumerate() {
            let limit = if axis < 3 { 0.05 } else { 1.0 };
            let tol = 1e-6;
            let mut stroke = 0.0;
            for sign in [1.0, -1.0] {
                let (mut ok, mut bad) = (0.0, limit);
                while bad - ok > tol {
                    let mid = 0.5 * (ok + bad);
                    if self.reachable_rigid(&displaced(&rest, axis, sign * mid)) {
                        ok = mid;
                    } else {
                        bad = mid;
                    }
                }
                stroke += ok;
            }
            *o = stroke;
        }
        RangeOfMotion::from_array(out)
    }
}
