//! The wrist under a growing load on both models, until each folds: the
//! production statics against the reference wrist beyond its rest.
//!
//! The rest check ([`super::reference_statics::rest_equilibria`]) compares the
//! two wrists where their HSAs carry only the platform's weight; the
//! per-pose check ([`super::reference_check`]) compares each HSA's wrench at
//! the production's recorded poses. Neither says whether the production
//! wrist stands where the reference one does once a hand or a payload leans
//! on it, nor where each folds: the question a user asks before putting a
//! payload on the wrist, and where a leaning HSA's buckling matters most
//! (docs/twin.md section 23).
//!
//! From the unloaded rest (servos at 0; the reference continued from the
//! production's rest pose, as the rest check does), the external wrench is
//! brought on in equal steps; each model continues from its own last
//! equilibrium (the reference HSAs keep their branches), and stops at the
//! first step its Newton finds no equilibrium: it "stands to" the last share
//! of the load it carried, refined by bisection between that step and the
//! one before (each try from the last standing state, so a step that was
//! merely too large for Newton does not count as a fold). Newton failing is not proof that no equilibrium
//! exists; near a fold both solvers fail first, so each failure's message is
//! kept.

use nalgebra::Isometry3;
use serde::Serialize;

use crate::error::SimError;
use crate::wrist::reference_statics::ReferenceWrist;
use crate::wrist::statics::WristModel;
use crate::Progress;

/// Most steps a ramp may take (each costs the reference wrist a few seconds).
pub const MAX_RAMP_STEPS: usize = 1000;
/// Bisections between a wrist's last standing step and its first failing
/// one: the share of the load it stands to, to a sixteenth of a step.
pub const FOLD_BISECTIONS: usize = 4;

/// What to ramp.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LoadRampConfig {
    /// The full external wrench on the platform, `[fx fy fz tx ty tz]` [N,
    /// N m], base frame, torque about the platform origin (as
    /// [`WristModel::equilibrium`] takes it; a payload of mass `m` at the
    /// platform origin is `[0 0 -9.81 m 0 0 0]`).
    pub external: [f64; 6],
    /// Equal steps from no load to the full one.
    pub steps: usize,
}

/// One share of the load on both wrists.
#[derive(Clone, Debug, Serialize)]
pub struct LoadRampStep {
    /// Share of the full load (0 at rest).
    pub fraction: f64,
    /// Platform pose on the production twins, while they stand.
    pub production: Option<Isometry3<f64>>,
    /// Platform pose on the references, while they stand.
    pub reference: Option<Isometry3<f64>>,
    /// Position and rotation (rotation-vector norm) of the reference's pose
    /// relative to the production's [m, rad], where both stand.
    pub position_difference_m: Option<f64>,
    pub rotation_difference_rad: Option<f64>,
}

/// Both wrists along the ramp.
#[derive(Clone, Debug, Serialize)]
pub struct LoadRamp {
    pub config: LoadRampConfig,
    /// Step 0 (rest) first.
    pub steps: Vec<LoadRampStep>,
    /// The largest share of the load each carried (0: not even the rest;
    /// 1: all of it), between the steps where it folded located by
    /// [`FOLD_BISECTIONS`] bisections, each from the last standing state.
    pub production_stands_to: f64,
    pub reference_stands_to: f64,
    /// Why each stopped, where it did.
    pub production_failure: Option<String>,
    pub reference_failure: Option<String>,
}

/// Ramps `cfg.external` onto `model`'s wrist and onto its reference wrist.
pub fn load_ramp(
    model: &WristModel,
    cfg: &LoadRampConfig,
    progress: &dyn Progress,
) -> Result<LoadRamp, SimError> {
    let invalid = |message: String| SimError::InvalidSpec {
        what: "wrist load ramp".into(),
        message,
    };
    if cfg.external.iter().any(|v| !v.is_finite()) {
        return Err(invalid(format!(
            "the load {:?} is not finite",
            cfg.external
        )));
    }
    if cfg.steps == 0 || cfg.steps > MAX_RAMP_STEPS {
        return Err(invalid(format!(
            "{} steps: must be 1 to {MAX_RAMP_STEPS}",
            cfg.steps
        )));
    }
    let m = model.mechanism();
    let servo = vec![0.0; m.actuator_count()];
    let mut reference_wrist = ReferenceWrist::new(model)?;
    let mut production: Option<Isometry3<f64>> = None;
    let mut reference: Option<Isometry3<f64>> = None;
    let (mut production_failure, mut reference_failure) = (None, None);
    let (mut production_stands_to, mut reference_stands_to) = (0.0, 0.0);
    let at = |fraction: f64| cfg.external.map(|v| v * fraction);
    let failed =
        |fraction: f64, e: SimError| format!("at {:.2}% of the load: {e}", fraction * 100.0);
    let mut steps = Vec::with_capacity(cfg.steps + 1);
    progress.start("wrist load ramp", cfg.steps as u64 + 1);
    for k in 0..=cfg.steps {
        let fraction = k as f64 / cfg.steps as f64;
        let load = at(fraction);
        if k == 0 || production.is_some() {
            match model.equilibrium(&servo, &|_| load, production.as_ref()) {
                Ok(e) => {
                    production = Some(e.t_base_platform);
                    production_stands_to = fraction;
                }
                Err(e) => {
                    // between the last standing step and this one
                    let (mut lo, mut hi, mut last) = (production_stands_to, fraction, production);
                    let mut why = failed(fraction, e);
                    for _ in 0..FOLD_BISECTIONS {
                        let mid = 0.5 * (lo + hi);
                        let load = at(mid);
                        match model.equilibrium(&servo, &|_| load, last.as_ref()) {
                            Ok(e) => (lo, last) = (mid, Some(e.t_base_platform)),
                            Err(e) => (hi, why) = (mid, failed(mid, e)),
                        }
                    }
                    production = None;
                    production_stands_to = lo;
                    production_failure = Some(why);
                }
            }
        }
        if k == 0 || reference.is_some() {
            let start = match (&reference, &production) {
                (Some(r), _) => *r,
                (None, Some(p)) => *p,
                (None, None) => m.rest_platform_pose(),
            };
            // the references move as they search: a failed step starts over
            // from a copy of the last standing ones
            let standing = reference_wrist.clone();
            match reference_wrist.equilibrium(&servo, &load, &start) {
                Ok(e) => {
                    reference = Some(e.t_base_platform);
                    reference_stands_to = fraction;
                }
                Err(e) => {
                    let (mut lo, mut hi) = (reference_stands_to, fraction);
                    let (mut good, mut from) = (standing, start);
                    let mut why = failed(fraction, e);
                    for _ in 0..FOLD_BISECTIONS {
                        let mid = 0.5 * (lo + hi);
                        let mut trial = good.clone();
                        match trial.equilibrium(&servo, &at(mid), &from) {
                            Ok(e) => (lo, good, from) = (mid, trial, e.t_base_platform),
                            Err(e) => (hi, why) = (mid, failed(mid, e)),
                        }
                    }
                    reference = None;
                    reference_stands_to = lo;
                    reference_failure = Some(why);
                }
            }
        }
        let (dp, dr) = match (&production, &reference) {
            (Some(p), Some(r)) => (
                Some((r.translation.vector - p.translation.vector).norm()),
                Some((p.inverse() * r).rotation.angle()),
            ),
            _ => (None, None),
        };
        steps.push(LoadRampStep {
            fraction,
            production,
            reference,
            position_difference_m: dp,
            rotation_difference_rad: dr,
        });
        progress.inc(1);
        if production.is_none() && reference.is_none() {
            break;
        }
    }
    progress.finish();
    Ok(LoadRamp {
        config: cfg.clone(),
        steps,
        production_stands_to,
        reference_stands_to,
        production_failure,
        reference_failure,
    })
}
