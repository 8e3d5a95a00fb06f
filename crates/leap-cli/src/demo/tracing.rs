//! `leap demo tracing`: the paper's tracing task on the simulated wrist, in the
//! three conditions of its figure "Tracing Task Demonstration".
//!
//! One wrist (six seeded HSA specimens on the paper's mechanism) is built
//! twice: undamaged, and with one HSA burned and another cut (the paper's
//! damaged wrist). A 60 s adaptation window is recorded on each (camera, servo
//! feedback and the base F/T sensor on) and six-actuator LEAP weights are
//! fitted to it. The arm then traces the contour of `leap_sim::tracing`,
//! steered by LEAP's estimate of the base wrench from the camera pose and the
//! servo readings alone:
//!
//! * `undamaged`: undamaged wrist, weights adapted on it;
//! * `damaged_unadapted`: damaged wrist, the undamaged wrist's weights;
//! * `damaged_adapted`: damaged wrist, weights adapted on its own window.
//!
//! The controller (gains, speed) was tuned against an ideal F/T reading and
//! is the same in all three. Its target force is set as an operator sets it on
//! the real rig, where the PID acts on LEAP's estimate, whose scale is only
//! "force-like": on the undamaged wrist alone, with its own weights, over
//! trials with seeds of their own, the candidate target with the most contact
//! is kept ([`tune_target_force`]), then used in every condition. Each
//! condition runs `trials` trials whose seeds vary the camera noise and the
//! start offset. Output: the `tracing` section of report.json
//! ([`run_tracing`]) and `tracing_trajectories.png`.

use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use leap_hsa::{DamageState, Handedness, HsaSpec, Specimen};
use leap_mechanism::{Mechanism, SlotHandedness};
use leap_method::multi::{
    adapt_multi, predict_multi, ActuatorInputs, MultiEnsembleWeights, MultiWindow,
};
use leap_method::{AdaptConfig, LeapModel};
use leap_sim::tracing::{run_trial, Contour, Outcome, TracingSpec, TracingTrial, WristReadings};
use leap_sim::wrist::{
    record_wrist, WristModel, WristRecordSpec, WristSpec, STANDARD_GRAVITY_MPS2,
};
use nalgebra::{Isometry3, Vector3};
use serde_json::{json, Value};

use crate::progress::CliProgress;

/// The three conditions, in report order.
pub const CONDITIONS: [&str; 3] = ["undamaged", "damaged_unadapted", "damaged_adapted"];

/// Everything that decides the tracing part's numbers (written into the report).
#[derive(Clone, Debug, serde::Serialize)]
pub struct TracingSettings {
    pub seed: u64,
    pub trials: usize,
    /// Adaptation window recorded on each wrist.
    pub window_s: f64,
    /// The damaged wrist: (HSA slot, damage) pairs applied to the undamaged one.
    pub damages: Vec<(usize, String)>,
    /// Task, contact, mount and controller (trial seeds are derived from `seed`);
    /// the controller's target force is the tuned one once [`run_tracing`] ran.
    pub task: TracingSpec,
    /// Target forces tried on the undamaged wrist, on LEAP's estimate [N].
    pub target_force_candidates_n: Vec<f64>,
    /// Trials per candidate (seeds apart from the conditions' trials).
    pub tuning_trials: usize,
}

impl TracingSettings {
    /// The demo's defaults; `quick` shortens the path and the window (numbers
    /// are then not meaningful).
    pub fn new(seed: u64, quick: bool) -> TracingSettings {
        let mut task = TracingSpec::default();
        let mut window_s = 60.0;
        let mut trials = 3;
        // from the ideal-sensor tuning's 1 N down by about 1/sqrt(2) a step
        let mut candidates = vec![1.0, 0.7, 0.5, 0.35, 0.25];
        let mut tuning_trials = 2;
        if quick {
            task.contour.span_x_m = 0.04;
            window_s = 4.0;
            trials = 1;
            candidates = vec![1.0, 0.5];
            tuning_trials = 1;
        }
        TracingSettings {
            seed,
            trials,
            window_s,
            damages: vec![(1, "B A1".to_string()), (4, "VC B4".to_string())],
            task,
            target_force_candidates_n: candidates,
            tuning_trials,
        }
    }
}

/// LEAP's base-wrench estimate from the wrist's own readings (camera pose and
/// servo feedback): the per-HSA inputs through the mechanism, every member
/// carried to the F/T frame and weighted.
pub fn leap_estimator<'a>(
    model: &'a LeapModel,
    weights: &'a MultiEnsembleWeights,
    mechanism: &'a Mechanism,
) -> impl FnMut(&WristReadings<'_>) -> Result<[f64; 6], String> + 'a {
    let n = mechanism.actuator_count();
    let uses_servo = model.extra_dim() > 0;
    move |r: &WristReadings<'_>| {
        let servo = r.servo_rad_sensed;
        let inputs = mechanism.actuator_inputs(r.t_base_platform_sensed, servo);
        let bases: Vec<Isometry3<f64>> = (0..n)
            .map(|i| mechanism.t_base_actuator(i, servo.get(i).copied().unwrap_or(0.0)))
            .collect();
        let acts: Vec<ActuatorInputs> = (0..n)
            .map(|i| ActuatorInputs {
                poses: std::slice::from_ref(&inputs[i]),
                extra: if uses_servo {
                    servo.get(i..i + 1)
                } else {
                    None
                },
                t_common_base: std::slice::from_ref(&bases[i]),
            })
            .collect();
        predict_multi(model, weights, &acts)
            .map(|w| w[0])
            .map_err(|e| e.to_string())
    }
}

/// Mean and per-trial summary of one condition.
fn condition_json(trials: &[TracingTrial]) -> Value {
    let n = trials.len().max(1) as f64;
    let mean = |f: &dyn Fn(&TracingTrial) -> f64| trials.iter().map(f).sum::<f64>() / n;
    json!({
        "contact_fraction": mean(&|t| t.contact_fraction),
        "completed_fraction": mean(&|t| t.completed_fraction),
        "completed_trials": trials.iter().filter(|t| t.outcome.completed()).count(),
        "force_estimate_mae_n": mean(&|t| t.force_estimate_mae_n),
        "trials": trials.iter().map(|t| json!({
            "contact_fraction": t.contact_fraction,
            "completed_fraction": t.completed_fraction,
            "outcome": outcome_name(&t.outcome),
            "outcome_detail": outcome_detail(&t.outcome),
            "duration_s": t.t_s.last().copied().unwrap_or(0.0),
            "force_estimate_mae_n": t.force_estimate_mae_n,
            "mean_normal_force_in_contact_n": mean_in_contact(t),
        })).collect::<Vec<_>>(),
    })
}

fn outcome_detail(o: &Outcome) -> String {
    match o {
        Outcome::WristOverload(m) => m.clone(),
        _ => String::new(),
    }
}

fn outcome_name(o: &Outcome) -> &'static str {
    match o {
        Outcome::Completed => "completed",
        Outcome::LostContour => "lost_contour",
        Outcome::ExcessForce => "excess_force",
        Outcome::WristOverload(_) => "wrist_overload",
        Outcome::TimedOut => "timed_out",
    }
}

fn mean_in_contact(t: &TracingTrial) -> f64 {
    let (s, c) = t
        .normal_force_n
        .iter()
        .zip(&t.in_contact)
        .filter(|(_, &c)| c)
        .fold((0.0, 0usize), |(s, c), (f, _)| (s + f, c + 1));
    if c == 0 {
        0.0
    } else {
        s / c as f64
    }
}

/// The report's `tracing` section from the trials of each condition.
pub fn report_json(
    settings: &TracingSettings,
    results: &[(String, Vec<TracingTrial>)],
    extra: Value,
) -> Value {
    let mut fractions = serde_json::Map::new();
    let mut conditions = serde_json::Map::new();
    for (name, trials) in results {
        let c = condition_json(trials);
        fractions.insert(name.clone(), c["contact_fraction"].clone());
        conditions.insert(name.clone(), c);
    }
    json!({
        "contact_fraction": fractions,
        "trials": settings.trials,
        "conditions": conditions,
        "paper": {
            "contact_fraction": {"undamaged": 0.85, "damaged_adapted": 0.85},
            "damaged_unadapted": "maintains contact only briefly, fails before the end of the contour",
            "trials": 3,
        },
        "settings": settings,
        "details": extra,
    })
}

/// Writes `tracing_trajectories.png`: the contour seen from above with the
/// first trial's tip path of each condition, and the true normal force along
/// the path.
pub fn plot_trajectories(
    path: &Path,
    contour: &Contour,
    results: &[(String, Vec<TracingTrial>)],
    target_force_n: f64,
) -> Result<()> {
    use crate::plot::{Panel, Series};
    use plotters::style::RGBColor;
    let colors = [
        RGBColor(26, 110, 190),
        RGBColor(215, 48, 39),
        RGBColor(26, 150, 65),
    ];
    let wall: Vec<(f64, f64)> = contour
        .path_xy(1e-3)
        .iter()
        .map(|p| (p[0] * 1e3, p[1] * 1e3))
        .collect();
    let mut top = vec![Series {
        label: "contour (face at stylus height)".into(),
        points: wall,
        color: RGBColor(60, 60, 60),
    }];
    let mut force = vec![Series {
        label: format!("target {target_force_n} N (on LEAP's estimate)"),
        points: vec![
            (0.0, target_force_n),
            (contour.length_m() * 1e3, target_force_n),
        ],
        color: RGBColor(60, 60, 60),
    }];
    for (k, (name, trials)) in results.iter().enumerate() {
        let Some(t) = trials.first() else { continue };
        let color = colors[k % colors.len()];
        let label = format!(
            "{name}: {:.0}% in contact, {}",
            t.contact_fraction * 100.0,
            outcome_name(&t.outcome)
        );
        top.push(Series {
            label: label.clone(),
            points: t
                .tip_world_m
                .iter()
                .map(|p| (p[0] * 1e3, p[1] * 1e3))
                .collect(),
            color,
        });
        force.push(Series {
            label,
            points: t
                .progress_m
                .iter()
                .zip(&t.normal_force_n)
                .map(|(s, f)| (s * 1e3, *f))
                .collect(),
            color,
        });
    }
    let panels = vec![
        Panel {
            title: "Stylus tip over the contour (top view, first trial of each condition)".into(),
            x_label: "x [mm]".into(),
            y_label: "y [mm]".into(),
            series: top,
        },
        Panel {
            title: "True normal force along the path".into(),
            x_label: "progress along the contour [mm]".into(),
            y_label: "normal force [N]".into(),
            series: force,
        },
    ];
    crate::plot::line_panels(path, "Tracing task", &panels, 1)
}

/// Runs the three conditions' trials on prepared wrists and estimators.
pub fn run_conditions(
    settings: &TracingSettings,
    wrists: [&dyn leap_sim::tracing::PassiveWrist; 3],
    estimators: [&mut leap_sim::tracing::WrenchEstimator<'_>; 3],
    progress: &CliProgress,
) -> Result<Vec<(String, Vec<TracingTrial>)>> {
    progress.start_phase("tracing", (3 * settings.trials) as u64);
    let mut out = Vec::new();
    for ((name, wrist), est) in CONDITIONS.iter().zip(wrists).zip(estimators) {
        let mut trials = Vec::new();
        for t in 0..settings.trials {
            let spec = TracingSpec {
                seed: trial_seed(settings.seed, t),
                ..settings.task.clone()
            };
            let trial = run_trial(wrist, &spec, &mut *est)
                .with_context(|| format!("tracing trial {t} of condition {name}"))?;
            progress.set_message(&format!(
                "{name} trial {t}: {:.0}% in contact",
                trial.contact_fraction * 100.0
            ));
            progress.advance(1);
            trials.push(trial);
        }
        out.push((name.to_string(), trials));
    }
    progress.finish_phase();
    Ok(out)
}

/// Trial t's seed: the same in every condition, so conditions differ only in
/// the wrist and the weights.
pub fn trial_seed(seed: u64, t: usize) -> u64 {
    seed.wrapping_mul(0x9e37_79b9_7f4a_7c15)
        .wrapping_add(0x7ace_0000 + t as u64)
}

/// Tuning trial t's seed: never one of the conditions' trial seeds (those
/// take t below 4096), so the target is not chosen on the trials it is
/// judged on.
pub fn tuning_seed(seed: u64, t: usize) -> u64 {
    trial_seed(seed, 4096 + t)
}

/// How the target force was chosen: contact per candidate on the undamaged
/// wrist, and the one kept.
#[derive(Clone, Debug, serde::Serialize)]
pub struct TargetTuning {
    pub candidates_n: Vec<f64>,
    /// Mean contact fraction of the tuning trials, per candidate.
    pub contact_fraction: Vec<f64>,
    /// Completed tuning trials, per candidate.
    pub completed_trials: Vec<usize>,
    pub tuning_trials: usize,
    pub seeds: Vec<u64>,
    pub chosen_target_force_n: f64,
}

/// The controller's target force for LEAP's estimate, chosen on the
/// undamaged wrist only: the candidate whose tuning trials keep the most
/// contact (ties to the larger force). Why: the PID acts on the estimate, and
/// the estimate is only "force-like" (the paper); a wrist whose estimate
/// reads low is pressed harder than the target, and the simulated wrist folds
/// under 1-2 N at the stylus, so a target set against the ideal F/T reading
/// can fail every trial of every condition and show nothing about damage.
pub fn tune_target_force(
    settings: &TracingSettings,
    undamaged: &dyn leap_sim::tracing::PassiveWrist,
    estimator: &mut leap_sim::tracing::WrenchEstimator<'_>,
    progress: &CliProgress,
) -> Result<TargetTuning> {
    let c = &settings.target_force_candidates_n;
    if c.is_empty() || settings.tuning_trials == 0 {
        anyhow::bail!("tracing target-force tuning: no candidates or no tuning trials");
    }
    if let Some(bad) = c.iter().find(|f| !(f.is_finite() && **f > 0.0)) {
        anyhow::bail!("tracing target-force candidate {bad} N: must be a positive number");
    }
    progress.start_phase(
        "tracing target tuning",
        (c.len() * settings.tuning_trials) as u64,
    );
    let seeds: Vec<u64> = (0..settings.tuning_trials)
        .map(|t| tuning_seed(settings.seed, t))
        .collect();
    let mut contact = Vec::with_capacity(c.len());
    let mut completed = Vec::with_capacity(c.len());
    for &target in c {
        let (mut sum, mut done) = (0.0, 0);
        for &seed in &seeds {
            let mut spec = TracingSpec {
                seed,
                ..settings.task.clone()
            };
            spec.controller.target_force_n = target;
            let trial = run_trial(undamaged, &spec, &mut *estimator)
                .with_context(|| format!("tracing tuning trial at {target} N (seed {seed})"))?;
            sum += trial.contact_fraction;
            done += usize::from(trial.outcome.completed());
            progress.advance(1);
        }
        let mean = sum / seeds.len() as f64;
        progress.set_message(&format!("{target} N: {:.0}% in contact", mean * 100.0));
        contact.push(mean);
        completed.push(done);
    }
    progress.finish_phase();
    let mut best = 0;
    for i in 1..c.len() {
        let better = contact[i] > contact[best] + 1e-12;
        let tie_larger = (contact[i] - contact[best]).abs() <= 1e-12 && c[i] > c[best];
        if better || tie_larger {
            best = i;
        }
    }
    Ok(TargetTuning {
        candidates_n: c.clone(),
        contact_fraction: contact,
        completed_trials: completed,
        tuning_trials: settings.tuning_trials,
        seeds,
        chosen_target_force_n: c[best],
    })
}

/// The paper's wrist, HSAs drawn from `seed` (undamaged), held pointing down
/// (gravity along +z of the base frame).
pub fn undamaged_wrist(mechanism: &Mechanism, seed: u64) -> WristSpec {
    let hsas = (0..mechanism.actuator_count())
        .map(|i| {
            let mut h = HsaSpec::intact(Specimen::Seeded(specimen_seed(seed, i)));
            h.handedness = match mechanism.handedness(i) {
                SlotHandedness::Clockwise => Handedness::Clockwise,
                SlotHandedness::CounterClockwise => Handedness::CounterClockwise,
            };
            h
        })
        .collect();
    WristSpec::new(mechanism.clone(), hsas)
}

/// The same wrist with `damages` applied (slot, paper notation).
pub fn damaged_wrist(undamaged: &WristSpec, damages: &[(usize, String)]) -> Result<WristSpec> {
    let mut w = undamaged.clone();
    for (slot, d) in damages {
        let h = w
            .hsas
            .get_mut(*slot)
            .with_context(|| format!("tracing damage on HSA slot {slot}: no such slot"))?;
        h.damage = DamageState::parse(d).with_context(|| format!("tracing damage {d:?}"))?;
    }
    Ok(w)
}

/// Specimen seed of slot i: disjoint from the single-HSA campaign's seeds
/// (which are small integers) by a fixed high offset.
fn specimen_seed(seed: u64, i: usize) -> u64 {
    0x7ace_5eed_0000_0000 ^ (seed.wrapping_mul(1_000_003) + i as u64)
}

/// Records an adaptation window on a wrist (upright, teleoperated and loaded
/// by hand, instruments on) and fits six-actuator weights to its F/T channel.
pub fn adapt_on_wrist(
    model: &LeapModel,
    wrist: &WristSpec,
    seconds: f64,
    seed: u64,
) -> Result<(MultiEnsembleWeights, Value)> {
    let mut upright = wrist.clone();
    upright.gravity_in_base_mps2 = Vector3::new(0.0, 0.0, -STANDARD_GRAVITY_MPS2);
    // Stated fallback: a recording whose statics fail (a hand load the wrist
    // cannot carry) is re-recorded with the next seed, up to three times, and
    // the failures are reported with the result, as a lab would redo a take.
    let mut failures = Vec::new();
    let mut rec = None;
    for attempt in 0..3u64 {
        match record_wrist(&WristRecordSpec::new(
            upright.clone(),
            seconds,
            seed + attempt,
        )) {
            Ok(r) => {
                rec = Some(r);
                break;
            }
            Err(e) => failures.push(format!("seed {}: {e}", seed + attempt)),
        }
    }
    let Some(rec) = rec else {
        anyhow::bail!(
            "recording the tracing wrist's adaptation window failed three times: {}",
            failures.join("; ")
        );
    };
    let m = &wrist.mechanism;
    let inputs = rec.actuator_inputs_measured(m);
    let n = rec.len();
    let bases: Vec<Vec<Isometry3<f64>>> = (0..m.actuator_count())
        .map(|i| {
            rec.servo_measured_rad
                .iter()
                .map(|s| m.t_base_actuator(i, s[i]))
                .collect()
        })
        .collect();
    let servo: Vec<Vec<f64>> = (0..m.actuator_count())
        .map(|i| rec.servo_measured_rad.iter().map(|s| s[i]).collect())
        .collect();
    let uses_servo = model.extra_dim() > 0;
    let acts: Vec<ActuatorInputs> = (0..m.actuator_count())
        .map(|i| ActuatorInputs {
            poses: &inputs[i],
            extra: if uses_servo {
                Some(servo[i].as_slice())
            } else {
                None
            },
            t_common_base: &bases[i],
        })
        .collect();
    let window = MultiWindow {
        actuators: &acts,
        wrenches: &rec.base_wrench_measured,
    };
    let a = adapt_multi(model, &window, &AdaptConfig::default())
        .context("adapting six-actuator LEAP on the tracing wrist")?;
    let info = json!({
        "samples": n,
        "failed_recordings": failures,
        "condition_number": a.condition_number,
        "residual_rms": a.residual_rms,
        "ridge_lambda": a.ridge_lambda,
        "adapt_s": a.timings.total_s,
        "notes": a.notes,
    });
    Ok((a.weights, info))
}

/// The whole tracing part: wrists, adaptation windows, trials of the three
/// conditions, the PNG (in `out_dir`) and the report section.
pub fn run_tracing(
    model: &LeapModel,
    settings: &TracingSettings,
    out_dir: &Path,
    progress: &CliProgress,
) -> Result<Value> {
    let t0 = Instant::now();
    let mechanism = super::wrist::demo_mechanism()?;
    let und_spec = undamaged_wrist(&mechanism, settings.seed);
    let dam_spec = damaged_wrist(&und_spec, &settings.damages)?;
    let held = |s: &WristSpec| -> Result<WristModel> {
        let mut s = s.clone();
        s.gravity_in_base_mps2 = Vector3::new(0.0, 0.0, STANDARD_GRAVITY_MPS2);
        WristModel::build(&s).context("building the tracing wrist")
    };
    let und = held(&und_spec)?;
    let dam = held(&dam_spec)?;
    progress.start_phase("tracing adaptation", 2);
    let (w_und, info_und) =
        adapt_on_wrist(model, &und_spec, settings.window_s, settings.seed ^ 0xada9)?;
    progress.advance(1);
    let (w_dam, info_dam) =
        adapt_on_wrist(model, &dam_spec, settings.window_s, settings.seed ^ 0xada9)?;
    progress.advance(1);
    progress.finish_phase();
    let t_adapt = t0.elapsed().as_secs_f64();

    let mut e_und = leap_estimator(model, &w_und, &mechanism);
    let mut e_dam_un = leap_estimator(model, &w_und, &mechanism);
    let mut e_dam_ad = leap_estimator(model, &w_dam, &mechanism);
    let t_tune = Instant::now();
    let tuning = tune_target_force(settings, &und, &mut e_und, progress)?;
    let t_tune = t_tune.elapsed().as_secs_f64();
    let mut settings = settings.clone();
    settings.task.controller.target_force_n = tuning.chosen_target_force_n;
    let settings = &settings;
    let results = run_conditions(
        settings,
        [&und, &dam, &dam],
        [&mut e_und, &mut e_dam_un, &mut e_dam_ad],
        progress,
    )?;
    let contour = Contour::new(&settings.task.contour)?;
    std::fs::create_dir_all(out_dir)
        .with_context(|| format!("creating the report folder {}", out_dir.display()))?;
    let png = "tracing_trajectories.png";
    plot_trajectories(
        &out_dir.join(png),
        &contour,
        &results,
        settings.task.controller.target_force_n,
    )?;
    let details = json!({
        "path_length_m": contour.length_m(),
        "adaptation": {"undamaged": info_und, "damaged": info_dam},
        "damaged_wrist": dam_spec.hsas.iter().map(|h| h.damage.to_string()).collect::<Vec<_>>(),
        "plot": png,
        "target_force_tuning": tuning,
        "timings_s": {"adaptation": t_adapt, "target_tuning": t_tune, "total": t0.elapsed().as_secs_f64()},
    });
    Ok(report_json(settings, &results, details))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The target force is never chosen on the trials it is judged on.
    #[test]
    fn tuning_seeds_are_not_trial_seeds() {
        for seed in [0u64, 1, 2, 17, u64::MAX] {
            let trials: std::collections::HashSet<u64> =
                (0..4096).map(|t| trial_seed(seed, t)).collect();
            for t in 0..64 {
                assert!(
                    !trials.contains(&tuning_seed(seed, t)),
                    "seed {seed}, t {t}"
                );
            }
        }
    }
}
