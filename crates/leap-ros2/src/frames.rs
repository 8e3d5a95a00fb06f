//! Rigid-body bookkeeping: ROS messages to poses, and wrenches moved between frames.
//!
//! A wrench `[f, tau]` about the origin of frame B, expressed in B, is in frame
//! A (with `T_A_B = (R, p)`) `f_A = R f`, `tau_A = R tau + p x (R f)`: the
//! moment of the force about A's origin is added. The total wrench of a
//! mechanism is the sum of its actuators' wrenches in the common frame.

use crate::msgs;
use leap_method::{Pose, Wrench};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};

/// Pose from a ROS translation + quaternion; `None` when any value is not
/// finite or the quaternion is (near) zero, so bad messages are dropped, not used.
/// A non-unit quaternion is normalised, as the rotation it scales.
pub fn pose_from_parts(t: &msgs::Vector3, q: &msgs::Quaternion) -> Option<Pose> {
    let vals = [t.x, t.y, t.z, q.x, q.y, q.z, q.w];
    if vals.iter().any(|v| !v.is_finite()) {
        return None;
    }
    // Divided by its largest component first: the plain norm of a finite
    // quaternion with components above ~1e154 overflows to inf, and dividing by
    // it gave the zero quaternion, a "rotation" that scales everything to zero
    // (found by the soak test, tests/soak.rs).
    let m = [q.w, q.x, q.y, q.z]
        .iter()
        .fold(0.0f64, |a, v| a.max(v.abs()));
    if m == 0.0 {
        return None;
    }
    let scaled = Quaternion::new(q.w / m, q.x / m, q.y / m, q.z / m);
    if m * scaled.norm() < 1e-6 {
        return None;
    }
    Some(Isometry3::from_parts(
        Translation3::new(t.x, t.y, t.z),
        UnitQuaternion::from_quaternion(scaled),
    ))
}

/// ROS translation + quaternion of a pose (what a test publisher or bag writer needs).
pub fn parts_from_pose(p: &Pose) -> (msgs::Vector3, msgs::Quaternion) {
    let t = p.translation.vector;
    let q = p.rotation.quaternion();
    (
        msgs::Vector3 {
            x: t.x,
            y: t.y,
            z: t.z,
        },
        msgs::Quaternion {
            x: q.i,
            y: q.j,
            z: q.k,
            w: q.w,
        },
    )
}

/// The wrench `w` (about B's origin, in B) about A's origin, in A.
pub fn wrench_in_frame(t_a_b: &Isometry3<f64>, w: &Wrench) -> Wrench {
    let r = t_a_b.rotation;
    let p = t_a_b.translation.vector;
    let f = r * Vector3::new(w[0], w[1], w[2]);
    let tau = r * Vector3::new(w[3], w[4], w[5]) + p.cross(&f);
    [f.x, f.y, f.z, tau.x, tau.y, tau.z]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offset_force_adds_its_moment() {
        // Base 0.1 m along x in the common frame, rotated 90 deg about z.
        let t = Isometry3::new(
            Vector3::new(0.1, 0.0, 0.0),
            Vector3::new(0.0, 0.0, std::f64::consts::FRAC_PI_2),
        );
        // 1 N along the base's x = common y; torque 0.5 N m about base z = common z.
        let w = wrench_in_frame(&t, &[1.0, 0.0, 0.0, 0.0, 0.0, 0.5]);
        let expect = [0.0, 1.0, 0.0, 0.0, 0.0, 0.5 + 0.1];
        for c in 0..6 {
            assert!((w[c] - expect[c]).abs() < 1e-12, "{w:?}");
        }
    }

    #[test]
    fn pose_round_trip_and_nan_rejected() {
        let p = Isometry3::new(Vector3::new(0.01, -0.02, 0.1), Vector3::new(0.2, -0.1, 0.7));
        let (t, q) = parts_from_pose(&p);
        let back = pose_from_parts(&t, &q).unwrap();
        assert!((back.to_homogeneous() - p.to_homogeneous()).norm() < 1e-12);
        let mut bad = q;
        bad.w = f64::NAN;
        assert!(pose_from_parts(&t, &bad).is_none());
        let zero = msgs::Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 0.0,
        };
        assert!(pose_from_parts(&t, &zero).is_none());
    }

    #[test]
    fn non_unit_quaternions_are_the_rotation_they_scale() {
        let p = Isometry3::new(Vector3::new(0.01, -0.02, 0.1), Vector3::new(0.2, -0.1, 0.7));
        let (t, q) = parts_from_pose(&p);
        for s in [1e-5, 0.5, 3.0, 1e3, 1e160, 1e200, 1e300] {
            let qs = msgs::Quaternion {
                x: q.x * s,
                y: q.y * s,
                z: q.z * s,
                w: q.w * s,
            };
            let back = pose_from_parts(&t, &qs).unwrap();
            let err = (back.to_homogeneous() - p.to_homogeneous()).norm();
            assert!(err < 1e-12, "scale {s:e}: error {err:e}");
        }
        // Below the 1e-6 floor (and where the squares underflow): dropped.
        for s in [1e-7, 1e-170] {
            let qs = msgs::Quaternion {
                x: q.x * s,
                y: q.y * s,
                z: q.z * s,
                w: q.w * s,
            };
            assert!(pose_from_parts(&t, &qs).is_none(), "scale {s:e}");
        }
    }
}
