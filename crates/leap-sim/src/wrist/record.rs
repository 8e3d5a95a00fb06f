//! Wrist recordings at 100 Hz with the instruments on: what a lab records
//! while teleoperating the wrist and loading it by hand, and what adaptation
//! and evaluation consume.
//!
//! Each sample: the servos move towards the teleoperation command at their
//! speed limit, the hand load and gravity are evaluated, the platform's
//! equilibrium is solved (warm-started from the previous sample, with the
//! previous Jacobian), and the instruments read the result. If the statics
//! fail from the warm start, they start again from the rigid pose; if they
//! still fail (a hand load the HSAs cannot carry, buckling, or an equilibrium
//! outside an HSA's range), the hand is taken to yield: the load is halved,
//! up to three times, then removed, and the recording
//! keeps the load actually applied (in its truth channels) and counts it. If
//! even the unloaded wrist fails, the servos hold their previous angles for
//! that sample (counted in `servo_holds`); if that fails too, the recording
//! is an error.

use leap_mechanism::Mechanism;
use nalgebra::{Isometry3, Matrix6, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::SimError;
use crate::wrist::motion::{
    rate_limit, ArmTilt, HandLoadConfig, HandLoads, TeleopConfig, TeleopPath,
};
use crate::wrist::sensors::{WristSensorConfig, WristSensors};
use crate::wrist::statics::{WristModel, WristSpec};
use crate::{NoProgress, Progress};

/// One wrist recording to simulate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WristRecordSpec {
    pub wrist: WristSpec,
    /// One name per HSA slot (e.g. "wrist-hsa-3"), written with the data.
    pub specimen_names: Vec<String>,
    pub seconds: f64,
    pub seed: u64,
    /// Camera and output rate (the paper's 100 Hz).
    pub sample_hz: f64,
    pub sensors: WristSensorConfig,
    pub teleop: TeleopConfig,
    pub loads: HandLoadConfig,
    /// Largest tilt of the wrist by the arm (0 = upright all along) [rad].
    pub arm_tilt_max_rad: f64,
}

impl WristRecordSpec {
    /// Default motions, loads and sensors for a wrist.
    pub fn new(wrist: WristSpec, seconds: f64, seed: u64) -> WristRecordSpec {
        let n = wrist.hsas.len();
        WristRecordSpec {
            wrist,
            specimen_names: (0..n).map(|i| format!("wrist-hsa-{i}")).collect(),
            seconds,
            seed,
            sample_hz: 100.0,
            sensors: WristSensorConfig::default(),
            teleop: TeleopConfig::default(),
            loads: HandLoadConfig::default(),
            arm_tilt_max_rad: 0.0,
        }
    }
}

/// A simulated wrist recording: measured channels as a lab would have them,
/// and the simulator's truth beside them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WristRecording {
    pub mechanism_name: String,
    pub t_s: Vec<f64>,
    /// Camera's platform pose.
    pub t_base_platform_measured: Vec<Isometry3<f64>>,
    /// Maestro's servo feedback, per sample one angle per slot.
    pub servo_measured_rad: Vec<Vec<f64>>,
    /// Base F/T sensor.
    pub base_wrench_measured: Vec<[f64; 6]>,
    /// True platform pose (the equilibrium).
    pub t_base_platform_true: Vec<Isometry3<f64>>,
    pub servo_true_rad: Vec<Vec<f64>>,
    pub servo_command_rad: Vec<Vec<f64>>,
    /// True base wrench (sum of the six HSAs' wrenches on the base).
    pub base_wrench_true: Vec<[f64; 6]>,
    /// Hand load actually applied (base frame, about the platform origin).
    pub external_wrench_true: Vec<[f64; 6]>,
    pub gravity_in_base_mps2: Vec<[f64; 3]>,
    /// Per slot: specimen name, damage (paper notation), repaired links.
    pub specimens: Vec<String>,
    pub damages: Vec<String>,
    pub repairs: Vec<String>,
    /// Per slot: the damage vector LEAP sees (repairs invisible).
    pub damage_vectors: Vec<Vec<bool>>,
    /// Samples where the hand load had to be reduced for the statics to converge.
    pub load_reductions: usize,
    /// Samples where the servos had to hold their previous angles because
    /// even the unloaded wrist had no equilibrium at the new ones.
    pub servo_holds: usize,
    /// Newton iterations over the recording.
    pub newton_iterations: usize,
}

impl WristRecording {
    pub fn len(&self) -> usize {
        self.t_s.len()
    }

    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }

    /// LEAP's per-HSA inputs from the measured platform pose and servo
    /// feedback: `[actuator][sample]`. Derived with the mechanism file, never stored.
    pub fn actuator_inputs_measured(&self, m: &Mechanism) -> Vec<Vec<Isometry3<f64>>> {
        inputs(m, &self.t_base_platform_measured, &self.servo_measured_rad)
    }

    /// The same from the simulator's truth.
    pub fn actuator_inputs_true(&self, m: &Mechanism) -> Vec<Vec<Isometry3<f64>>> {
        inputs(m, &self.t_base_platform_true, &self.servo_true_rad)
    }
}

fn inputs(
    m: &Mechanism,
    poses: &[Isometry3<f64>],
    servos: &[Vec<f64>],
) -> Vec<Vec<Isometry3<f64>>> {
    let n = m.actuator_count();
    let mut out = vec![Vec::with_capacity(poses.len()); n];
    for (p, s) in poses.iter().zip(servos) {
        for (i, x) in m.actuator_inputs(p, s).into_iter().enumerate() {
            out[i].push(x);
        }
    }
    out
}

/// Simulate one wrist recording (deterministic per `spec.seed`).
pub fn record_wrist(spec: &WristRecordSpec) -> Result<WristRecording, SimError> {
    record_wrist_with_progress(spec, &NoProgress)
}

/// [`record_wrist`], counting output rows into `progress` (which the caller
/// starts and finishes: recordings run in parallel into one bar).
pub fn record_wrist_with_progress(
    spec: &WristRecordSpec,
    progress: &dyn Progress,
) -> Result<WristRecording, SimError> {
    let invalid = |message: String| SimError::InvalidSpec {
        what: "wrist recording".into(),
        message,
    };
    if !(spec.seconds.is_finite() && spec.seconds > 0.0) {
        return Err(invalid(format!(
            "seconds must be > 0, got {}",
            spec.seconds
        )));
    }
    if !(spec.sample_hz.is_finite() && spec.sample_hz > 0.0) {
        return Err(invalid(format!(
            "sample_hz must be > 0, got {}",
            spec.sample_hz
        )));
    }
    if !(spec.arm_tilt_max_rad.is_finite()
        && (0.0..=std::f64::consts::PI).contains(&spec.arm_tilt_max_rad))
    {
        return Err(invalid(format!(
            "arm_tilt_max_rad must lie in [0, pi], got {}",
            spec.arm_tilt_max_rad
        )));
    }
    spec.sensors.validate().map_err(invalid)?;
    let model = WristModel::build(&spec.wrist)?;
    let m = model.mechanism();
    let n_act = m.actuator_count();
    if spec.specimen_names.len() != n_act {
        return Err(invalid(format!(
            "{} specimen names for {} HSA slots",
            spec.specimen_names.len(),
            n_act
        )));
    }
    let dt = 1.0 / spec.sample_hz;
    let n = (spec.seconds * spec.sample_hz).round() as usize;
    let rom = m.range_of_motion_rigid();
    let teleop = TeleopPath::new(m, &rom, &spec.teleop, spec.seconds, spec.seed);
    let hand = HandLoads::new(&spec.loads, spec.seconds, spec.seed);
    let g0 = spec.wrist.gravity_in_base_mps2;
    let tilt = ArmTilt::new(spec.arm_tilt_max_rad, g0.norm(), spec.seconds, spec.seed);
    let mut sensors = WristSensors::new(&spec.sensors, dt, spec.seed);
    let max_step = m.servo_speed_rad_s() * dt;

    let mut rec = WristRecording {
        mechanism_name: m.name().to_string(),
        t_s: Vec::with_capacity(n),
        t_base_platform_measured: Vec::with_capacity(n),
        servo_measured_rad: Vec::with_capacity(n),
        base_wrench_measured: Vec::with_capacity(n),
        t_base_platform_true: Vec::with_capacity(n),
        servo_true_rad: Vec::with_capacity(n),
        servo_command_rad: Vec::with_capacity(n),
        base_wrench_true: Vec::with_capacity(n),
        external_wrench_true: Vec::with_capacity(n),
        gravity_in_base_mps2: Vec::with_capacity(n),
        specimens: spec.specimen_names.clone(),
        damages: spec
            .wrist
            .hsas
            .iter()
            .map(|h| h.damage.to_string())
            .collect(),
        repairs: spec
            .wrist
            .hsas
            .iter()
            .map(|h| {
                h.repairs
                    .iter()
                    .map(|r| r.to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            })
            .collect(),
        damage_vectors: spec.wrist.hsas.iter().map(|h| h.damage_vector()).collect(),
        load_reductions: 0,
        servo_holds: 0,
        newton_iterations: 0,
    };
    let mut servo = vec![0.0; n_act];
    let mut last_servo: Option<Vec<f64>> = None;
    let mut pose: Option<Isometry3<f64>> = None;
    let mut jac: Option<Matrix6<f64>> = None;
    for k in 0..n {
        let t = k as f64 * dt;
        let command = teleop.servo_command_at(m, t);
        rate_limit(&mut servo, &command, max_step);
        let gravity: Vector3<f64> = if spec.arm_tilt_max_rad > 0.0 {
            tilt.gravity_at(t)
        } else {
            g0
        };
        let load = hand.at(t);
        // Warm start first; on failure, start again from the rigid pose at the
        // same load, then let the hand yield (half the load, up to three
        // times, then none).
        let mut scale = 1.0;
        let mut attempt = 0;
        let mut warm = pose;
        let mut held = false;
        let eq = loop {
            let applied = load.map(|w| w * scale);
            let ext = move |_: &Isometry3<f64>| applied;
            match model.equilibrium_with(&servo, &gravity, &ext, warm.as_ref(), &mut jac) {
                Ok(eq) => break eq,
                Err(e) => {
                    jac = None;
                    if warm.is_some() {
                        warm = None;
                        continue;
                    }
                    attempt += 1;
                    if attempt > 4 {
                        // Even unloaded the new servo angles have no
                        // equilibrium from here: the servos hold their last
                        // angles for this sample (once), else it is an error.
                        match (&last_servo, held) {
                            (Some(prev), false) => {
                                servo.clone_from(prev);
                                held = true;
                                warm = pose;
                                attempt = 0;
                                scale = 1.0;
                                rec.servo_holds += 1;
                                continue;
                            }
                            _ => {
                                return Err(SimError::Statics {
                                    message: format!("recording sample {k} (t = {t:.2} s): {e}"),
                                })
                            }
                        }
                    }
                    scale = if attempt == 4 { 0.0 } else { scale * 0.5 };
                }
            }
        };
        if attempt > 0 {
            rec.load_reductions += 1;
        }
        rec.newton_iterations += eq.iterations;
        let truth_pose = eq.t_base_platform;
        pose = Some(truth_pose);
        rec.t_s.push(t);
        rec.t_base_platform_measured
            .push(sensors.measure_platform(m, &truth_pose));
        rec.servo_measured_rad.push(sensors.measure_servos(&servo));
        rec.base_wrench_measured
            .push(sensors.measure_wrench(&eq.base_wrench));
        rec.t_base_platform_true.push(truth_pose);
        rec.servo_true_rad.push(servo.clone());
        last_servo = Some(servo.clone());
        rec.servo_command_rad.push(command);
        rec.base_wrench_true.push(eq.base_wrench);
        rec.external_wrench_true.push(load.map(|w| w * scale));
        rec.gravity_in_base_mps2
            .push([gravity.x, gravity.y, gravity.z]);
        if (k + 1) % 100 == 0 {
            progress.inc(100);
        }
    }
    progress.inc((n % 100) as u64);
    Ok(rec)
}
