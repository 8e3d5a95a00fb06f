//! The wrist's instruments, applied to the simulator's true platform pose,
//! servo angles and base wrench at the camera's 100 Hz.
//!
//! * Internal camera (OV9281, M12 lens, 1280x720, 100 Hz) reading a 7.8 mm
//!   tag25h9 about 5 cm away: white Gaussian noise on the tag pose in the
//!   camera frame, 0.1 mm per in-plane axis, 0.3 mm along the optical axis,
//!   0.3 deg for the tag's tilt (rotation about the in-plane axes) and 0.1 deg
//!   about the optical axis. Why: the tag spans about 140 px at that range
//!   (f about 900 px), so sub-pixel corner noise moves it laterally by
//!   hundredths of a millimetre, but range and tilt come from the tag's
//!   apparent size and foreshortening and are several times worse (Abbas et
//!   al., "Analysis and improvements in AprilTag based state estimation",
//!   Sensors 2019: error mostly along the optical axis and in out-of-plane
//!   rotation). We round the lateral figure up to 0.1 mm to cover lens
//!   calibration and mount vibration, which the paper's setup does not
//!   quantify. The pose is then carried to the platform through the
//!   mechanism file's camera and tag frames.
//! * Servo feedback (Feetech FT1117M-FB's analog feedback read by a Pololu
//!   Mini Maestro 18's 10-bit ADC): the servo's true angle one sample (10 ms)
//!   late, quantised to 0.3 deg (about 600 ADC counts over the 180 deg
//!   stroke, the feedback potentiometer spanning part of the 0-5 V range).
//! * Base F/T sensor: the single-HSA twin's model ([`crate::SensorConfig`]:
//!   white noise, drifting bias, quantisation), on the total base wrench.
//!
//! All noise comes from seeded ChaCha streams, one per instrument.

use leap_mechanism::Mechanism;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::sensors::{SensorConfig, SensorState};

/// Noise of the wrist's instruments. SI; all >= 0, 0 switches a part off.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WristSensorConfig {
    /// Tag position noise across the optical axis, per axis.
    pub camera_inplane_sigma_m: f64,
    /// Tag position noise along the optical axis.
    pub camera_axial_sigma_m: f64,
    /// Tag rotation noise about the two in-plane axes (tilt).
    pub camera_tilt_sigma_rad: f64,
    /// Tag rotation noise about the optical axis.
    pub camera_roll_sigma_rad: f64,
    /// Servo feedback quantum.
    pub servo_quantum_rad: f64,
    /// Servo feedback delay in samples.
    pub servo_delay_samples: usize,
    /// The base F/T sensor.
    pub force_torque: SensorConfig,
}

impl Default for WristSensorConfig {
    fn default() -> Self {
        WristSensorConfig {
            camera_inplane_sigma_m: 1.0e-4,
            camera_axial_sigma_m: 3.0e-4,
            camera_tilt_sigma_rad: 0.3f64.to_radians(),
            camera_roll_sigma_rad: 0.1f64.to_radians(),
            servo_quantum_rad: 0.3f64.to_radians(),
            servo_delay_samples: 1,
            force_torque: SensorConfig::default(),
        }
    }
}

impl WristSensorConfig {
    /// Perfect instruments.
    pub fn none() -> WristSensorConfig {
        WristSensorConfig {
            camera_inplane_sigma_m: 0.0,
            camera_axial_sigma_m: 0.0,
            camera_tilt_sigma_rad: 0.0,
            camera_roll_sigma_rad: 0.0,
            servo_quantum_rad: 0.0,
            servo_delay_samples: 0,
            force_torque: SensorConfig::none(),
        }
    }

    /// Every figure finite and >= 0; names the field that is not.
    pub fn validate(&self) -> Result<(), String> {
        for (name, v) in [
            ("camera_inplane_sigma_m", self.camera_inplane_sigma_m),
            ("camera_axial_sigma_m", self.camera_axial_sigma_m),
            ("camera_tilt_sigma_rad", self.camera_tilt_sigma_rad),
            ("camera_roll_sigma_rad", self.camera_roll_sigma_rad),
            ("servo_quantum_rad", self.servo_quantum_rad),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{name} must be finite and >= 0, got {v}"));
            }
        }
        self.force_torque.validate()
    }
}

/// Running state of the wrist's instruments during one recording.
pub struct WristSensors {
    cfg: WristSensorConfig,
    camera_rng: ChaCha8Rng,
    servo_history: Vec<Vec<f64>>,
    ft: SensorState,
}

fn gauss(rng: &mut ChaCha8Rng, sigma: f64) -> f64 {
    if sigma == 0.0 {
        return 0.0;
    }
    let z: f64 = StandardNormal.sample(rng);
    z * sigma
}

impl WristSensors {
    pub fn new(cfg: &WristSensorConfig, dt_s: f64, seed: u64) -> WristSensors {
        WristSensors {
            cfg: cfg.clone(),
            camera_rng: ChaCha8Rng::seed_from_u64(seed ^ 0x0CA3_E7A0),
            servo_history: Vec::new(),
            ft: SensorState::new(&cfg.force_torque, dt_s, seed ^ 0x00F7_5E45),
        }
    }

    /// The platform pose as the camera reports it.
    pub fn measure_platform(
        &mut self,
        m: &Mechanism,
        t_base_platform: &Isometry3<f64>,
    ) -> Isometry3<f64> {
        let c = &self.cfg;
        let t_camera_tag = m.t_base_camera().inverse() * t_base_platform * m.t_platform_tag();
        let rng = &mut self.camera_rng;
        let dp = Vector3::new(
            gauss(rng, c.camera_inplane_sigma_m),
            gauss(rng, c.camera_inplane_sigma_m),
            gauss(rng, c.camera_axial_sigma_m),
        );
        let dw = Vector3::new(
            gauss(rng, c.camera_tilt_sigma_rad),
            gauss(rng, c.camera_tilt_sigma_rad),
            gauss(rng, c.camera_roll_sigma_rad),
        );
        let noisy = Isometry3::from_parts(
            Translation3::from(t_camera_tag.translation.vector + dp),
            UnitQuaternion::from_scaled_axis(dw) * t_camera_tag.rotation,
        );
        m.platform_from_tag(&noisy)
    }

    /// The servo angles as the Maestro reports them (delayed, quantised).
    pub fn measure_servos(&mut self, true_rad: &[f64]) -> Vec<f64> {
        self.servo_history.push(true_rad.to_vec());
        let d = self.cfg.servo_delay_samples;
        let idx = self.servo_history.len().saturating_sub(1 + d);
        let q = self.cfg.servo_quantum_rad;
        let out = self.servo_history[idx]
            .iter()
            .map(|s| if q > 0.0 { (s / q).round() * q } else { *s })
            .collect();
        if self.servo_history.len() > d + 1 {
            self.servo_history.remove(0);
        }
        out
    }

    /// The base wrench as the F/T sensor reports it.
    pub fn measure_wrench(&mut self, truth: &[f64; 6]) -> [f64; 6] {
        self.ft.measure_wrench(truth)
    }
}
