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
//!   white noise, bias drifting on the rig's clock, the rig's cross-talk,
//!   quantisation), on the total base wrench.
//! * The camera as part of a rig ([`CameraRigConfig`], each effect with its
//!   own switch): the tag pose reaches the recorder late and jittered beside
//!   the F/T stream, the tag is sometimes not detected (the last pose is held),
//!   and the camera's mounting in the base is known only to the CAD's and the
//!   print's tolerance, so the pose is carried to the platform through a
//!   nominal camera frame that is slightly wrong. These are the wrist's
//!   counterparts of the single-HSA rig's mocap latency, occlusions and
//!   misregistration ([`crate::rig`]), and reuse its stream and its
//!   misregistration draw.
//!
//! All noise comes from seeded ChaCha streams, one per instrument.

use leap_mechanism::Mechanism;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::rig::{PoseStream, RigConfig, RigFaults};
use crate::sensors::{SensorConfig, SensorState};

/// The camera's faults as a rig has them: levels, all assumed (the paper does
/// not characterise its camera pipeline), each 0 to switch it off.
///
/// * Latency 15 ms, jitter 2 ms (one sigma): exposure (up to the 10 ms frame),
///   USB transfer of a 1280x720 frame and the AprilTag detection on the host,
///   counted from mid-exposure to the time stamp, against an F/T stream
///   stamped on arrival. A global-shutter camera at 100 Hz cannot do much
///   better; a loaded host does worse.
/// * Missed detections: one every 20 s on average, 50 ms long (five frames):
///   motion blur in fast servo moves and glare on the printed tag. The last
///   detected pose is held meanwhile, as a sample-and-hold resampler does.
/// * Mounting error of the camera in the base: 0.5 mm in a random direction
///   and 0.5 deg about a random axis, constant for the rig (printed parts of
///   +-0.2-0.3 mm, a hand-tightened M12 lens holder; a camera calibration of
///   the extrinsics would reduce it and is not assumed).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct CameraRigConfig {
    /// Identity of the rig: its camera mounting error.
    pub seed: u64,
    /// Lag of the tag-pose stream behind the F/T stream [s].
    pub latency_s: f64,
    /// One-sigma time-stamp jitter of the tag-pose stream [s].
    pub jitter_s: f64,
    /// Mean rate at which missed-detection stretches start [1/s].
    pub dropout_rate_hz: f64,
    /// Mean length of a missed-detection stretch [s].
    pub dropout_mean_s: f64,
    /// Offset of the real camera frame from the nominal one [m].
    pub mounting_offset_m: f64,
    /// Rotation of the real camera frame from the nominal one [rad].
    pub mounting_rotation_rad: f64,
}

/// The default wrist rig's seed (its camera mounting error).
pub const DEFAULT_WRIST_RIG_SEED: u64 = 0x0C0A_4215;

impl Default for CameraRigConfig {
    fn default() -> Self {
        CameraRigConfig {
            seed: DEFAULT_WRIST_RIG_SEED,
            latency_s: 0.015,
            jitter_s: 0.002,
            dropout_rate_hz: 1.0 / 20.0,
            dropout_mean_s: 0.05,
            mounting_offset_m: 0.5e-3,
            mounting_rotation_rad: 0.5f64.to_radians(),
        }
    }
}

impl CameraRigConfig {
    /// A camera that is mounted exactly where the mechanism file says and
    /// whose poses arrive in step with the F/T sensor, every frame.
    pub fn none() -> CameraRigConfig {
        CameraRigConfig {
            latency_s: 0.0,
            jitter_s: 0.0,
            dropout_rate_hz: 0.0,
            mounting_offset_m: 0.0,
            mounting_rotation_rad: 0.0,
            ..CameraRigConfig::default()
        }
    }

    /// The same levels as the single-HSA rig's pose-stream fields, so that the
    /// stream and the misregistration draw are the rig module's own.
    fn as_rig(&self) -> RigConfig {
        RigConfig {
            seed: self.seed,
            misregistration_m: self.mounting_offset_m,
            misregistration_rad: self.mounting_rotation_rad,
            mocap_latency_s: self.latency_s,
            mocap_jitter_s: self.jitter_s,
            occlusion_rate_hz: self.dropout_rate_hz,
            occlusion_mean_s: self.dropout_mean_s,
            ..RigConfig::none()
        }
    }

    /// Levels finite and >= 0 (and in range); the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        self.as_rig().validate().map_err(|e| {
            e.replace("rig.mocap_latency_s", "camera_rig.latency_s")
                .replace("rig.mocap_jitter_s", "camera_rig.jitter_s")
                .replace("rig.occlusion_rate_hz", "camera_rig.dropout_rate_hz")
                .replace("rig.occlusion_mean_s", "camera_rig.dropout_mean_s")
                .replace("rig.misregistration_m", "camera_rig.mounting_offset_m")
                .replace(
                    "rig.misregistration_rad",
                    "camera_rig.mounting_rotation_rad",
                )
        })
    }
}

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
    /// The camera's latency, missed detections and mounting error.
    #[serde(default)]
    pub camera_rig: CameraRigConfig,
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
            camera_rig: CameraRigConfig::default(),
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
            camera_rig: CameraRigConfig::none(),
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
        self.camera_rig.validate()?;
        self.force_torque.validate()
    }
}

/// Running state of the wrist's instruments during one recording.
pub struct WristSensors {
    cfg: WristSensorConfig,
    camera_rng: ChaCha8Rng,
    servo_history: Vec<Vec<f64>>,
    ft: SensorState,
    /// The tag-pose stream as it reaches the recorder (late, with gaps).
    tag_stream: PoseStream,
    /// The real camera frame in the nominal one (the mounting error).
    t_nominal_real_camera: Isometry3<f64>,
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
            tag_stream: PoseStream::new(&cfg.camera_rig.as_rig(), dt_s, seed ^ 0x7A65_7EA3),
            t_nominal_real_camera: RigFaults::of(&cfg.camera_rig.as_rig()).t_ft_mocap,
        }
    }

    /// The platform pose as the camera reports it.
    pub fn measure_platform(
        &mut self,
        m: &Mechanism,
        t_base_platform: &Isometry3<f64>,
    ) -> Isometry3<f64> {
        let c = &self.cfg;
        // The real camera sees the tag; the pose is carried back through the
        // nominal camera frame the mechanism file gives.
        let t_base_real_camera = m.t_base_camera() * self.t_nominal_real_camera;
        let seen = t_base_real_camera.inverse() * t_base_platform * m.t_platform_tag();
        let t_camera_tag = self.tag_stream.push(&seen);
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Only the camera rig's effects named by `set`, every noise off.
    fn only(set: impl FnOnce(&mut CameraRigConfig)) -> WristSensorConfig {
        let mut cfg = WristSensorConfig::none();
        set(&mut cfg.camera_rig);
        cfg
    }

    /// A platform pose that moves with the sample index.
    fn moving(i: usize) -> Isometry3<f64> {
        let t = i as f64 * 0.01;
        Isometry3::from_parts(
            Translation3::new(0.004 * (3.0 * t).sin(), 0.0, 0.10 + 0.003 * t),
            UnitQuaternion::from_euler_angles(0.1 * (2.0 * t).sin(), 0.05 * t, 0.0),
        )
    }

    fn pose_error(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
        let d = a.inverse() * b;
        d.translation.vector.norm() + d.rotation.angle() * 0.05
    }

    #[test]
    fn perfect_instruments_report_the_truth() {
        let m = Mechanism::paper_wrist();
        let mut s = WristSensors::new(&WristSensorConfig::none(), 0.01, 3);
        for i in 0..50 {
            let p = moving(i);
            assert!(pose_error(&s.measure_platform(&m, &p), &p) < 1e-12);
        }
    }

    #[test]
    fn the_mounting_error_is_one_constant_frame_error_of_the_stated_size() {
        let m = Mechanism::paper_wrist();
        let cfg = only(|c| {
            c.mounting_offset_m = 0.5e-3;
            c.mounting_rotation_rad = 0.5f64.to_radians();
        });
        let mut s = WristSensors::new(&cfg, 0.01, 3);
        // measured = C * truth with C = T_bc E^-1 T_bc^-1, the same for every pose
        let c0 = s.measure_platform(&m, &moving(0)) * moving(0).inverse();
        for i in [7, 40, 90] {
            let ci = s.measure_platform(&m, &moving(i)) * moving(i).inverse();
            assert!(pose_error(&c0, &ci) < 1e-9, "the error moved with the pose");
        }
        let angle = c0.rotation.angle().to_degrees();
        assert!((angle - 0.5).abs() < 1e-6, "rotation error {angle} deg");
        // undone in the camera's frame it is the stated mounting error
        let t_bc = m.t_base_camera();
        let e = t_bc.inverse() * c0 * t_bc;
        let off = e.translation.vector.norm();
        assert!((off - 0.5e-3).abs() < 1e-9, "mounting offset {off} m");
        assert!((e.rotation.angle().to_degrees() - 0.5).abs() < 1e-6);
    }

    #[test]
    fn latency_delivers_the_pose_of_two_frames_ago() {
        let m = Mechanism::paper_wrist();
        let mut s = WristSensors::new(&only(|c| c.latency_s = 0.02), 0.01, 3);
        for i in 0..60 {
            let got = s.measure_platform(&m, &moving(i));
            if i >= 2 {
                assert!(pose_error(&got, &moving(i - 2)) < 1e-9, "sample {i}");
                assert!(pose_error(&got, &moving(i)) > 1e-6, "sample {i} not late");
            }
        }
    }

    #[test]
    fn missed_detections_hold_the_last_pose_and_end() {
        let m = Mechanism::paper_wrist();
        let cfg = only(|c| {
            c.dropout_rate_hz = 2.0;
            c.dropout_mean_s = 0.05;
        });
        let mut s = WristSensors::new(&cfg, 0.01, 11);
        let got: Vec<_> = (0..3000)
            .map(|i| s.measure_platform(&m, &moving(i)))
            .collect();
        let held = got
            .windows(2)
            .filter(|w| pose_error(&w[0], &w[1]) < 1e-15)
            .count();
        let fresh = (0..3000)
            .filter(|&i| pose_error(&got[i], &moving(i)) < 1e-9)
            .count();
        // 30 s at 2 starts/s of 50 ms: about 10% of frames held
        assert!((150..600).contains(&held), "{held} held frames");
        assert_eq!(fresh + held, 3000, "a frame was neither fresh nor held");
    }

    #[test]
    fn bad_camera_levels_name_the_field() {
        let cfg = only(|c| c.latency_s = -1.0);
        let e = cfg.validate().unwrap_err();
        assert!(e.contains("camera_rig.latency_s"), "{e}");
        let cfg = only(|c| c.mounting_rotation_rad = f64::NAN);
        let e = cfg.validate().unwrap_err();
        assert!(e.contains("camera_rig.mounting_rotation_rad"), "{e}");
    }
}
