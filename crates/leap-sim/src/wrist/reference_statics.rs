//! The wrist's platform balanced on six nonlinear reference HSAs
//! (`leap_hsa::reference`) instead of the production twins: the reference
//! wrist that the production wrist's statics are checked against.
//!
//! Newton on the platform's six pose coordinates as in [`super::statics`],
//! with the residual from the six references' base wrenches. Each reference
//! keeps the equilibrium it last reached (its branch: a buckled HSA stays
//! buckled the way it went), so the solve is a continuation from the start
//! pose; the Jacobian is forward differences of clones of the six. It is
//! slow (a few seconds per equilibrium), so it checks chosen poses, not
//! recordings.

use leap_hsa::reference::ReferenceSolver;
use leap_mechanism::{apply_increment, transport_wrench};
use nalgebra::{Isometry3, Matrix6, Vector6};

use crate::error::SimError;
use crate::wrist::statics::{merit, WristModel, WristSpec};

/// Newton stops when the net force is below this [N] ...
pub const REFERENCE_FORCE_TOLERANCE_N: f64 = 1e-5;
/// ... and the net torque below this [N m].
pub const REFERENCE_TORQUE_TOLERANCE_NM: f64 = 5e-7;
const MAX_ITERATIONS: usize = 30;

/// The platform at equilibrium on the reference HSAs.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ReferenceEquilibrium {
    pub t_base_platform: Isometry3<f64>,
    /// Each reference HSA's wrench on its base mount (its mount frame, about
    /// its origin).
    pub hsa_wrenches: Vec<[f64; 6]>,
    /// Net wrench left on the platform [N, N m].
    pub residual: [f64; 6],
    pub iterations: usize,
}

/// Six reference HSAs on the wrist's mounts, each at its last equilibrium.
#[derive(Clone)]
pub struct ReferenceWrist<'a> {
    model: &'a WristModel,
    solvers: Vec<ReferenceSolver>,
}

fn err(message: String) -> SimError {
    SimError::Statics { message }
}

impl<'a> ReferenceWrist<'a> {
    /// The references of `model`'s HSAs, unloaded.
    pub fn new(model: &'a WristModel) -> Result<ReferenceWrist<'a>, SimError> {
        let spec: &WristSpec = model.spec();
        let solvers = spec
            .hsas
            .iter()
            .enumerate()
            .map(|(i, h)| {
                ReferenceSolver::new(h).map_err(|source| SimError::Model {
                    what: format!("reference of wrist HSA {i}"),
                    source,
                })
            })
            .collect::<Result<_, _>>()?;
        Ok(ReferenceWrist { model, solvers })
    }

    /// Move every reference to platform pose `t` from where it stands; the
    /// sum of their wrenches on the base (base frame, about the base origin)
    /// and each one's own.
    fn move_to(
        &mut self,
        t: &Isometry3<f64>,
        servo_rad: &[f64],
    ) -> Result<(Vector6<f64>, Vec<[f64; 6]>), SimError> {
        let m = self.model.mechanism();
        let mut sum = Vector6::zeros();
        let mut each = Vec::with_capacity(self.solvers.len());
        for (i, s) in self.solvers.iter_mut().enumerate() {
            let top = self.model.hsa_top_in_mount(i, t);
            let w = s
                .solve(&top, servo_rad[i])
                .map_err(|e| err(format!("reference HSA {i}: {e}")))?;
            let w = [w[0], w[1], w[2], w[3], w[4], w[5]];
            sum += Vector6::from_column_slice(&transport_wrench(&m.t_base_mount(i), &w));
            each.push(w);
        }
        Ok((sum, each))
    }

    fn residual(
        &mut self,
        t: &Isometry3<f64>,
        servo_rad: &[f64],
        external: &[f64; 6],
    ) -> Result<(Vector6<f64>, Vec<[f64; 6]>), SimError> {
        let g = self.model.spec().gravity_in_base_mps2;
        let gw = self.model.gravity_wrench(t, &g);
        let ext = WristModel::external_about_base(t, external);
        let (hsa, each) = self.move_to(t, servo_rad)?;
        Ok((Vector6::from_column_slice(&gw) + ext - hsa, each))
    }

    /// Equilibrium for servo angles and a constant external wrench on the
    /// platform (base frame, torque about the platform origin), continued
    /// from `start` (the references first follow the platform there).
    pub fn equilibrium(
        &mut self,
        servo_rad: &[f64],
        external: &[f64; 6],
        start: &Isometry3<f64>,
    ) -> Result<ReferenceEquilibrium, SimError> {
        let done = |r: &Vector6<f64>| {
            r.fixed_rows::<3>(0).amax() < REFERENCE_FORCE_TOLERANCE_N
                && r.fixed_rows::<3>(3).amax() < REFERENCE_TORQUE_TOLERANCE_NM
        };
        let mut t = *start;
        let (mut r, mut each) = self.residual(&t, servo_rad, external)?;
        let mut iterations = 0;
        while !done(&r) {
            if iterations >= MAX_ITERATIONS {
                return Err(err(format!(
                    "the reference wrist did not balance in {MAX_ITERATIONS} Newton iterations \
                     (net force {:.3e} N, torque {:.3e} N m)",
                    r.fixed_rows::<3>(0).norm(),
                    r.fixed_rows::<3>(3).norm()
                )));
            }
            iterations += 1;
            let mut j = Matrix6::zeros();
            for k in 0..6 {
                let h = if k < 3 { 1e-6 } else { 1e-5 };
                let mut d = Vector6::zeros();
                d[k] = h;
                let mut probe = self.clone();
                let (rk, _) = probe.residual(&apply_increment(&t, &d), servo_rad, external)?;
                j.set_column(k, &((rk - r) / h));
            }
            let step = j
                .lu()
                .solve(&(-r))
                .ok_or_else(|| err("the reference wrist's Jacobian is singular".into()))?;
            let cap = (0.003 / step.fixed_rows::<3>(0).norm())
                .min(0.05 / step.fixed_rows::<3>(3).norm())
                .min(1.0);
            let phi = merit(&r);
            let mut alpha = cap;
            let mut accepted = false;
            for _ in 0..12 {
                let trial_t = apply_increment(&t, &(step * alpha));
                let mut trial = self.clone();
                if let Ok((rt, et)) = trial.residual(&trial_t, servo_rad, external) {
                    if merit(&rt) <= (1.0 - 1e-4 * alpha) * phi {
                        *self = trial;
                        (t, r, each) = (trial_t, rt, et);
                        accepted = true;
                        break;
                    }
                }
                alpha *= 0.5;
            }
            if !accepted {
                return Err(err(format!(
                    "the reference wrist found no descent after {iterations} Newton iterations \
                     (net force {:.3e} N, torque {:.3e} N m)",
                    r.fixed_rows::<3>(0).norm(),
                    r.fixed_rows::<3>(3).norm()
                )));
            }
        }
        Ok(ReferenceEquilibrium {
            t_base_platform: t,
            hsa_wrenches: each,
            residual: [r[0], r[1], r[2], r[3], r[4], r[5]],
            iterations,
        })
    }
}

/// The unloaded wrist at rest (servos at 0, only the weights) on the
/// production twins and on the references.
#[derive(Clone, Debug, serde::Serialize)]
pub struct RestEquilibria {
    /// The production statics' platform pose (or why there is none).
    pub production: Result<Isometry3<f64>, String>,
    /// The reference wrist's, continued from the production's pose (from the
    /// rest pose where the production has none).
    pub reference: Result<ReferenceEquilibrium, String>,
    /// Platform position and rotation (rotation-vector norm) of the
    /// reference's pose relative to the production's [m, rad], where both
    /// exist.
    pub position_difference_m: Option<f64>,
    pub rotation_difference_rad: Option<f64>,
}

/// Both wrists' rest equilibria (the references cost a few seconds).
pub fn rest_equilibria(model: &WristModel) -> Result<RestEquilibria, SimError> {
    let m = model.mechanism();
    let servo = vec![0.0; m.actuator_count()];
    let production = model
        .equilibrium(&servo, &|_| [0.0; 6], None)
        .map(|e| e.t_base_platform)
        .map_err(|e| e.to_string());
    let start = production
        .clone()
        .unwrap_or_else(|_| m.rest_platform_pose());
    let reference = ReferenceWrist::new(model)?
        .equilibrium(&servo, &[0.0; 6], &start)
        .map_err(|e| e.to_string());
    let (dp, dr) = match (&production, &reference) {
        (Ok(p), Ok(r)) => {
            let d = p.inverse() * r.t_base_platform;
            (
                Some((r.t_base_platform.translation.vector - p.translation.vector).norm()),
                Some(d.rotation.angle()),
            )
        }
        _ => (None, None),
    };
    Ok(RestEquilibria {
        production,
        reference,
        position_difference_m: dp,
        rotation_difference_rad: dr,
    })
}
