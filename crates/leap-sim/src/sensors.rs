//! Models of the paper's two measuring instruments, applied to the simulator's
//! true poses and wrenches at the sensors' own rate (360 Hz) before the
//! recording is filtered and resampled.
//!
//! * Motion capture (OptiTrack): white Gaussian jitter on the position (0.1 mm
//!   per axis by default, about 0.17 mm as a 3-D RMS) and on the orientation
//!   (0.1 degree per axis as a rotation vector), the sub-millimetre, sub-degree
//!   class of a marker-based rigid body at short range. The physics always sees
//!   the true pose; only the recorded pose carries the noise, as in the lab.
//! * Force/torque sensor (Robotous RFT60-HA01 class): white noise (0.04 N per
//!   force axis, 1.5 mN m per torque axis), a bias that drifts as a slow,
//!   bounded random walk (Ornstein-Uhlenbeck with a 10-minute time constant;
//!   stationary spread 0.035 N and 1.7 mN m, reached within minutes, as a
//!   tared sensor wanders with temperature), and quantisation to the
//!   sensor's resolution (0.1 N and 2 mN m, the "resolution ~0.1 N / a few mN m"
//!   of this sensor class).
//! * The rig ([`crate::rig`], field `rig`): the bias is a process of the rig's
//!   clock, zero at the last tare and carried across recordings made one after
//!   another without a new tare; cross-talk; a constant misregistration
//!   between the motion-capture and the F/T frame; latency and jitter of the
//!   pose stream behind the F/T stream; occlusion dropouts. On by default,
//!   each with its own switch (level 0).
//!
//! The white noise, jitter and dropouts are drawn from one seeded ChaCha
//! stream per recording; the rig's faults and drift from the rig's seed.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::RngExt;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::rig::{Drift, PoseStream, RigConfig, RigFaults};

/// Noise of the recorded pose and wrench. SI units; all fields >= 0, and 0
/// switches that part off.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SensorConfig {
    /// Motion-capture position jitter, standard deviation per axis.
    pub mocap_position_sigma_m: f64,
    /// Motion-capture orientation jitter, standard deviation per axis of the
    /// rotation vector.
    pub mocap_rotation_sigma_rad: f64,
    /// F/T white noise per force axis.
    pub force_sigma_n: f64,
    /// F/T white noise per torque axis.
    pub torque_sigma_nm: f64,
    /// Stationary standard deviation of the force bias.
    pub force_bias_sigma_n: f64,
    /// Stationary standard deviation of the torque bias.
    pub torque_bias_sigma_nm: f64,
    /// Correlation time of the bias random walk.
    pub bias_time_constant_s: f64,
    /// Quantisation step of the force output (0 = none).
    pub force_resolution_n: f64,
    /// Quantisation step of the torque output (0 = none).
    pub torque_resolution_nm: f64,
    /// The rig's faults and the recording's place on its clock.
    #[serde(default)]
    pub rig: RigConfig,
}

impl Default for SensorConfig {
    fn default() -> Self {
        SensorConfig {
            mocap_position_sigma_m: 1.0e-4,
            mocap_rotation_sigma_rad: 0.1f64.to_radians(),
            force_sigma_n: 0.04,
            torque_sigma_nm: 1.5e-3,
            force_bias_sigma_n: 0.035,
            torque_bias_sigma_nm: 1.7e-3,
            bias_time_constant_s: 600.0,
            force_resolution_n: 0.1,
            torque_resolution_nm: 2.0e-3,
            rig: RigConfig::default(),
        }
    }
}

impl SensorConfig {
    /// Perfect instruments: the recording is the simulator's truth (filtered
    /// and resampled only).
    pub fn none() -> SensorConfig {
        SensorConfig {
            mocap_position_sigma_m: 0.0,
            mocap_rotation_sigma_rad: 0.0,
            force_sigma_n: 0.0,
            torque_sigma_nm: 0.0,
            force_bias_sigma_n: 0.0,
            torque_bias_sigma_nm: 0.0,
            bias_time_constant_s: 600.0,
            force_resolution_n: 0.0,
            torque_resolution_nm: 0.0,
            rig: RigConfig::none(),
        }
    }

    /// Check the configuration; the message names the field and value.
    pub fn validate(&self) -> Result<(), String> {
        for (n, v) in [
            ("mocap_position_sigma_m", self.mocap_position_sigma_m),
            ("mocap_rotation_sigma_rad", self.mocap_rotation_sigma_rad),
            ("force_sigma_n", self.force_sigma_n),
            ("torque_sigma_nm", self.torque_sigma_nm),
            ("force_bias_sigma_n", self.force_bias_sigma_n),
            ("torque_bias_sigma_nm", self.torque_bias_sigma_nm),
            ("force_resolution_n", self.force_resolution_n),
            ("torque_resolution_nm", self.torque_resolution_nm),
        ] {
            if !v.is_finite() || v < 0.0 {
                return Err(format!("sensor {n} must be finite and >= 0, got {v}"));
            }
        }
        let tau = self.bias_time_constant_s;
        if !tau.is_finite() || tau <= 0.0 {
            return Err(format!(
                "sensor bias_time_constant_s must be finite and > 0, got {tau}"
            ));
        }
        self.rig.validate()
    }

    /// Whether every instrument is perfect (the recording is the truth).
    pub fn is_perfect(&self) -> bool {
        let r = &self.rig;
        [
            self.mocap_position_sigma_m,
            self.mocap_rotation_sigma_rad,
            self.force_sigma_n,
            self.torque_sigma_nm,
            self.force_bias_sigma_n,
            self.torque_bias_sigma_nm,
            self.force_resolution_n,
            self.torque_resolution_nm,
            r.crosstalk_sigma,
            r.misregistration_m,
            r.misregistration_rad,
            r.mocap_latency_s,
            r.mocap_jitter_s,
            r.occlusion_rate_hz,
        ]
        .iter()
        .all(|v| *v == 0.0)
    }
}

/// Bias updates per second (the drift is slow; between updates it is held).
const BIAS_UPDATE_HZ: f64 = 10.0;

/// The running state of both instruments during one recording.
#[derive(Clone, Debug)]
pub struct SensorState {
    cfg: SensorConfig,
    rng: ChaCha8Rng,
    bias: [f64; 6],
    drift: Drift,
    faults: RigFaults,
    stream: PoseStream,
    dt_s: f64,
    /// Rig clock of the next sample and of the last tare [s].
    rig_t_s: f64,
    tare_s: f64,
    samples: u64,
    bias_every: u64,
    noisy: bool,
}

impl SensorState {
    /// Instruments sampling every `dt_s` seconds, noise from `seed`.
    pub fn new(cfg: &SensorConfig, dt_s: f64, seed: u64) -> SensorState {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        // a recording without a place on the rig's clock sits somewhere in a
        // day-long session
        let drawn: f64 = rng.random_range(0.0..86_400.0);
        let start = cfg.rig.start_s.unwrap_or(drawn);
        let tare = cfg.rig.tare_s.unwrap_or(start);
        let sigma = [
            cfg.force_bias_sigma_n,
            cfg.force_bias_sigma_n,
            cfg.force_bias_sigma_n,
            cfg.torque_bias_sigma_nm,
            cfg.torque_bias_sigma_nm,
            cfg.torque_bias_sigma_nm,
        ];
        let stream_seed = rng.random::<u64>();
        SensorState {
            cfg: cfg.clone(),
            rng,
            bias: [0.0; 6],
            drift: Drift::new(cfg.rig.seed, sigma, cfg.bias_time_constant_s),
            faults: RigFaults::of(&cfg.rig),
            stream: PoseStream::new(&cfg.rig, dt_s, stream_seed),
            dt_s,
            rig_t_s: start,
            tare_s: tare,
            samples: 0,
            bias_every: ((1.0 / (BIAS_UPDATE_HZ * dt_s)).round() as u64).max(1),
            noisy: !cfg.is_perfect(),
        }
    }

    fn n(&mut self) -> f64 {
        self.rng.sample(StandardNormal)
    }

    /// What the motion-capture system reports for the true pose (the F/T
    /// frame's truth): in the misregistered mocap frame, late, with dropouts,
    /// with jitter. Call once per sample, before [`SensorState::measure_wrench`].
    pub fn measure_pose(&mut self, truth: &Isometry3<f64>) -> Isometry3<f64> {
        if !self.noisy {
            return *truth;
        }
        let in_mocap = self.faults.t_ft_mocap.inverse() * truth;
        let delivered = self.stream.push(&in_mocap);
        let sp = self.cfg.mocap_position_sigma_m;
        let sr = self.cfg.mocap_rotation_sigma_rad;
        let dp = Vector3::new(self.n(), self.n(), self.n()) * sp;
        let dr = Vector3::new(self.n(), self.n(), self.n()) * sr;
        Isometry3::from_parts(
            Translation3::from(delivered.translation.vector + dp),
            UnitQuaternion::from_scaled_axis(dr) * delivered.rotation,
        )
    }

    /// What the F/T sensor reports for the true wrench `[fx, fy, fz, tx, ty, tz]`.
    pub fn measure_wrench(&mut self, truth: &[f64; 6]) -> [f64; 6] {
        if !self.noisy {
            return *truth;
        }
        if self.samples.is_multiple_of(self.bias_every) {
            self.bias = self.drift.bias(self.rig_t_s, self.tare_s);
        }
        self.samples += 1;
        self.rig_t_s += self.dt_s;
        let seen = self.faults.apply_crosstalk(truth);
        let mut out = [0.0; 6];
        for (i, o) in out.iter_mut().enumerate() {
            let (white, res) = if i < 3 {
                (self.cfg.force_sigma_n, self.cfg.force_resolution_n)
            } else {
                (self.cfg.torque_sigma_nm, self.cfg.torque_resolution_nm)
            };
            let v = seen[i] + self.bias[i] + white * self.n();
            *o = if res > 0.0 {
                (v / res).round() * res
            } else {
                v
            };
        }
        out
    }

    /// The current F/T bias (for tests and diagnostics).
    pub fn bias(&self) -> [f64; 6] {
        self.bias
    }

    /// Rig clock of the next sample [s] (where a following recording
    /// without a new tare starts).
    pub fn rig_time_s(&self) -> f64 {
        self.rig_t_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stats(v: &[f64]) -> (f64, f64) {
        let m = v.iter().sum::<f64>() / v.len() as f64;
        let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64;
        (m, var.sqrt())
    }

    #[test]
    fn noise_free_sensors_return_the_truth() {
        let mut s = SensorState::new(&SensorConfig::none(), 1.0 / 360.0, 1);
        let p = Isometry3::translation(0.01, 0.02, 0.07);
        assert_eq!(s.measure_pose(&p), p);
        let w = [0.1, -0.2, 3.0, 0.001, 0.002, -0.003];
        assert_eq!(s.measure_wrench(&w), w);
    }

    #[test]
    fn mocap_noise_has_the_configured_spread() {
        let cfg = SensorConfig {
            rig: RigConfig::none(),
            ..SensorConfig::default()
        };
        let mut s = SensorState::new(&cfg, 1.0 / 360.0, 5);
        let truth = Isometry3::translation(0.0, 0.0, 0.068);
        let mut dx = Vec::new();
        let mut ang = Vec::new();
        for _ in 0..20000 {
            let m = s.measure_pose(&truth);
            dx.push(m.translation.vector.x);
            ang.push(m.rotation.angle());
        }
        let (mean, sd) = stats(&dx);
        assert!(mean.abs() < 5e-6, "position mean {mean}");
        assert!((sd / 1e-4 - 1.0).abs() < 0.05, "position sd {sd}");
        // Angle of a 3-D isotropic Gaussian rotation vector: RMS = sqrt(3) sigma.
        let rms = (ang.iter().map(|a| a * a).sum::<f64>() / ang.len() as f64).sqrt();
        let want = 3f64.sqrt() * 0.1f64.to_radians();
        assert!(
            (rms / want - 1.0).abs() < 0.05,
            "rotation rms {rms} vs {want}"
        );
    }

    #[test]
    fn ft_noise_quantisation_and_bias_drift() {
        let cfg = SensorConfig {
            force_bias_sigma_n: 0.0,
            torque_bias_sigma_nm: 0.0,
            rig: RigConfig::none(),
            ..SensorConfig::default()
        };
        let mut s = SensorState::new(&cfg, 1.0 / 360.0, 9);
        let truth = [0.33, 0.0, 1.0, 0.0, 0.0, 0.01];
        let mut fx = Vec::new();
        let mut tz = Vec::new();
        for _ in 0..20000 {
            let m = s.measure_wrench(&truth);
            // Quantised to the resolution.
            assert!(((m[0] / 0.1) - (m[0] / 0.1).round()).abs() < 1e-9);
            fx.push(m[0]);
            tz.push(m[5]);
        }
        // Quantisation adds res^2/12 to the variance and keeps the mean (dithered).
        let (m, sd) = stats(&fx);
        let want = (0.04f64.powi(2) + 0.1f64.powi(2) / 12.0).sqrt();
        assert!((m - 0.33).abs() < 0.005, "fx mean {m}");
        assert!((sd / want - 1.0).abs() < 0.08, "fx sd {sd} vs {want}");
        let (m, sd) = stats(&tz);
        let want = (1.5e-3f64.powi(2) + 2e-3f64.powi(2) / 12.0).sqrt();
        assert!((m - 0.01).abs() < 2e-4, "tz mean {m}");
        assert!((sd / want - 1.0).abs() < 0.08, "tz sd {sd} vs {want}");

        // Bias: zero at the tare, and carried on into the next recording on
        // the same rig when it starts where this one ended without a tare.
        let cfg = SensorConfig {
            rig: RigConfig {
                start_s: Some(100.0),
                tare_s: Some(100.0),
                ..RigConfig::none()
            },
            ..SensorConfig::default()
        };
        let dt = 1.0 / 360.0;
        let mut s = SensorState::new(&cfg, dt, 2);
        s.measure_wrench(&[0.0; 6]);
        assert_eq!(s.bias(), [0.0; 6]);
        for _ in 0..360 * 1200 {
            s.measure_wrench(&[0.0; 6]);
        }
        let end = s.bias();
        assert!(end[2].abs() > 1e-4, "no drift in 20 min: {end:?}");
        let next = SensorConfig {
            rig: RigConfig {
                start_s: Some(s.rig_time_s()),
                tare_s: Some(100.0),
                ..RigConfig::none()
            },
            ..SensorConfig::default()
        };
        let mut s2 = SensorState::new(&next, dt, 3);
        s2.measure_wrench(&[0.0; 6]);
        for c in 0..6 {
            assert!(
                (s2.bias()[c] - end[c]).abs() < 1e-3 * 0.035,
                "{c}: {:?} vs {end:?}",
                s2.bias()
            );
        }
        // the same rig re-tared reads zero again; another recording's noise
        // seed does not change the rig's drift
        let retared = SensorConfig {
            rig: RigConfig {
                tare_s: None,
                ..next.rig.clone()
            },
            ..next
        };
        let mut s3 = SensorState::new(&retared, dt, 4);
        s3.measure_wrench(&[0.0; 6]);
        assert_eq!(s3.bias(), [0.0; 6]);
    }
}
