//! Shared by the wrist-mode tests (RustDDS and Cyclone peers): seeded wrist motion,
//! weights unlike the ensemble mean, the arm's orientations for a payload window, and the
//! library's prediction derived straight from the mechanism.
#![allow(dead_code)]

use leap_mechanism::Mechanism;
use leap_method::multi::{predict_multi, ActuatorInputs, MultiEnsembleWeights};
use leap_method::reference::PointMass;
use leap_method::{LeapModel, Pose, Wrench};
use leap_ros2::PayloadConfig;
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};

pub const JOINTS: [&str; 6] = ["s0", "s1", "s2", "s3", "s4", "s5"];

/// The library's prediction for one sample, inputs derived from the mechanism here.
pub fn library_total(
    model: &LeapModel,
    m: &Mechanism,
    w: &MultiEnsembleWeights,
    p: &Pose,
    servo: &[f64],
) -> Wrench {
    let inputs = m.actuator_inputs(p, servo);
    let bases: Vec<Pose> = (0..6).map(|i| m.t_base_actuator(i, servo[i])).collect();
    let acts: Vec<ActuatorInputs> = (0..6)
        .map(|i| ActuatorInputs {
            poses: std::slice::from_ref(&inputs[i]),
            extra: None,
            t_common_base: std::slice::from_ref(&bases[i]),
        })
        .collect();
    predict_multi(model, w, &acts).unwrap()[0]
}

/// Platform poses near rest and servo angles per block of 10 samples (seeded).
pub struct Motion {
    pub platform: Vec<Pose>,
    pub servo: Vec<Vec<f64>>,
}

pub fn motion(m: &Mechanism, n: usize, seed: u64) -> Motion {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let rest = m.rest_platform_pose();
    let mut servo = Vec::new();
    let mut block = vec![0.0; 6];
    let platform = (0..n)
        .map(|k| {
            if k.is_multiple_of(10) {
                block = (0..6).map(|_| rng.random_range(-0.6..0.6)).collect();
            }
            servo.push(block.clone());
            let d = Isometry3::new(
                Vector3::new(
                    rng.random_range(-0.003..0.003),
                    rng.random_range(-0.003..0.003),
                    rng.random_range(-0.002..0.002),
                ),
                Vector3::new(
                    rng.random_range(-0.05..0.05),
                    rng.random_range(-0.05..0.05),
                    rng.random_range(-0.1..0.1),
                ),
            );
            d * rest
        })
        .collect();
    Motion { platform, servo }
}

/// Weights unlike the ensemble mean, as an adapted wrist would have.
pub fn skewed_weights(model: &LeapModel, phase: f64) -> MultiEnsembleWeights {
    let mut w = MultiEnsembleWeights::uniform(model, 6).unwrap();
    for (a, e) in w.actuators.iter_mut().enumerate() {
        let k = e.members as f64;
        for (i, r) in e.weights.iter_mut().enumerate() {
            for (c, v) in r.iter_mut().enumerate() {
                *v = (1.0 + 0.8 * (phase + 1.3 * a as f64 + 0.7 * i as f64 + 0.4 * c as f64).sin())
                    / k;
            }
        }
    }
    w
}

pub fn gravity_orientation(k: usize) -> UnitQuaternion<f64> {
    // The arm holds the wrist four ways, 20 samples each (REP 103: world z up).
    match (k / 20) % 4 {
        0 => UnitQuaternion::identity(),
        1 => UnitQuaternion::from_euler_angles(0.6, 0.0, 0.0),
        2 => UnitQuaternion::from_euler_angles(0.0, -0.6, 0.0),
        _ => UnitQuaternion::from_euler_angles(-0.4, 0.4, 0.0),
    }
}

pub fn payload() -> PayloadConfig {
    PayloadConfig {
        name: "m200".into(),
        payload: PointMass {
            mass_kg: 0.2,
            com_in_platform_m: [0.004, -0.002, 0.03],
        },
        platform: None,
        min_orientation_change_rad: None,
        gravity_frame: "world".into(),
        service: None,
    }
}
