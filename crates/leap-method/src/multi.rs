//! LEAP for a mechanism of several actuators that share one force/torque sensor.
//!
//! The paper's 6-DoF wrist uses "a single set of 30 latent clusters, with different
//! weightings for every constituent actuator": one encoder, one wrench predictor and one
//! ensemble, trained on single actuators. What is measured, though, is only the total
//! wrench on the common sensor under the mechanism's base. So for actuator a and member
//! i, the member's predicted wrench (at the actuator's base, in its base frame) is carried
//! into the common frame by the adjoint of `T_common^{base_a}` (which may change with
//! every sample: a servo turns the base), and the total is modelled per component c as
//! `y_c = sum_a sum_i w_{a,i,c} [Ad*(T_a) W(P_a, z_i)]_c`.
//!
//! Adaptation is then one least squares per wrench component over A x K weights, solved
//! by the single-actuator solver ([`crate::solve_ensemble_weights`]) with the A x K carried
//! members as its columns, so conditioning report, ridge fallback, blocked
//! cross-validation and their notes are exactly those of the single actuator. One detail:
//! that solver shrinks towards the uniform weights `1/(A K)`; the natural prior here is
//! every actuator at its own ensemble mean, `1/K` per member. Scaling every column by A
//! (and the solved weights back by 1/A) makes the solver's prior exactly that, and leaves
//! fit, residual and condition number unchanged (a penalty scaled by A^2 is the same GCV
//! or cross-validation path).
//!
//! Nothing here knows what the actuators or the mechanism are: callers give, per actuator
//! and sample, the LEAP input pose (top in the actuator's own, possibly servo-turned,
//! base frame) and the transform of that base into the common frame.

use crate::adapt::{ensemble_forward, AdaptTimings, EnsembleWeights, WEIGHTS_FORMAT_VERSION};
use crate::bundle::write_atomic;
use crate::features::{build_inputs, check_wrenches, WRENCH_DIM};
use crate::{solve_ensemble_weights, AdaptConfig, LeapError, LeapModel, Pose, Wrench};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::Instant;

/// One actuator's inputs over a stretch of samples.
#[derive(Clone, Copy, Debug)]
pub struct ActuatorInputs<'a> {
    /// `T_base^top` of this actuator per sample: exactly what LEAP takes for one actuator.
    pub poses: &'a [Pose],
    /// Extra inputs (servo angle) when the model was trained with them.
    pub extra: Option<&'a [f64]>,
    /// `T_common^base` per sample: the actuator's base frame (as its LEAP input sees it) in
    /// the common sensor frame. Carries the member wrenches into the common frame.
    pub t_common_base: &'a [Pose],
}

/// An adaptation window of a multi-actuator mechanism: every actuator's inputs and the
/// total reference wrench in the common frame (an F/T sensor, or a known payload's
/// gravity wrench from [`crate::reference`]).
#[derive(Clone, Copy, Debug)]
pub struct MultiWindow<'a> {
    pub actuators: &'a [ActuatorInputs<'a>],
    pub wrenches: &'a [Wrench],
}

/// Per-actuator, per-member, per-component weights: `actuators[a].weights[i][c]`. Each
/// actuator's entry is an ordinary [`EnsembleWeights`] (same model identity checks), but
/// its component c weighs the members' wrenches *after* carrying them into the common
/// frame, so it is not a single-actuator adaptation of that actuator on its own.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MultiEnsembleWeights {
    pub format_version: u32,
    /// What the weights combine into (always "common-frame total wrench").
    pub output: String,
    /// Optional names of the actuators (e.g. mechanism slots), same order as `actuators`.
    #[serde(default)]
    pub actuator_names: Vec<String>,
    pub actuators: Vec<EnsembleWeights>,
}

pub const MULTI_WEIGHTS_FORMAT_VERSION: u32 = 1;
const MULTI_OUTPUT: &str = "common-frame total wrench";

impl MultiEnsembleWeights {
    pub fn actuator_count(&self) -> usize {
        self.actuators.len()
    }

    /// JSON, written to a temporary file in the same folder and renamed.
    pub fn save(&self, path: &Path) -> Result<(), LeapError> {
        let bytes = serde_json::to_vec_pretty(self)
            .map_err(|e| LeapError::file(path, format!("cannot serialise weights: {e}")))?;
        write_atomic(path, &bytes)
    }

    pub fn load(path: &Path) -> Result<MultiEnsembleWeights, LeapError> {
        let bytes = std::fs::read(path).map_err(|e| LeapError::io(path, e))?;
        let w: MultiEnsembleWeights = serde_json::from_slice(&bytes).map_err(|e| {
            LeapError::file(
                path,
                format!("not a multi-actuator ensemble weights file: {e}"),
            )
        })?;
        if w.format_version != MULTI_WEIGHTS_FORMAT_VERSION {
            return Err(LeapError::file(
                path,
                format!(
                    "format version {} (this build reads {MULTI_WEIGHTS_FORMAT_VERSION})",
                    w.format_version
                ),
            ));
        }
        if w.actuators.is_empty() {
            return Err(LeapError::file(path, "no actuators"));
        }
        if !w.actuator_names.is_empty() && w.actuator_names.len() != w.actuators.len() {
            return Err(LeapError::file(
                path,
                format!(
                    "{} actuator names for {} actuators",
                    w.actuator_names.len(),
                    w.actuators.len()
                ),
            ));
        }
        for (a, e) in w.actuators.iter().enumerate() {
            if e.weights.len() != e.members {
                return Err(LeapError::file(
                    path,
                    format!(
                        "actuator {a}: {} weight rows for {} members",
                        e.weights.len(),
                        e.members
                    ),
                ));
            }
            if let Some(i) = e
                .weights
                .iter()
                .position(|r| r.iter().any(|v| !v.is_finite()))
            {
                return Err(LeapError::file(
                    path,
                    format!("actuator {a}: non-finite weight for member {i}"),
                ));
            }
        }
        Ok(w)
    }

    /// Refuses weights fitted on another model, or for another number of actuators.
    pub fn check(&self, model: &LeapModel, actuators: usize) -> Result<(), LeapError> {
        if self.actuators.len() != actuators {
            return Err(LeapError::Mismatch(format!(
                "weights are for {} actuators, the data has {actuators}",
                self.actuators.len()
            )));
        }
        for e in &self.actuators {
            e.check_model(model)?;
        }
        Ok(())
    }

    /// Every actuator at its ensemble mean (`1/K` per member and component): the
    /// prediction of the trained model before any adaptation.
    pub fn uniform(model: &LeapModel, actuators: usize) -> Result<MultiEnsembleWeights, LeapError> {
        let ens = model.ensemble().ok_or(LeapError::NoEnsemble)?;
        let one = EnsembleWeights {
            format_version: WEIGHTS_FORMAT_VERSION,
            scheme_name: model.scheme.name.clone(),
            scheme_dim: model.scheme.dim,
            model_fingerprint: model.fingerprint(),
            members: ens.k,
            weights: vec![[1.0 / ens.k as f64; 6]; ens.k],
        };
        Ok(MultiEnsembleWeights {
            format_version: MULTI_WEIGHTS_FORMAT_VERSION,
            output: MULTI_OUTPUT.into(),
            actuator_names: Vec::new(),
            actuators: vec![one; actuators],
        })
    }
}

/// Result of [`adapt_multi`]; fields as in [`crate::Adaptation`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MultiAdaptation {
    pub weights: MultiEnsembleWeights,
    /// Condition number per component of the N x (A K) matrix of carried members.
    pub condition_number: [f64; 6],
    pub residual_rms: [f64; 6],
    pub ridge_lambda: Option<[f64; 6]>,
    /// `ensemble_forward_s` covers the A x K member evaluations and carrying them into
    /// the common frame.
    pub timings: AdaptTimings,
    pub samples: usize,
    pub actuators: usize,
    pub notes: Vec<String>,
}

/// Wrench `w` (force, torque about the origin of frame B, expressed in B) expressed in
/// frame C with torque about C's origin, for `t_c_b = T_C^B` (maps B coordinates to C):
/// `f_C = R f_B`, `tau_C = R tau_B + p x f_C` (the transposed inverse adjoint of SE(3)).
pub fn carry_wrench(t_c_b: &Pose, w: &Wrench) -> Wrench {
    let r = t_c_b.rotation;
    let p = t_c_b.translation.vector;
    let f = r * nalgebra::Vector3::new(w[0], w[1], w[2]);
    let tau = r * nalgebra::Vector3::new(w[3], w[4], w[5]) + p.cross(&f);
    [f.x, f.y, f.z, tau.x, tau.y, tau.z]
}

/// Checks the actuators' inputs and returns the common sample count.
fn check_actuators(actuators: &[ActuatorInputs], what: &str) -> Result<usize, LeapError> {
    let first = actuators
        .first()
        .ok_or_else(|| LeapError::invalid(what, "no actuators"))?;
    let n = first.poses.len();
    if n == 0 {
        return Err(LeapError::invalid(what, "no samples"));
    }
    for (a, act) in actuators.iter().enumerate() {
        if act.poses.len() != n {
            return Err(LeapError::dim(
                format!("{what}: poses of actuator {a} vs actuator 0"),
                n,
                act.poses.len(),
            ));
        }
        if act.t_common_base.len() != n {
            return Err(LeapError::dim(
                format!("{what}: base transforms of actuator {a} vs its poses"),
                n,
                act.t_common_base.len(),
            ));
        }
        for (s, t) in act.t_common_base.iter().enumerate() {
            let v = t.translation.vector;
            let q = t.rotation.coords;
            if let Some(bad) = v.iter().chain(q.iter()).find(|x| !x.is_finite()) {
                return Err(LeapError::NonFinite {
                    what: format!("{what}: base transform of actuator {a}"),
                    index: s,
                    value: *bad,
                });
            }
        }
    }
    Ok(n)
}

/// Every actuator's K members over the samples, carried into the common frame, physical
/// units, column-major over (actuator, member): `out[((a * K + i) * n + s) * 6 + c]`.
/// Public so that callers (benchmarks, tests, the CLI's diagnostics) see exactly the
/// matrix that [`adapt_multi`] solves.
pub fn carried_member_outputs(
    model: &LeapModel,
    actuators: &[ActuatorInputs],
) -> Result<Vec<f32>, LeapError> {
    let (out, _) = carried_members_timed(model, actuators, "multi-actuator input")?;
    Ok(out)
}

/// As [`carried_member_outputs`], plus the preprocessing time.
fn carried_members_timed(
    model: &LeapModel,
    actuators: &[ActuatorInputs],
    what: &str,
) -> Result<(Vec<f32>, f64), LeapError> {
    let t0 = Instant::now();
    let ens = model.ensemble().ok_or(LeapError::NoEnsemble)?;
    let n = check_actuators(actuators, what)?;
    let na = actuators.len();
    let f = model.feature_dim();
    // All actuators as one long window: one forward pass shares the first layer and
    // keeps every core busy.
    let mut x = Vec::with_capacity(na * n * f);
    for (a, act) in actuators.iter().enumerate() {
        x.extend(build_inputs(
            act.poses,
            act.extra,
            model.extra_dim,
            &model.input_norm,
            &format!("{what}, actuator {a}"),
        )?);
    }
    let pre_s = t0.elapsed().as_secs_f64();
    let k = ens.k;
    let raw = ensemble_forward(model, &x, na * n, &ens.centroids, k);
    // raw[(i * na*n + a*n + s) * 6 + c] -> out[((a*k + i) * n + s) * 6 + c], carried.
    let mut out = vec![0.0f32; na * k * n * WRENCH_DIM];
    out.par_chunks_mut(n * WRENCH_DIM)
        .enumerate()
        .for_each(|(col, dst)| {
            let (a, i) = (col / k, col % k);
            let src = &raw[(i * na * n + a * n) * WRENCH_DIM..(i * na * n + (a + 1) * n) * 6];
            let tf = actuators[a].t_common_base;
            for s in 0..n {
                let w: Wrench = std::array::from_fn(|c| src[s * 6 + c] as f64);
                let wc = carry_wrench(&tf[s], &w);
                for c in 0..6 {
                    dst[s * 6 + c] = wc[c] as f32;
                }
            }
        });
    Ok((out, pre_s))
}

/// Fits A x K weights per wrench component so that the weighted, carried members
/// reproduce the window's total reference wrench (see the module docs).
pub fn adapt_multi(
    model: &LeapModel,
    window: &MultiWindow,
    cfg: &AdaptConfig,
) -> Result<MultiAdaptation, LeapError> {
    let t0 = Instant::now();
    let ens = model.ensemble().ok_or(LeapError::NoEnsemble)?;
    let n = check_actuators(window.actuators, "multi-actuator adaptation window")?;
    check_wrenches(window.wrenches, n, "multi-actuator adaptation window")?;
    let na = window.actuators.len();
    let (mut members, pre_s) =
        carried_members_timed(model, window.actuators, "multi-actuator adaptation window")?;
    let t_fwd = Instant::now();
    let scale = na as f32;
    members.par_iter_mut().for_each(|v| *v *= scale);
    let columns = na * ens.k;
    let s = solve_ensemble_weights(&members, columns, window.wrenches, cfg)?;
    let t_end = Instant::now();
    let fingerprint = model.fingerprint();
    let actuators = (0..na)
        .map(|a| EnsembleWeights {
            format_version: WEIGHTS_FORMAT_VERSION,
            scheme_name: model.scheme.name.clone(),
            scheme_dim: model.scheme.dim,
            model_fingerprint: fingerprint.clone(),
            members: ens.k,
            weights: s.weights[a * ens.k..(a + 1) * ens.k]
                .iter()
                .map(|r| std::array::from_fn(|c| r[c] * na as f64))
                .collect(),
        })
        .collect();
    let mut notes = s.notes;
    if s.ridge_lambda.is_some() {
        notes.push(format!(
            "{na} actuators x {} members = {columns} weights per component; ridge shrinks towards \
             every actuator at its ensemble mean",
            ens.k
        ));
    }
    let total = (t_end - t0).as_secs_f64();
    let solve_s = (t_end - t_fwd).as_secs_f64();
    Ok(MultiAdaptation {
        weights: MultiEnsembleWeights {
            format_version: MULTI_WEIGHTS_FORMAT_VERSION,
            output: MULTI_OUTPUT.into(),
            actuator_names: Vec::new(),
            actuators,
        },
        condition_number: s.condition_number,
        residual_rms: s.residual_rms,
        ridge_lambda: s.ridge_lambda,
        timings: AdaptTimings {
            preprocessing_s: pre_s,
            ensemble_forward_s: total - solve_s - pre_s,
            solve_s,
            total_s: total,
        },
        samples: n,
        actuators: na,
        notes,
    })
}

/// The weighted sum of carried members from [`carried_member_outputs`].
pub fn combine_carried(
    members: &[f32],
    n: usize,
    w: &MultiEnsembleWeights,
) -> Result<Vec<Wrench>, LeapError> {
    let k = w.actuators.first().map(|e| e.members).unwrap_or(0);
    let cols = w.actuators.len() * k;
    if members.len() != cols * n * 6 {
        return Err(LeapError::dim(
            "carried member outputs (actuators x members x samples x 6)",
            cols * n * 6,
            members.len(),
        ));
    }
    let mut out = vec![[0.0f64; 6]; n];
    for (a, e) in w.actuators.iter().enumerate() {
        for (i, wi) in e.weights.iter().enumerate() {
            let m = &members[(a * k + i) * n * 6..(a * k + i + 1) * n * 6];
            for (o, r) in out.iter_mut().zip(m.chunks_exact(6)) {
                for c in 0..6 {
                    o[c] += wi[c] * r[c] as f64;
                }
            }
        }
    }
    Ok(out)
}

/// Predicted total wrench in the common frame, batched.
pub fn predict_multi(
    model: &LeapModel,
    w: &MultiEnsembleWeights,
    actuators: &[ActuatorInputs],
) -> Result<Vec<Wrench>, LeapError> {
    w.check(model, actuators.len())?;
    let n = check_actuators(actuators, "multi-actuator prediction input")?;
    let members = carried_member_outputs(model, actuators)?;
    combine_carried(&members, n, w)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

    #[test]
    fn carried_wrench_matches_a_hand_computed_case() {
        // Base B turned 90 degrees about z and lifted/shifted: p = (0.1, 0, 0.05).
        let t = Isometry3::from_parts(
            Translation3::new(0.1, 0.0, 0.05),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2),
        );
        // 2 N along x_B and 0.3 N m about z_B.
        let w = carry_wrench(&t, &[2.0, 0.0, 0.0, 0.0, 0.0, 0.3]);
        // x_B = y_C, so f_C = (0, 2, 0). tau_C = (0, 0, 0.3) + (0.1, 0, 0.05) x (0, 2, 0)
        //   = (0, 0, 0.3) + (0*0 - 0.05*2, 0.05*0 - 0.1*0, 0.1*2 - 0*0) = (-0.1, 0, 0.5).
        let expect = [0.0, 2.0, 0.0, -0.1, 0.0, 0.5];
        for c in 0..6 {
            assert!((w[c] - expect[c]).abs() < 1e-12, "component {c}: {w:?}");
        }
        // Carrying there and back is the identity.
        let back = carry_wrench(&t.inverse(), &w);
        for c in 0..6 {
            let orig = [2.0, 0.0, 0.0, 0.0, 0.0, 0.3][c];
            assert!((back[c] - orig).abs() < 1e-12);
        }
    }

    #[test]
    fn carried_torque_about_a_point_is_frame_independent() {
        // A pure force through a point q gives zero torque about q in any frame.
        let t = Isometry3::new(
            Vector3::new(0.03, -0.02, 0.07),
            Vector3::new(0.2, -0.4, 1.1),
        );
        let f_b = Vector3::new(0.5, -1.0, 3.0);
        let q_b = Vector3::new(0.01, 0.02, -0.03);
        let tau_b = q_b.cross(&f_b);
        let w = carry_wrench(&t, &[f_b.x, f_b.y, f_b.z, tau_b.x, tau_b.y, tau_b.z]);
        let q_c = (t * nalgebra::Point3::from(q_b)).coords;
        let f_c = Vector3::new(w[0], w[1], w[2]);
        let tau_about_q = Vector3::new(w[3], w[4], w[5]) - q_c.cross(&f_c);
        assert!(tau_about_q.norm() < 1e-12, "{tau_about_q:?}");
    }
}
