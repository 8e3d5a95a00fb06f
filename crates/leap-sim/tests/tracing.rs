//! The tracing task on the six-HSA wrist with an ideal F/T reading: the
//! controller, tuned for the undamaged wrist, keeps sliding contact on a flat
//! wall and on the curved bank, and the trial is reproducible.

use leap_hsa::{Handedness, HsaSpec, Specimen};
use leap_mechanism::{Mechanism, SlotHandedness};
use leap_sim::tracing::{run_trial, ContourSpec, TracingSpec, WristReadings};
use leap_sim::wrist::{WristModel, WristSpec, STANDARD_GRAVITY_MPS2};
use nalgebra::Vector3;

fn held_wrist(seed: u64) -> WristModel {
    let m = Mechanism::paper_wrist();
    let hsas = (0..m.actuator_count())
        .map(|i| {
            let mut h = HsaSpec::intact(Specimen::Seeded(seed + i as u64));
            if m.handedness(i) == SlotHandedness::Clockwise {
                h.handedness = Handedness::Clockwise;
            }
            h
        })
        .collect();
    let mut spec = WristSpec::new(m, hsas);
    spec.gravity_in_base_mps2 = Vector3::new(0.0, 0.0, STANDARD_GRAVITY_MPS2);
    WristModel::build(&spec).unwrap()
}

fn truth(r: &WristReadings<'_>) -> Result<[f64; 6], String> {
    Ok(*r.base_wrench_true)
}

#[test]
fn ideal_sensor_keeps_the_wrist_in_contact_with_a_flat_wall() {
    let wrist = held_wrist(100);
    let spec = TracingSpec {
        contour: ContourSpec {
            amplitude_m: 0.0,
            lean_mean_rad: 0.0,
            lean_amplitude_rad: 0.0,
            span_x_m: 0.06,
            ..ContourSpec::default()
        },
        seed: 1,
        ..TracingSpec::default()
    };
    let trial = run_trial(&wrist, &spec, &mut truth).unwrap();
    eprintln!(
        "flat wall: {:?}, contact {:.3}, steps {}, mean force {:.3}",
        trial.outcome,
        trial.contact_fraction,
        trial.steps,
        trial.normal_force_n.iter().sum::<f64>() / trial.steps as f64
    );
    assert!(trial.outcome.completed(), "{:?}", trial.outcome);
    assert!(trial.contact_fraction > 0.85, "{}", trial.contact_fraction);
    let tail = &trial.normal_force_n[trial.steps / 2..];
    let mean = tail.iter().sum::<f64>() / tail.len() as f64;
    assert!(
        (mean - spec.controller.target_force_n).abs() < 0.25,
        "held force {mean} N"
    );
    // Reproducible given the seed.
    let again = run_trial(&wrist, &spec, &mut truth).unwrap();
    assert_eq!(trial, again);
}

#[test]
fn ideal_sensor_traces_the_curved_bank() {
    let wrist = held_wrist(200);
    let spec = TracingSpec {
        seed: 2,
        ..TracingSpec::default()
    };
    let trial = run_trial(&wrist, &spec, &mut truth).unwrap();
    let in_contact: Vec<f64> = trial
        .normal_force_n
        .iter()
        .zip(&trial.in_contact)
        .filter(|(_, c)| **c)
        .map(|(f, _)| *f)
        .collect();
    eprintln!(
        "curved bank: {:?}, contact {:.3}, completed {:.3}, steps {}, mean force in contact {:.3}, max {:.3}",
        trial.outcome,
        trial.contact_fraction,
        trial.completed_fraction,
        trial.steps,
        in_contact.iter().sum::<f64>() / in_contact.len().max(1) as f64,
        trial.normal_force_n.iter().cloned().fold(0.0, f64::max)
    );
    assert!(trial.outcome.completed(), "{:?}", trial.outcome);
    assert!(trial.contact_fraction > 0.8, "{}", trial.contact_fraction);
    // In contact the force controller holds about its target, without spikes.
    let target = spec.controller.target_force_n;
    let mean = in_contact.iter().sum::<f64>() / in_contact.len() as f64;
    assert!(
        (mean - target).abs() < 0.3,
        "mean force in contact {mean} N"
    );
    let max = trial.normal_force_n.iter().cloned().fold(0.0, f64::max);
    assert!(max < 3.0 * target, "peak force {max} N (target {target} N)");
}
