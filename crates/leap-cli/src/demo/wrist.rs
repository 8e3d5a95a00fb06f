//! The wrist part of `leap demo`: the paper's five-configuration study ("Wrist
//! Adaptation Performance") and adaptation from a known payload, on the simulated 6-DoF
//! wrist with the LEAP model trained on the single-HSA campaign (shared with the other
//! parts: trained once).
//!
//! Configurations, damages accumulating as in the paper's spirit (slots numbered from 0):
//! 0 undamaged; 1 a vertical cut on HSA 1; 2 plus a burn on HSA 3; 3 HSA 1's cut glued
//! back (the repair is invisible to the damage vector, not to the mechanics); 4 plus
//! damages on two more HSAs (a horizontal cut on HSA 4, a vertical cut on HSA 0).
//! Per configuration: one adaptation recording (hand-like loads, teleoperated servos,
//! sensors on) from which 6000 samples (60 s at 100 Hz) are drawn at random, and one
//! separate test recording. Weights adapted on configuration i are evaluated on the test
//! recording of every configuration j: the 5 x 5 error matrix (see docs/wrist-leap.md
//! for the exact definition of every figure).
//!
//! Payload adaptation: the same wrist in configuration 2 holds a known mass in P
//! orientations (random servo poses, the base tilted by up to 1.2 rad); the reference
//! wrench is the payload's plus the platform's gravity wrench from the measured platform
//! pose; no F/T sensor is used. For growing P, the adapted weights are evaluated on the
//! configuration's F/T test recording and beside the F/T-adapted weights.

use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use leap_hsa::{DamageCoordinate, DamageState, HsaSpec, Specimen};
use leap_mechanism::Mechanism;
use leap_method::multi::{
    adapt_multi, carried_member_outputs, combine_carried, MultiAdaptation, MultiEnsembleWeights,
    MultiWindow,
};
use leap_method::reference::{PayloadReference, PointMass};
use leap_method::{AdaptConfig, LeapModel, Pose, Wrench};
use leap_sim::wrist::sensors::WristSensors;
use leap_sim::wrist::{
    range_of_motion, record_wrist_with_progress, slot_handedness, Payload, WristModel,
    WristRecordSpec, WristRecording, WristSpec, STANDARD_GRAVITY_MPS2,
};
use nalgebra::{UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde_json::{json, Value};

use crate::cmd::wrist::{error_magnitudes, normalised_mse, random_window, WristInputs};
use crate::progress::CliProgress;

/// Motion seeds tried per recording before the study gives up.
const RECORDING_ATTEMPTS: usize = 4;

/// What decides the wrist study's numbers (written into the report).
#[derive(Clone, Debug, serde::Serialize)]
pub struct WristStudySettings {
    pub seed: u64,
    pub quick: bool,
    /// Length of each adaptation recording (s).
    pub adapt_recording_s: f64,
    /// Samples drawn at random from it (the paper: 60 s = 6000).
    pub window_samples: usize,
    /// Length of each test recording (s).
    pub test_s: f64,
    /// Numbers of payload orientations tried.
    pub payload_poses: Vec<usize>,
    /// Camera frames kept per payload orientation (100 Hz).
    pub payload_frames_per_pose: usize,
    pub payload_mass_kg: f64,
    pub payload_com_in_platform_m: [f64; 3],
    pub payload_tilt_max_rad: f64,
    /// Configuration (index) of the payload adaptation.
    pub payload_configuration: usize,
    /// Also compute the `diagnostics` section (`leap demo --wrist-diagnostics`).
    pub diagnostics: bool,
}

impl WristStudySettings {
    pub fn new(seed: u64, quick: bool) -> WristStudySettings {
        WristStudySettings {
            seed,
            quick,
            adapt_recording_s: if quick { 4.0 } else { 75.0 },
            window_samples: if quick { 300 } else { 6000 },
            test_s: if quick { 2.0 } else { 30.0 },
            payload_poses: if quick {
                vec![6, 12]
            } else {
                vec![6, 12, 24, 48, 96, 192]
            },
            payload_frames_per_pose: if quick { 3 } else { 10 },
            payload_mass_kg: 0.2,
            payload_com_in_platform_m: [0.0, 0.0, 0.03],
            payload_tilt_max_rad: 1.2,
            payload_configuration: 2,
            diagnostics: false,
        }
    }
}

/// One configuration: damages and repairs per slot, in paper notation.
struct Configuration {
    name: &'static str,
    damage: Vec<(usize, &'static str)>,
    repairs: Vec<(usize, &'static str)>,
}

fn configurations() -> Vec<Configuration> {
    vec![
        Configuration {
            name: "undamaged",
            damage: vec![],
            repairs: vec![],
        },
        Configuration {
            name: "cut HSA1",
            damage: vec![(1, "VC A1")],
            repairs: vec![],
        },
        Configuration {
            name: "+ burn HSA3",
            damage: vec![(1, "VC A1"), (3, "B C1")],
            repairs: vec![],
        },
        Configuration {
            name: "HSA1 repaired",
            damage: vec![(1, "VC A1"), (3, "B C1")],
            repairs: vec![(1, "VC A1")],
        },
        Configuration {
            name: "+ cuts HSA4, HSA0",
            damage: vec![(1, "VC A1"), (3, "B C1"), (4, "HC B3"), (0, "VC C5")],
            repairs: vec![(1, "VC A1")],
        },
    ]
}

/// Specimen seed of wrist slot i: far from the single-HSA campaign's small seeds.
fn slot_seed(seed: u64, i: usize) -> u64 {
    0x3157_0000_0000 + seed.wrapping_mul(97) + i as u64
}

fn wrist_spec(m: &Mechanism, c: &Configuration, seed: u64) -> Result<WristSpec> {
    let mut hsas = Vec::new();
    for i in 0..m.actuator_count() {
        let dmg: Vec<&str> = c.damage.iter().filter(|d| d.0 == i).map(|d| d.1).collect();
        let rep: Vec<&str> = c.repairs.iter().filter(|d| d.0 == i).map(|d| d.1).collect();
        let damage = DamageState::parse(&dmg.join(", "))
            .with_context(|| format!("wrist configuration '{}', slot {i}", c.name))?;
        let repairs = rep
            .iter()
            .map(|r| r.parse::<DamageCoordinate>())
            .collect::<Result<Vec<_>, _>>()
            .with_context(|| format!("wrist configuration '{}', repairs of slot {i}", c.name))?;
        hsas.push(HsaSpec {
            specimen: Specimen::Seeded(slot_seed(seed, i)),
            damage,
            repairs,
            handedness: slot_handedness(m, i),
        });
    }
    Ok(WristSpec::new(m.clone(), hsas))
}

fn describe(c: &Configuration) -> String {
    let mut parts: Vec<String> = c
        .damage
        .iter()
        .map(|(s, d)| format!("HSA{s}: {d}"))
        .collect();
    parts.extend(
        c.repairs
            .iter()
            .map(|(s, d)| format!("HSA{s}: {d} repaired")),
    );
    if parts.is_empty() {
        "all six HSAs intact".into()
    } else {
        parts.join("; ")
    }
}

/// Measured inputs and F/T wrench of a recording.
fn measured(m: &Mechanism, r: &WristRecording) -> (WristInputs, Vec<Wrench>) {
    (
        WristInputs::derive(m, &r.t_base_platform_measured, &r.servo_measured_rad),
        r.base_wrench_measured.clone(),
    )
}

fn adapt_on(
    model: &LeapModel,
    inputs: &WristInputs,
    wrenches: &[Wrench],
) -> Result<MultiAdaptation> {
    let acts = inputs.actuators();
    Ok(adapt_multi(
        model,
        &MultiWindow {
            actuators: &acts,
            wrenches,
        },
        &AdaptConfig::default(),
    )?)
}

/// Errors of one set of weights on one evaluation set: (force N, torque N m, NMSE).
fn errors(members: &[f32], truth: &[Wrench], w: &MultiEnsembleWeights) -> Result<[f64; 3]> {
    let pred = combine_carried(members, truth.len(), w)?;
    let (f, t) = error_magnitudes(&pred, truth);
    Ok([f, t, normalised_mse(&pred, truth)])
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// Payload holds: measured platform poses, servo readings and gravity per frame.
struct PayloadHolds {
    platform: Vec<Pose>,
    servo: Vec<Vec<f64>>,
    gravity: Vec<Vector3<f64>>,
    poses: usize,
    failed_solves: usize,
}

fn payload_holds(
    spec: &WristSpec,
    s: &WristStudySettings,
    poses: usize,
    seed: u64,
) -> Result<PayloadHolds> {
    let mut spec = spec.clone();
    let c = s.payload_com_in_platform_m;
    spec.payload = Some(Payload {
        mass_kg: s.payload_mass_kg,
        com_in_platform_m: Vector3::new(c[0], c[1], c[2]),
    });
    let model = WristModel::build(&spec).context("building the payload wrist")?;
    let m = model.mechanism();
    let (lo, hi) = m.servo_range_rad();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut sensors = WristSensors::new(&Default::default(), 0.01, seed ^ 0x9a7);
    let mut out = PayloadHolds {
        platform: Vec::new(),
        servo: Vec::new(),
        gravity: Vec::new(),
        poses: 0,
        failed_solves: 0,
    };
    while out.poses < poses {
        if out.failed_solves > 10 * poses + 20 {
            anyhow::bail!(
                "payload holds: {} of {} statics solves failed (the payload is too heavy?)",
                out.failed_solves,
                out.failed_solves + out.poses
            );
        }
        let servo: Vec<f64> = (0..m.actuator_count())
            .map(|_| rng.random_range(lo * 0.8..hi * 0.8))
            .collect();
        let tilt = rng.random_range(0.0..s.payload_tilt_max_rad);
        let az = rng.random_range(0.0..std::f64::consts::TAU);
        let axis = nalgebra::Unit::new_normalize(Vector3::new(az.cos(), az.sin(), 0.0));
        let g = UnitQuaternion::from_axis_angle(&axis, tilt)
            * Vector3::new(0.0, 0.0, -STANDARD_GRAVITY_MPS2);
        let mut cache = None;
        let eq = match model.equilibrium_with(&servo, &g, &|_| [0.0; 6], None, &mut cache) {
            Ok(e) => e,
            Err(_) => {
                out.failed_solves += 1;
                continue;
            }
        };
        for _ in 0..s.payload_frames_per_pose {
            out.platform
                .push(sensors.measure_platform(m, &eq.t_base_platform));
            out.servo.push(sensors.measure_servos(&servo));
            out.gravity.push(g);
        }
        out.poses += 1;
    }
    Ok(out)
}

/// The paper's wrist with the training campaign's handedness. The paper
/// contradicts itself (its wrist appendix says clockwise HSAs, its HSA design
/// section counter-clockwise), and a model trained on HSAs of one handedness
/// sees a mirror image in HSAs of the other: the demo pairs the wrist with
/// the campaign the model was trained on. A lab with a clockwise wrist trains
/// on clockwise HSAs.
pub fn demo_mechanism() -> Result<Mechanism> {
    let h = match leap_sim::CAMPAIGN_HANDEDNESS {
        leap_hsa::Handedness::Clockwise => leap_mechanism::SlotHandedness::Clockwise,
        leap_hsa::Handedness::CounterClockwise => leap_mechanism::SlotHandedness::CounterClockwise,
    };
    Mechanism::paper_wrist()
        .with_handedness(h)
        .context("the paper's wrist with the campaign's handedness")
}

/// Runs the study; returns the report's `"wrist"` value and writes the heatmap PNG.
pub fn run_wrist_study(
    model: &LeapModel,
    s: &WristStudySettings,
    out_dir: &Path,
    progress: &CliProgress,
) -> Result<Value> {
    let t_all = Instant::now();
    let m = demo_mechanism()?;
    let configs = configurations();
    let specs: Vec<WristSpec> = configs
        .iter()
        .map(|c| wrist_spec(&m, c, s.seed))
        .collect::<Result<_>>()?;

    // 1. Recordings: per configuration an adaptation and a test recording, in parallel.
    let t = Instant::now();
    let jobs: Vec<(usize, bool)> = (0..configs.len())
        .flat_map(|i| [(i, true), (i, false)])
        .collect();
    let total_rows: u64 = jobs
        .iter()
        .map(|&(_, a)| ((if a { s.adapt_recording_s } else { s.test_s }) * 100.0).round() as u64)
        .sum();
    progress.start_phase("wrist recordings", total_rows);
    let mut redrawn = 0usize;
    let recs: Vec<WristRecording> = jobs
        .par_iter()
        .map(|&(i, is_adapt)| {
            let secs = if is_adapt {
                s.adapt_recording_s
            } else {
                s.test_s
            };
            let seed = s.seed.wrapping_mul(1000) + 2 * i as u64 + u64::from(!is_adapt) + 17;
            // A motion the statics cannot follow (the wrist buckles under a hand load even
            // after the recorder halves it) is re-drawn with another motion seed, up to
            // RECORDING_ATTEMPTS times; the re-draws are counted in the report.
            let mut last = None;
            for attempt in 0..RECORDING_ATTEMPTS {
                let mut rs = WristRecordSpec::new(
                    specs[i].clone(),
                    secs,
                    seed.wrapping_add(7919 * attempt as u64),
                );
                rs.specimen_names = (0..m.actuator_count())
                    .map(|k| format!("wrist-hsa{k}"))
                    .collect();
                match record_wrist_with_progress(&rs, progress) {
                    Ok(r) => return Ok((r, attempt)),
                    Err(e) => last = Some(e),
                }
            }
            Err(anyhow::Error::from(last.expect("at least one attempt"))).with_context(|| {
                format!(
                    "recording the wrist in configuration '{}' ({}), {RECORDING_ATTEMPTS} motion seeds",
                    configs[i].name,
                    if is_adapt { "adaptation" } else { "test" }
                )
            })
        })
        .collect::<Result<Vec<(WristRecording, usize)>>>()?
        .into_iter()
        .map(|(r, a)| {
            redrawn += a;
            r
        })
        .collect();
    progress.finish_phase();
    let recording_s = t.elapsed().as_secs_f64();
    let load_reductions: usize = recs.iter().map(|r| r.load_reductions).sum();

    // 2. Adapt on each configuration (random 60 s window of its adaptation recording).
    let t = Instant::now();
    progress.start_phase("wrist adaptation", configs.len() as u64);
    let mut adaptations = Vec::new();
    let mut windows = Vec::new();
    let mut compute_s = Vec::new();
    for i in 0..configs.len() {
        let (inputs, wrenches) = measured(&m, &recs[2 * i]);
        let idx = random_window(
            inputs.samples(),
            s.window_samples,
            s.seed ^ (0x77 + i as u64),
        );
        let win = inputs.select(&idx);
        let target: Vec<Wrench> = idx.iter().map(|&k| wrenches[k]).collect();
        let a = adapt_on(model, &win, &target)
            .with_context(|| format!("adapting to configuration '{}'", configs[i].name))?;
        compute_s.push(a.timings.ensemble_forward_s + a.timings.solve_s);
        adaptations.push(a);
        windows.push(idx);
        progress.advance(1);
    }
    progress.finish_phase();
    let adapt_s = t.elapsed().as_secs_f64();

    // 3. Evaluate every configuration's weights on every test recording.
    let t = Instant::now();
    let n_cfg = configs.len();
    let mut force = vec![vec![0.0; n_cfg]; n_cfg];
    let mut torque = vec![vec![0.0; n_cfg]; n_cfg];
    let mut nmse = vec![vec![0.0; n_cfg]; n_cfg];
    let mut unadapted = Vec::new();
    let uniform = MultiEnsembleWeights::uniform(model, m.actuator_count())?;
    let mut test_members = Vec::new();
    for j in 0..n_cfg {
        let (inputs, truth) = measured(&m, &recs[2 * j + 1]);
        let members = carried_member_outputs(model, &inputs.actuators())?;
        for i in 0..n_cfg {
            let e = errors(&members, &truth, &adaptations[i].weights)?;
            force[i][j] = e[0];
            torque[i][j] = e[1];
            nmse[i][j] = e[2];
        }
        unadapted.push(errors(&members, &truth, &uniform)?);
        test_members.push((members, truth));
    }
    let eval_s = t.elapsed().as_secs_f64();
    let diag_force = mean(&(0..n_cfg).map(|i| force[i][i]).collect::<Vec<_>>());
    let diag_torque = mean(&(0..n_cfg).map(|i| torque[i][i]).collect::<Vec<_>>());
    let reduction = error_reduction;
    let red_nmse = reduction(&nmse);
    let red_force = reduction(&force);
    let red_torque = reduction(&torque);

    // 3b. Why the matrix has (or lacks) a diagonal: see `diagnostics`.
    let t = Instant::now();
    let diagnostics = if s.diagnostics {
        progress.start_phase("wrist diagnostics", 1);
        let d = diagnostics(
            model,
            &m,
            &specs,
            &recs,
            &windows,
            &adaptations,
            &test_members,
        )
        .context("wrist study diagnostics")?;
        progress.advance(1);
        progress.finish_phase();
        d
    } else {
        json!("not computed: run `leap demo wrist --wrist-diagnostics`")
    };
    let diagnostics_s = t.elapsed().as_secs_f64();

    // 4. Payload adaptation on one configuration.
    let t = Instant::now();
    let pc = s.payload_configuration.min(n_cfg - 1);
    let pmax = s.payload_poses.iter().cloned().max().unwrap_or(0);
    progress.start_phase("wrist payload adaptation", s.payload_poses.len() as u64 + 1);
    let holds = payload_holds(&specs[pc], s, pmax, s.seed ^ 0x9a71)?;
    let held_out = payload_holds(&specs[pc], s, 48.min(pmax.max(6)), s.seed ^ 0x4e1d)?;
    progress.advance(1);
    let c = m.platform_com_m();
    let reference = PayloadReference {
        payload: PointMass {
            mass_kg: s.payload_mass_kg,
            com_in_platform_m: s.payload_com_in_platform_m,
        },
        platform: PointMass {
            mass_kg: m.platform_mass_kg(),
            com_in_platform_m: [c.x, c.y, c.z],
        },
        min_orientation_change_rad: 0.2,
    };
    let held_inputs = WristInputs::derive(&m, &held_out.platform, &held_out.servo);
    let held_truth = reference.reference_wrenches(
        &held_out.platform,
        &held_out.gravity,
        "held-out payload holds",
    )?;
    let held_members = carried_member_outputs(model, &held_inputs.actuators())?;
    let (ft_members, ft_truth) = &test_members[pc];
    let mut payload_rows = Vec::new();
    for &p in &s.payload_poses {
        let frames = p * s.payload_frames_per_pose;
        let inputs = WristInputs::derive(&m, &holds.platform[..frames], &holds.servo[..frames]);
        let target = reference.reference_wrenches(
            &holds.platform[..frames],
            &holds.gravity[..frames],
            "payload holds",
        )?;
        let a = adapt_on(model, &inputs, &target)
            .with_context(|| format!("adapting to {p} payload poses"))?;
        let on_ft = errors(ft_members, ft_truth, &a.weights)?;
        let on_held = errors(&held_members, &held_truth, &a.weights)?;
        payload_rows.push(json!({
            "poses": p,
            "samples": frames,
            "ridge": a.ridge_lambda.is_some(),
            "max_condition_number": a.condition_number.iter().cloned().fold(0.0, f64::max),
            "on_ft_test": {"force_error_n": on_ft[0], "torque_error_nm": on_ft[1], "normalised_mse": on_ft[2]},
            "on_held_out_payload_poses": {"force_error_n": on_held[0], "torque_error_nm": on_held[1], "normalised_mse": on_held[2]},
            "notes": a.notes,
        }));
        progress.advance(1);
    }
    progress.finish_phase();
    let ft_on_held = errors(&held_members, &held_truth, &adaptations[pc].weights)?;
    let un_on_held = errors(&held_members, &held_truth, &uniform)?;
    let payload_s = t.elapsed().as_secs_f64();

    // 5. Range of motion beside the paper's table.
    let rom = match range_of_motion(&specs[0]) {
        Ok(r) => serde_json::to_value(r)?,
        Err(e) => json!({"error": e.to_string()}),
    };

    // 6. Heatmap.
    std::fs::create_dir_all(out_dir)
        .with_context(|| format!("creating the report folder {}", out_dir.display()))?;
    let names: Vec<String> = configs.iter().map(|c| c.name.to_string()).collect();
    let png = "wrist_error_matrix.png";
    crate::plot::value_heatmap(
        &out_dir.join(png),
        "Wrist adaptation: normalised MSE (mean over fx..tz of MSE / variance)",
        &names.iter().enumerate().map(|(i, n)| format!("adapted {i}: {n}")).collect::<Vec<_>>(),
        &(0..n_cfg).map(|j| format!("eval {j}")).collect::<Vec<_>>(),
        &nmse,
        &format!(
            "diagonal: mean force error {diag_force:.2} N, torque {diag_torque:.3} N m; mean reduction vs other configurations {:.0}%",
            100.0 * mean(&red_nmse)
        ),
    )?;

    let compute = mean(&compute_s);
    eprintln!(
        "[leap] wrist: diagonal force error {diag_force:.3} N, torque {diag_torque:.4} N m (paper 1.5 N, 0.074 N m); \
         mean error reduction {:.0}% (paper 49%); adaptation compute {compute:.2} s (paper 4.5 s on a GPU)",
        100.0 * mean(&red_nmse)
    );
    Ok(json!({
        "configurations": names,
        "configuration_damage": configs.iter().map(describe).collect::<Vec<_>>(),
        "error_matrix": nmse,
        "error_matrix_definition": "normalised MSE: mean over the six components of MSE / variance of the test recording's measured F/T wrench; row i = weights adapted on configuration i, column j = test recording of configuration j",
        "force_error_matrix_n": force,
        "torque_error_matrix_nm": torque,
        "mean_force_error_n": diag_force,
        "mean_torque_error_nm": diag_torque,
        "mean_error_reduction": mean(&red_nmse),
        "error_reduction_per_configuration": red_nmse,
        "mean_force_error_reduction": mean(&red_force),
        "mean_torque_error_reduction": mean(&red_torque),
        "unadapted_ensemble_mean": unadapted.iter().map(|e| json!({"force_error_n": e[0], "torque_error_nm": e[1], "normalised_mse": e[2]})).collect::<Vec<_>>(),
        "adapt_compute_s": compute,
        "adaptations": adaptations.iter().map(|a| json!({
            "samples": a.samples,
            "max_condition_number": a.condition_number.iter().cloned().fold(0.0, f64::max),
            "ridge_lambda": a.ridge_lambda,
            "residual_rms": a.residual_rms,
            "timings": a.timings,
            "notes": a.notes,
        })).collect::<Vec<_>>(),
        "payload_adaptation": {
            "configuration": names[pc],
            "payload_mass_kg": s.payload_mass_kg,
            "payload_com_in_platform_m": s.payload_com_in_platform_m,
            "tilt_max_rad": s.payload_tilt_max_rad,
            "frames_per_pose": s.payload_frames_per_pose,
            "failed_statics_solves": holds.failed_solves,
            "by_poses": payload_rows,
            "ft_adapted": {"on_ft_test": {"force_error_n": force[pc][pc], "torque_error_nm": torque[pc][pc], "normalised_mse": nmse[pc][pc]},
                           "on_held_out_payload_poses": {"force_error_n": ft_on_held[0], "torque_error_nm": ft_on_held[1], "normalised_mse": ft_on_held[2]}},
            "unadapted": {"on_ft_test": {"force_error_n": unadapted[pc][0], "torque_error_nm": unadapted[pc][1], "normalised_mse": unadapted[pc][2]},
                          "on_held_out_payload_poses": {"force_error_n": un_on_held[0], "torque_error_nm": un_on_held[1], "normalised_mse": un_on_held[2]}},
        },
        "range_of_motion": rom,
        "diagnostics": diagnostics,
        "settings": s,
        "load_reductions": load_reductions,
        "recordings_redrawn": redrawn,
        "heatmap": png,
        "timings_s": {"recording": recording_s, "adaptation": adapt_s, "evaluation": eval_s, "diagnostics": diagnostics_s, "payload": payload_s, "total": t_all.elapsed().as_secs_f64()},
    }))
}

/// Per evaluation configuration j: `1 - E[j][j] / mean_{i != j} E[i][j]`.
fn error_reduction(mat: &[Vec<f64>]) -> Vec<f64> {
    let n = mat.len();
    (0..n)
        .map(|j| {
            let off = mean(
                &(0..n)
                    .filter(|&i| i != j)
                    .map(|i| mat[i][j])
                    .collect::<Vec<_>>(),
            );
            1.0 - mat[j][j] / off
        })
        .collect()
}

/// Per-component normalised MSE: `MSE_c / Var_c` of the truth.
fn nmse_components(pred: &[Wrench], truth: &[Wrench]) -> [f64; 6] {
    let mse = leap_method::mse_per_component(pred, truth);
    let n = truth.len().max(1) as f64;
    std::array::from_fn(|c| {
        let mu = truth.iter().map(|w| w[c]).sum::<f64>() / n;
        let var = truth.iter().map(|w| (w[c] - mu).powi(2)).sum::<f64>() / n;
        mse[c] / var.max(1e-12)
    })
}

/// Normalised MSE of `pred` against `truth` with the variance of `scale` (the
/// measured F/T of the recording the samples come from).
fn nmse_scaled(pred: &[Wrench], truth: &[Wrench], scale: &[Wrench]) -> f64 {
    let mse = leap_method::mse_per_component(pred, truth);
    let n = scale.len().max(1) as f64;
    (0..6)
        .map(|c| {
            let mu = scale.iter().map(|w| w[c]).sum::<f64>() / n;
            let var = scale.iter().map(|w| (w[c] - mu).powi(2)).sum::<f64>() / n;
            mse[c] / var.max(1e-12)
        })
        .sum::<f64>()
        / 6.0
}

/// Every `TWIN_STRIDE`-th test sample is evaluated on the twins (cost).
const TWIN_STRIDE: usize = 5;

/// Measurements that explain the error matrix, all in the matrix's unit (normalised
/// MSE against the measured F/T of the recording evaluated; 1 = as good as its mean):
/// - `twin_at_true_pose`: configuration j's own twin (quasi-static HSA wrenches summed
///   on the base) at the true platform pose and servo angles of its test recording: the
///   F/T noise floor (the recordings are quasi-static equilibria).
/// - `twin_at_measured_pose`: the same twin fed the camera's platform pose and the servo
///   feedback: a perfect model of the configuration given what the sensors report
///   (`..._true_servo`, `twin_at_true_pose_measured_servo`: one noise source at a time).
/// - `twin_separation[i][j]`: configuration i's twin against configuration j's at the
///   true poses of j's test recording: how much the damages change the base wrench at
///   the same pose.
/// - `hsa_force_mean_n`: mean magnitude of one HSA's force on the base (twin, true
///   poses); `total_force_std_n`: the spread (root of the summed variances of fx, fy, fz)
///   of the measured total: what LEAP must resolve out of six such terms.
/// - `window_in_sample`, `adapt_recording_held_out`: the diagonal weights on their own
///   6000-sample window and on the adaptation recording's samples outside it.
/// - `test_in_sample`: weights fitted on the test recording itself and evaluated on it
///   (the model class's floor on that data).
/// - `plain_least_squares_diagonal`: the diagonal with the paper's plain least squares
///   (no blocked cross-validation) on the same windows.
/// - `diagonal_per_component`: the diagonal's normalised MSE per component fx..tz.
/// - `inputs_outside_training_3sigma`: per test recording, the fraction of HSA input
///   poses with a pose feature more than 3 training standard deviations from the
///   training mean; `inputs_feature_z_*_undamaged`: each feature's mean and spread in
///   training standard deviations (configuration 0's test recording, all six HSAs).
/// - `with_true_poses`: the study repeated with the recordings' true platform poses and
///   servo angles as LEAP's inputs (same windows, same measured F/T): the matrix and
///   its figures if pose sensing were exact. A counterfactual, not a result.
#[allow(clippy::too_many_arguments)]
fn diagnostics(
    model: &LeapModel,
    m: &Mechanism,
    specs: &[WristSpec],
    recs: &[WristRecording],
    windows: &[Vec<usize>],
    adaptations: &[MultiAdaptation],
    test_members: &[(Vec<f32>, Vec<Wrench>)],
) -> Result<Value> {
    let n_cfg = specs.len();
    let twins: Vec<WristModel> = specs
        .par_iter()
        .map(WristModel::build)
        .collect::<Result<_, _>>()?;
    let mut at_true = Vec::new();
    let mut at_measured = Vec::new();
    let mut camera_only = Vec::new();
    let mut hsa_force = Vec::new();
    let mut total_std = Vec::new();
    let mut servo_only = Vec::new();
    let mut separation = vec![vec![0.0; n_cfg]; n_cfg];
    for j in 0..n_cfg {
        let r = &recs[2 * j + 1];
        let idx: Vec<usize> = (0..r.len()).step_by(TWIN_STRIDE).collect();
        let scale: Vec<Wrench> = idx.iter().map(|&k| r.base_wrench_measured[k]).collect();
        let per_twin: Vec<Vec<Wrench>> = twins
            .par_iter()
            .map(|tw| {
                idx.iter()
                    .map(|&k| tw.hsa_base_wrench(&r.t_base_platform_true[k], &r.servo_true_rad[k]))
                    .collect()
            })
            .collect();
        // (camera pose, servo feedback), then one of them at a time.
        let twin_at = |camera: bool, servo: bool| -> Vec<Wrench> {
            idx.par_iter()
                .map(|&k| {
                    let p = if camera {
                        &r.t_base_platform_measured[k]
                    } else {
                        &r.t_base_platform_true[k]
                    };
                    let sv = if servo {
                        &r.servo_measured_rad[k]
                    } else {
                        &r.servo_true_rad[k]
                    };
                    twins[j].hsa_base_wrench(p, sv)
                })
                .collect()
        };
        // Each HSA's own force on the base against the total's variation: the near
        // kinematically constrained wrist carries large internal forces that cancel.
        let mut own = 0.0;
        for &k in &idx {
            let t = &r.t_base_platform_true[k];
            for h in 0..m.actuator_count() {
                let mount = m.t_base_mount(h);
                let top = mount.inverse() * m.t_base_top_mount(h, t);
                let w = twins[j]
                    .hsa(h)
                    .wrench_quasi_static(&top, r.servo_true_rad[k][h]);
                own += Vector3::new(w[0], w[1], w[2]).norm();
            }
        }
        hsa_force.push(own / (idx.len() * m.actuator_count()).max(1) as f64);
        let nn = scale.len().max(1) as f64;
        total_std.push(
            (0..3)
                .map(|c| {
                    let mu = scale.iter().map(|w| w[c]).sum::<f64>() / nn;
                    scale.iter().map(|w| (w[c] - mu).powi(2)).sum::<f64>() / nn
                })
                .sum::<f64>()
                .sqrt(),
        );
        at_true.push(nmse_scaled(&per_twin[j], &scale, &scale));
        at_measured.push(nmse_scaled(&twin_at(true, true), &scale, &scale));
        camera_only.push(nmse_scaled(&twin_at(true, false), &scale, &scale));
        servo_only.push(nmse_scaled(&twin_at(false, true), &scale, &scale));
        for i in 0..n_cfg {
            separation[i][j] = nmse_scaled(&per_twin[i], &per_twin[j], &scale);
        }
    }
    let mut in_window = Vec::new();
    let mut held_out = Vec::new();
    let mut test_self = Vec::new();
    let mut plain = Vec::new();
    let mut per_component = Vec::new();
    for i in 0..n_cfg {
        let (inputs, wrenches) = measured(m, &recs[2 * i]);
        let members = carried_member_outputs(model, &inputs.actuators())?;
        let pred = combine_carried(&members, wrenches.len(), &adaptations[i].weights)?;
        let mut inside = vec![false; wrenches.len()];
        for &k in &windows[i] {
            inside[k] = true;
        }
        let pick = |want: bool, v: &[Wrench]| -> Vec<Wrench> {
            v.iter()
                .zip(&inside)
                .filter(|(_, &w)| w == want)
                .map(|(x, _)| *x)
                .collect()
        };
        in_window.push(normalised_mse(&pick(true, &pred), &pick(true, &wrenches)));
        held_out.push(normalised_mse(&pick(false, &pred), &pick(false, &wrenches)));
        // Plain least squares on the same window.
        let win = inputs.select(&windows[i]);
        let target: Vec<Wrench> = windows[i].iter().map(|&k| wrenches[k]).collect();
        let acts = win.actuators();
        let a = adapt_multi(
            model,
            &MultiWindow {
                actuators: &acts,
                wrenches: &target,
            },
            &AdaptConfig {
                blocked_cv_folds: 0,
                ..AdaptConfig::default()
            },
        )?;
        let (tm, truth) = &test_members[i];
        plain.push(errors(tm, truth, &a.weights)?[2]);
        per_component.push(nmse_components(
            &combine_carried(tm, truth.len(), &adaptations[i].weights)?,
            truth,
        ));
        // The test recording fitted on itself.
        let (tin, _) = measured(m, &recs[2 * i + 1]);
        let a = adapt_on(model, &tin, truth)?;
        test_self.push(errors(tm, truth, &a.weights)?[2]);
    }
    // The whole study again with the true platform poses and servo angles (same windows,
    // same measured F/T references): what the matrix would be with exact pose sensing.
    let true_inputs =
        |r: &WristRecording| WristInputs::derive(m, &r.t_base_platform_true, &r.servo_true_rad);
    let mut true_weights = Vec::new();
    for i in 0..n_cfg {
        let r = &recs[2 * i];
        let win = true_inputs(r).select(&windows[i]);
        let target: Vec<Wrench> = windows[i]
            .iter()
            .map(|&k| r.base_wrench_measured[k])
            .collect();
        true_weights.push(adapt_on(model, &win, &target)?.weights);
    }
    let mut tp = [
        vec![vec![0.0; n_cfg]; n_cfg],
        vec![vec![0.0; n_cfg]; n_cfg],
        vec![vec![0.0; n_cfg]; n_cfg],
    ];
    for j in 0..n_cfg {
        let r = &recs[2 * j + 1];
        let members = carried_member_outputs(model, &true_inputs(r).actuators())?;
        for i in 0..n_cfg {
            let e = errors(&members, &r.base_wrench_measured, &true_weights[i])?;
            for (q, mat) in tp.iter_mut().enumerate() {
                mat[i][j] = e[q];
            }
        }
    }
    let [tf, tt, tn] = tp;
    let diag = |mat: &Vec<Vec<f64>>| mean(&(0..n_cfg).map(|i| mat[i][i]).collect::<Vec<_>>());
    let with_true_poses = json!({
        "error_matrix": tn,
        "mean_error_reduction": mean(&error_reduction(&tn)),
        "error_reduction_per_configuration": error_reduction(&tn),
        "mean_force_error_reduction": mean(&error_reduction(&tf)),
        "mean_torque_error_reduction": mean(&error_reduction(&tt)),
        "mean_force_error_n": diag(&tf),
        "mean_torque_error_nm": diag(&tt),
    });
    // Where the wrist's HSA inputs lie relative to the single-HSA training data (the
    // model's input normalisation is the training set's mean and standard deviation).
    let norm = model.input_normalisation();
    let nf = leap_method::POSE_FEATURES;
    let mut outside = Vec::new();
    let mut z_sum = vec![0.0f64; nf];
    let mut z_sq = vec![0.0f64; nf];
    let mut z_n = 0usize;
    for (j, r) in recs.iter().skip(1).step_by(2).enumerate() {
        let (inputs, _) = measured(m, r);
        let mut out = 0usize;
        let mut total = 0usize;
        for act in &inputs.poses {
            for p in act {
                let f = leap_method::pose_features(p);
                let z: Vec<f64> = (0..nf)
                    .map(|q| (f[q] - norm.mean[q] as f64) / norm.std[q] as f64)
                    .collect();
                out += usize::from(z.iter().any(|v| v.abs() > 3.0));
                total += 1;
                if j == 0 {
                    for q in 0..nf {
                        z_sum[q] += z[q];
                        z_sq[q] += z[q] * z[q];
                    }
                    z_n += 1;
                }
            }
        }
        outside.push(out as f64 / total.max(1) as f64);
    }
    let zn = z_n.max(1) as f64;
    let z_mean: Vec<f64> = z_sum.iter().map(|v| v / zn).collect();
    let z_std: Vec<f64> = (0..nf)
        .map(|q| (z_sq[q] / zn - z_mean[q] * z_mean[q]).max(0.0).sqrt())
        .collect();
    Ok(json!({
        "with_true_poses": with_true_poses,
        "inputs_outside_training_3sigma": outside,
        "inputs_feature_z_mean_undamaged": z_mean,
        "inputs_feature_z_std_undamaged": z_std,
        "definition": "normalised MSE (mean over fx..tz of MSE / variance of the measured F/T of the recording evaluated), as error_matrix; see the doc comment of demo::wrist::diagnostics and docs/wrist-leap.md",
        "twin_at_true_pose": at_true,
        "twin_at_measured_pose": at_measured,
        "twin_at_measured_pose_true_servo": camera_only,
        "twin_at_true_pose_measured_servo": servo_only,
        "twin_separation": separation,
        "hsa_force_mean_n": hsa_force,
        "total_force_std_n": total_std,
        "twin_stride": TWIN_STRIDE,
        "window_in_sample": in_window,
        "adapt_recording_held_out": held_out,
        "test_in_sample": test_self,
        "plain_least_squares_diagonal": plain,
        "diagonal_per_component": per_component,
    }))
}

/// Runs the wrist and tracing parts that `args.part` selects, with the shared model:
/// `(report key, value)` in order.
pub fn run_parts(
    args: &crate::cli::DemoArgs,
    model: &LeapModel,
    progress: &CliProgress,
) -> Result<Vec<(String, Value)>> {
    use crate::cli::DemoPart;
    let mut out = Vec::new();
    if matches!(args.part, DemoPart::All | DemoPart::Wrist) {
        let mut s = WristStudySettings::new(args.seed, args.quick);
        s.diagnostics = args.wrist_diagnostics;
        out.push((
            "wrist".to_string(),
            run_wrist_study(model, &s, &args.out, progress).context("the wrist study")?,
        ));
    }
    if matches!(args.part, DemoPart::All | DemoPart::Tracing) {
        let s = super::tracing::TracingSettings::new(args.seed, args.quick);
        out.push((
            "tracing".to_string(),
            super::tracing::run_tracing(model, &s, &args.out, progress)
                .context("the tracing task")?,
        ));
    }
    if matches!(args.part, DemoPart::All | DemoPart::Online) {
        let s = super::online::OnlineSettings::new(args.seed, args.quick);
        std::fs::create_dir_all(&args.out)
            .with_context(|| format!("creating the report folder {}", args.out.display()))?;
        let v = super::online::run_online(model, &s, &args.out, progress)
            .context("the online adaptation study")?;
        super::online::print_summary(&v);
        out.push(("online".to_string(), v));
    }
    Ok(out)
}

/// The single-HSA report with the other parts' sections added.
pub fn merge<T: serde::Serialize>(report: &T, parts: Vec<(String, Value)>) -> Result<Value> {
    let mut v = serde_json::to_value(report)?;
    if let Some(map) = v.as_object_mut() {
        for (k, p) in parts {
            map.insert(k, p);
        }
    }
    Ok(v)
}

/// report.json of `leap demo wrist|tracing` (no single-HSA study): the parts run and the
/// training summary of the shared model.
pub fn write_parts_report(
    args: &crate::cli::DemoArgs,
    training: Value,
    parts: Vec<(String, Value)>,
    t_all: Instant,
) -> Result<()> {
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating the report folder {}", args.out.display()))?;
    let names: Vec<String> = parts.iter().map(|p| p.0.clone()).collect();
    let mut report = json!({
        "parts": names,
        "seed": args.seed,
        "quick": args.quick,
        "training": training,
    });
    if let Some(map) = report.as_object_mut() {
        for (k, p) in parts {
            map.insert(k, p);
        }
        map.insert("total_s".into(), json!(t_all.elapsed().as_secs_f64()));
    }
    let path = args.out.join("report.json");
    crate::io::write_json(&path, &report)?;
    print_summary(&report);
    println!("\nreport: {} (plots beside it)", path.display());
    Ok(())
}

/// The wrist and tracing lines people look for first.
pub fn print_summary(report: &Value) {
    let w = &report["wrist"];
    if w.is_object() {
        println!("\nLEAP on the simulated 6-DoF wrist (five configurations, 6 HSAs x 30 members):");
        println!(
            "  diagonal (adapted): mean force error {:.3} N, torque error {:.4} N m   (paper: 1.5 N, 0.074 N m)",
            w["mean_force_error_n"].as_f64().unwrap_or(f64::NAN),
            w["mean_torque_error_nm"].as_f64().unwrap_or(f64::NAN)
        );
        println!(
            "  mean error reduction vs weights adapted on another configuration: {:.0}%   (paper: 49%)",
            100.0 * w["mean_error_reduction"].as_f64().unwrap_or(f64::NAN)
        );
        println!(
            "  adaptation compute (6 x 30 member evaluations + solve, per window): {:.2} s   (paper: 4.5 s on an RTX 3080 laptop GPU)",
            w["adapt_compute_s"].as_f64().unwrap_or(f64::NAN)
        );
        if let Some(rows) = w["payload_adaptation"]["by_poses"].as_array() {
            println!("  payload adaptation (no F/T sensor), errors on the F/T test recording:");
            for r in rows {
                println!(
                    "    {:>4} poses: force {:.3} N, torque {:.4} N m, normalised MSE {:.3}",
                    r["poses"],
                    r["on_ft_test"]["force_error_n"]
                        .as_f64()
                        .unwrap_or(f64::NAN),
                    r["on_ft_test"]["torque_error_nm"]
                        .as_f64()
                        .unwrap_or(f64::NAN),
                    r["on_ft_test"]["normalised_mse"]
                        .as_f64()
                        .unwrap_or(f64::NAN)
                );
            }
            let ft = &w["payload_adaptation"]["ft_adapted"]["on_ft_test"];
            println!(
                "    F/T-adapted: force {:.3} N, torque {:.4} N m, normalised MSE {:.3}",
                ft["force_error_n"].as_f64().unwrap_or(f64::NAN),
                ft["torque_error_nm"].as_f64().unwrap_or(f64::NAN),
                ft["normalised_mse"].as_f64().unwrap_or(f64::NAN)
            );
        }
    }
    if let Some(t) = report["tracing"]["contact_fraction"].as_object() {
        println!("\nTracing task, fraction of the path in contact (paper: 85% undamaged, 85% damaged-adapted):");
        for (k, v) in t {
            println!("  {k}: {:.0}%", 100.0 * v.as_f64().unwrap_or(f64::NAN));
        }
        let tuning = &report["tracing"]["details"]["target_force_tuning"];
        if let Some(f) = tuning["chosen_target_force_n"].as_f64() {
            println!("  (target force on LEAP's estimate {f} N, chosen on the undamaged wrist)");
        }
    }
}
