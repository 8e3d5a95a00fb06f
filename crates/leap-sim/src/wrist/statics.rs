//! Quasi-static equilibrium of the wrist's platform on six simulated HSAs.
//!
//! The platform is a rigid body held by six compliant HSAs, each its own
//! specimen of the single-HSA twin (`leap_hsa::HsaModel`) with its own damage
//! and repairs. With the servo angles fixed, the platform settles where the
//! six HSA wrenches balance its weight, a payload's weight and any external
//! wrench (which may depend on the pose: contact). The unknowns are the six
//! pose coordinates (increments `(v, w)` in the base frame about the platform
//! origin, [`leap_mechanism::apply_increment`]); the residual is the net
//! wrench on the platform in the base frame about the base origin; Newton uses
//! a forward-difference Jacobian of the twin (its tangent stiffness) and a
//! backtracking line search on a scaled residual norm, because the HSAs soften
//! and buckle in compression and full steps can overshoot. Non-convergence is
//! an error, never a silent pose.
//!
//! Conventions: each HSA's wrench is the one the twin reports, what the HSA
//! exerts on its base mount (in its fixed mount frame, torque about the mount
//! origin), carried to the base frame with [`leap_mechanism::transport_wrench`].
//! The platform feels the opposite of each. The base F/T sensor reads the sum
//! over the six HSAs of what they exert on the base: at equilibrium that is
//! the platform's total load (gravity of platform and payload plus the
//! external wrench), torque about the base origin.

// Fixed-size per-axis arrays (6 pose axes, 4 features) read clearest with
// index loops.
#![allow(clippy::needless_range_loop)]

use leap_hsa::{HsaModel, HsaSpec};
use leap_mechanism::{apply_increment, transport_wrench, Mechanism};
use nalgebra::{Isometry3, Matrix6, Point3, Vector3, Vector6};
use serde::{Deserialize, Serialize};

use crate::error::SimError;

/// Standard gravity [m/s^2].
pub const STANDARD_GRAVITY_MPS2: f64 = 9.80665;
/// Newton stops when the net force is below this [N] ...
pub const FORCE_TOLERANCE_N: f64 = 1e-6;
/// ... and the net torque below this [N m].
pub const TORQUE_TOLERANCE_NM: f64 = 5e-8;
/// Length that makes torque residuals comparable to forces in the line search [m].
const TORQUE_SCALE_M: f64 = 0.03;
/// Newton iterations before giving up.
pub const MAX_ITERATIONS: usize = 40;

/// A rigid payload bolted to the platform.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Payload {
    pub mass_kg: f64,
    /// Centre of mass in the platform frame.
    pub com_in_platform_m: Vector3<f64>,
}

/// Everything that decides the wrist's mechanics.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WristSpec {
    pub mechanism: Mechanism,
    /// One HSA per mechanism slot, in slot order.
    pub hsas: Vec<HsaSpec>,
    pub payload: Option<Payload>,
    /// Gravity in the base frame (the arm may hold the wrist tilted) [m/s^2].
    pub gravity_in_base_mps2: Vector3<f64>,
}

/// The twin's handedness for a mechanism slot.
pub fn slot_handedness(m: &Mechanism, slot: usize) -> leap_hsa::Handedness {
    match m.handedness(slot) {
        leap_mechanism::SlotHandedness::Clockwise => leap_hsa::Handedness::Clockwise,
        leap_mechanism::SlotHandedness::CounterClockwise => leap_hsa::Handedness::CounterClockwise,
    }
}

impl WristSpec {
    /// Upright wrist of intact HSAs, one printed specimen per seed, each with
    /// its slot's handedness.
    pub fn intact(mechanism: Mechanism, specimen_seeds: &[u64]) -> Result<WristSpec, SimError> {
        if specimen_seeds.len() != mechanism.actuator_count() {
            return Err(SimError::InvalidSpec {
                what: "wrist specimen seeds".into(),
                message: format!(
                    "{} seeds for {} HSA slots",
                    specimen_seeds.len(),
                    mechanism.actuator_count()
                ),
            });
        }
        let hsas = specimen_seeds
            .iter()
            .enumerate()
            .map(|(i, s)| HsaSpec {
                handedness: slot_handedness(&mechanism, i),
                ..HsaSpec::intact(leap_hsa::Specimen::Seeded(*s))
            })
            .collect();
        Ok(WristSpec::new(mechanism, hsas))
    }

    /// Upright wrist of `mechanism` with the given HSAs and no payload.
    pub fn new(mechanism: Mechanism, hsas: Vec<HsaSpec>) -> WristSpec {
        WristSpec {
            mechanism,
            hsas,
            payload: None,
            gravity_in_base_mps2: Vector3::new(0.0, 0.0, -STANDARD_GRAVITY_MPS2),
        }
    }
}

/// The platform at equilibrium.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Equilibrium {
    pub t_base_platform: Isometry3<f64>,
    /// LEAP's per-HSA inputs: top mount in the servo-turned base frame.
    pub actuator_inputs: Vec<Isometry3<f64>>,
    /// Each HSA's wrench on its base in its actuator (servo-turned) frame,
    /// torque about its origin: what the single-HSA twin reports for the input.
    pub actuator_wrenches: Vec<[f64; 6]>,
    /// Total on the base F/T sensor, base frame, torque about the base origin.
    pub base_wrench: [f64; 6],
    /// Net wrench left on the platform (the residual) [N, N m].
    pub residual: [f64; 6],
    pub iterations: usize,
}

/// A built wrist: the mechanism and six HSA twins.
#[derive(Clone, Debug)]
pub struct WristModel {
    spec: WristSpec,
    hsas: Vec<HsaModel>,
}

fn wrench_of(v: &Vector6<f64>) -> [f64; 6] {
    [v[0], v[1], v[2], v[3], v[4], v[5]]
}

fn vec_of(w: &[f64; 6]) -> Vector6<f64> {
    Vector6::from_column_slice(w)
}

/// The line search's squared residual norm (torques scaled to forces).
pub(crate) fn merit(r: &Vector6<f64>) -> f64 {
    let f = r.fixed_rows::<3>(0).norm_squared();
    let t = r.fixed_rows::<3>(3).norm_squared() / (TORQUE_SCALE_M * TORQUE_SCALE_M);
    f + t
}

fn converged(r: &Vector6<f64>) -> bool {
    r.fixed_rows::<3>(0).amax() < FORCE_TOLERANCE_N
        && r.fixed_rows::<3>(3).amax() < TORQUE_TOLERANCE_NM
}

impl WristModel {
    /// Build the six twins; each HSA's handedness must match its slot's.
    pub fn build(spec: &WristSpec) -> Result<WristModel, SimError> {
        let m = &spec.mechanism;
        if spec.hsas.len() != m.actuator_count() {
            return Err(SimError::InvalidSpec {
                what: "wrist HSAs".into(),
                message: format!(
                    "the mechanism \"{}\" has {} slots, {} HSAs given",
                    m.name(),
                    m.actuator_count(),
                    spec.hsas.len()
                ),
            });
        }
        if let Some(p) = &spec.payload {
            if !(p.mass_kg.is_finite()
                && p.mass_kg >= 0.0
                && p.com_in_platform_m.iter().all(|v| v.is_finite()))
            {
                return Err(SimError::InvalidSpec {
                    what: "payload".into(),
                    message: format!(
                        "mass must be >= 0 and the centre of mass finite, got {} kg at {:?}",
                        p.mass_kg,
                        p.com_in_platform_m.as_slice()
                    ),
                });
            }
        }
        if !spec.gravity_in_base_mps2.iter().all(|v| v.is_finite()) {
            return Err(SimError::InvalidSpec {
                what: "gravity".into(),
                message: "not finite".into(),
            });
        }
        let mut hsas = Vec::with_capacity(spec.hsas.len());
        for (i, h) in spec.hsas.iter().enumerate() {
            let want = slot_handedness(m, i);
            if h.handedness != want {
                return Err(SimError::InvalidSpec {
                    what: format!("wrist HSA {i}"),
                    message: format!(
                        "its handedness {:?} differs from slot {i}'s {:?} in the mechanism file",
                        h.handedness, want
                    ),
                });
            }
            let model = HsaModel::build(h).map_err(|e| SimError::Model {
                what: format!("wrist HSA {i}"),
                source: e,
            })?;
            hsas.push(model);
        }
        Ok(WristModel {
            spec: spec.clone(),
            hsas,
        })
    }

    pub fn spec(&self) -> &WristSpec {
        &self.spec
    }

    pub fn mechanism(&self) -> &Mechanism {
        &self.spec.mechanism
    }

    pub fn hsa(&self, i: usize) -> &HsaModel {
        &self.hsas[i]
    }

    /// Weight of platform and payload as a wrench on the platform, base frame,
    /// torque about the base origin, for a platform pose and gravity.
    pub fn gravity_wrench(
        &self,
        t: &Isometry3<f64>,
        gravity_in_base_mps2: &Vector3<f64>,
    ) -> [f64; 6] {
        let m = &self.spec.mechanism;
        let mut f_total = Vector3::zeros();
        let mut tau = Vector3::zeros();
        let mut add = |mass: f64, com: Vector3<f64>| {
            let f = gravity_in_base_mps2 * mass;
            let p = (t * Point3::from(com)).coords;
            f_total += f;
            tau += p.cross(&f);
        };
        add(m.platform_mass_kg(), m.platform_com_m());
        if let Some(p) = &self.spec.payload {
            add(p.mass_kg, p.com_in_platform_m);
        }
        [f_total.x, f_total.y, f_total.z, tau.x, tau.y, tau.z]
    }

    /// Sum over the HSAs of their wrenches on the base (base frame, torque
    /// about the base origin) at a platform pose.
    pub fn hsa_base_wrench(&self, t: &Isometry3<f64>, servo_rad: &[f64]) -> [f64; 6] {
        wrench_of(&self.hsa_sum(t, servo_rad))
    }

    /// HSA `i`'s top in its (unturned) base mount frame at platform pose
    /// `t`: the pose its twin is evaluated at, with the slot's servo angle.
    pub fn hsa_top_in_mount(&self, i: usize, t: &Isometry3<f64>) -> Isometry3<f64> {
        let m = &self.spec.mechanism;
        m.t_base_mount(i).inverse() * m.t_base_top_mount(i, t)
    }

    fn hsa_sum(&self, t: &Isometry3<f64>, servo_rad: &[f64]) -> Vector6<f64> {
        let m = &self.spec.mechanism;
        let mut sum = Vector6::zeros();
        for (i, hsa) in self.hsas.iter().enumerate() {
            let mount = m.t_base_mount(i);
            let top = self.hsa_top_in_mount(i, t);
            let w = hsa.wrench_quasi_static(&top, servo_rad[i]);
            sum += vec_of(&transport_wrench(&mount, &wrench_of(&w)));
        }
        sum
    }

    /// An external wrench on the platform (torque about its origin) with its
    /// torque taken about the base origin.
    pub(crate) fn external_about_base(t: &Isometry3<f64>, w: &[f64; 6]) -> Vector6<f64> {
        let f = Vector3::new(w[0], w[1], w[2]);
        let tau = Vector3::new(w[3], w[4], w[5]) + t.translation.vector.cross(&f);
        Vector6::new(f.x, f.y, f.z, tau.x, tau.y, tau.z)
    }

    fn residual(
        &self,
        t: &Isometry3<f64>,
        servo_rad: &[f64],
        gravity: &Vector3<f64>,
        external: &dyn Fn(&Isometry3<f64>) -> [f64; 6],
    ) -> Vector6<f64> {
        vec_of(&self.gravity_wrench(t, gravity)) + Self::external_about_base(t, &external(t))
            - self.hsa_sum(t, servo_rad)
    }

    fn jacobian(
        &self,
        t: &Isometry3<f64>,
        r0: &Vector6<f64>,
        servo_rad: &[f64],
        gravity: &Vector3<f64>,
        external: &dyn Fn(&Isometry3<f64>) -> [f64; 6],
    ) -> Matrix6<f64> {
        let mut j = Matrix6::zeros();
        for k in 0..6 {
            let h = if k < 3 { 1e-6 } else { 1e-5 };
            let mut d = Vector6::zeros();
            d[k] = h;
            let r = self.residual(&apply_increment(t, &d), servo_rad, gravity, external);
            j.set_column(k, &((r - r0) / h));
        }
        j
    }

    /// Quasi-static equilibrium of the platform for servo angles, with an
    /// external wrench on the platform that may depend on its pose (contact),
    /// `[fx fy fz tx ty tz]` in the base frame, torque about the platform
    /// origin; gravity as in the spec. Starts from `warm_start`, else from
    /// the rigid forward kinematics.
    pub fn equilibrium(
        &self,
        servo_rad: &[f64],
        external: &dyn Fn(&Isometry3<f64>) -> [f64; 6],
        warm_start: Option<&Isometry3<f64>>,
    ) -> Result<Equilibrium, SimError> {
        let g = self.spec.gravity_in_base_mps2;
        let mut cache = None;
        self.equilibrium_with(servo_rad, &g, external, warm_start, &mut cache)
    }

    /// [`WristModel::equilibrium`] with gravity given per call (the arm
    /// turning the wrist) and a Jacobian carried from call to call: along a
    /// recording, consecutive samples are close, and a chord Newton step with
    /// the last Jacobian is usually enough; it is refreshed whenever a step
    /// fails to halve the residual.
    pub fn equilibrium_with(
        &self,
        servo_rad: &[f64],
        gravity_in_base_mps2: &Vector3<f64>,
        external: &dyn Fn(&Isometry3<f64>) -> [f64; 6],
        warm_start: Option<&Isometry3<f64>>,
        jacobian_cache: &mut Option<Matrix6<f64>>,
    ) -> Result<Equilibrium, SimError> {
        let m = &self.spec.mechanism;
        m.check_servo_angles(servo_rad)
            .map_err(|e| SimError::InvalidSpec {
                what: "servo angles".into(),
                message: e.to_string(),
            })?;
        let mut t = match warm_start {
            Some(t) => *t,
            None => m
                .forward_kinematics_rigid(servo_rad)
                .unwrap_or_else(|_| m.rest_platform_pose()),
        };
        let g = gravity_in_base_mps2;
        let mut r = self.residual(&t, servo_rad, g, external);
        let mut phi = merit(&r);
        let mut iterations = 0;
        let mut fresh = false;
        while !converged(&r) {
            if iterations >= MAX_ITERATIONS || !phi.is_finite() {
                return Err(self.not_converged(servo_rad, &t, &r, iterations));
            }
            iterations += 1;
            if jacobian_cache.is_none() {
                *jacobian_cache = Some(self.jacobian(&t, &r, servo_rad, g, external));
                fresh = true;
            }
            let j = jacobian_cache.expect("set above");
            let Some(step) = j.lu().solve(&(-r)) else {
                if fresh {
                    return Err(self.not_converged(servo_rad, &t, &r, iterations));
                }
                *jacobian_cache = None;
                continue;
            };
            // Cap the step: a few millimetres, a few hundredths of a radian.
            let cap = (0.003 / step.fixed_rows::<3>(0).norm())
                .min(0.05 / step.fixed_rows::<3>(3).norm())
                .min(1.0);
            let mut alpha = cap;
            let mut accepted = false;
            for _ in 0..12 {
                let trial = apply_increment(&t, &(step * alpha));
                let rt = self.residual(&trial, servo_rad, g, external);
                let pt = merit(&rt);
                // Sufficient decrease (Armijo on the squared residual norm).
                if pt.is_finite() && pt <= (1.0 - 1e-4 * alpha) * phi {
                    let good = pt <= 0.25 * phi;
                    t = trial;
                    r = rt;
                    phi = pt;
                    accepted = true;
                    if !good && !fresh {
                        *jacobian_cache = None;
                    }
                    break;
                }
                alpha *= 0.5;
            }
            if !accepted {
                if fresh {
                    return Err(self.not_converged(servo_rad, &t, &r, iterations));
                }
                *jacobian_cache = None;
            }
            fresh = false;
        }
        // The twin must be inside its physical range at the answer.
        for i in 0..self.hsas.len() {
            let top = m.t_base_mount(i).inverse() * m.t_base_top_mount(i, &t);
            self.hsas[i]
                .check_pose(&top, servo_rad[i])
                .map_err(|e| SimError::Statics {
                    message: format!("HSA {i} at the equilibrium: {e}"),
                })?;
        }
        let actuator_inputs = m.actuator_inputs(&t, servo_rad);
        let mut actuator_wrenches = Vec::with_capacity(self.hsas.len());
        let mut base = Vector6::zeros();
        for (i, hsa) in self.hsas.iter().enumerate() {
            let w_act = wrench_of(&hsa.wrench_quasi_static(&actuator_inputs[i], 0.0));
            base += vec_of(&transport_wrench(
                &m.t_base_actuator(i, servo_rad[i]),
                &w_act,
            ));
            actuator_wrenches.push(w_act);
        }
        Ok(Equilibrium {
            t_base_platform: t,
            actuator_inputs,
            actuator_wrenches,
            base_wrench: wrench_of(&base),
            residual: wrench_of(&r),
            iterations,
        })
    }

    fn not_converged(
        &self,
        servo_rad: &[f64],
        t: &Isometry3<f64>,
        r: &Vector6<f64>,
        iterations: usize,
    ) -> SimError {
        let p = t.translation.vector;
        SimError::Statics {
            message: format!(
                "the platform's equilibrium did not converge after {iterations} Newton iterations \
                 (servos {:?} rad; last pose x {:.2} y {:.2} z {:.2} mm; net force {:.3e} N, net torque {:.3e} N m): \
                 the load is probably more than the HSAs can carry (buckling) or the pose is outside the wrist's range",
                servo_rad.iter().map(|s| (s * 1e3).round() / 1e3).collect::<Vec<_>>(),
                p.x * 1e3,
                p.y * 1e3,
                p.z * 1e3,
                r.fixed_rows::<3>(0).norm(),
                r.fixed_rows::<3>(3).norm()
            ),
        }
    }
}
