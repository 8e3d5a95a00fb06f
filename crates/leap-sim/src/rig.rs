//! The parts of the instruments that belong to the rig rather than to one
//! recording: what makes simulated sensing as unkind as a real bench.
//!
//! A real rig keeps its faults from one recording to the next. Here they are
//! functions of the rig (its seed) and of the rig's clock, so recordings made
//! one after another on the same rig share them:
//!
//! * **F/T bias drift across recordings.** The bias is a slow random process
//!   of the rig's clock, the Rice (random-phase spectral) representation of an
//!   Ornstein-Uhlenbeck process: per channel [`DRIFT_TERMS`] sinusoids with
//!   Lorentzian-distributed frequencies (the OU spectrum for the configured
//!   time constant) and random phases. The sensor reads `d(t) - d(t_tare)`:
//!   tared at `t_tare`, the bias is zero there and wanders afterwards, through
//!   as many recordings as follow without a new tare.
//! * **Cross-talk.** A constant 6x6 matrix `C = I + E` applied to the true
//!   wrench; `E` has independent normal entries off the diagonal (1% by
//!   default within the force and within the torque block, the same 1% with a
//!   30 mm length scale between the blocks: the sensor's radius). Calibrated
//!   6-axis strain-gauge sensors of this class are specified with cross-talk of
//!   a few per cent of full scale at most; 1% (one sigma per term) is a
//!   moderate, assumed level, not a datasheet value.
//! * **Frame misregistration.** The motion-capture frame and the F/T frame are
//!   registered by hand on a real bench; a constant error remains. Default
//!   1.5 mm of offset in a random direction and 0.5 deg of rotation about a
//!   random axis (the 1-2 mm and 0.5 deg; marker placement on a
//!   printed cap and a hand-measured sensor origin).
//! * **Latency and jitter between the streams.** The pose stream (OptiTrack,
//!   camera exposure, reconstruction, network) lags the F/T stream by a
//!   constant 6 ms with 1 ms (one sigma) of timestamp jitter per sample: the
//!   order of the few milliseconds of system latency OptiTrack states for its
//!   cameras, plus transport. Assumed levels.
//! * **Occlusion dropouts.** The hand holding the top hides markers: dropouts
//!   start at random (on average one every 30 s) and last an exponentially
//!   distributed time (mean 0.15 s); meanwhile the pose stream repeats its last
//!   good pose, as a sample-and-hold resampler of a stream with gaps does.
//!   Assumed levels, for a hand-held rigid body.
//!
//! Each effect has a switch: its level 0 turns it off.

use nalgebra::{Isometry3, Matrix6, Translation3, Unit, UnitQuaternion, Vector3, Vector6};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

/// Sinusoids per channel of the drift process.
pub const DRIFT_TERMS: usize = 16;
/// Length scale between force and torque cross-talk [m] (the RFT60's radius).
const CROSSTALK_ARM_M: f64 = 0.030;

/// The rig's faults and where a recording sits on the rig's clock.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RigConfig {
    /// Identity of the rig: its cross-talk, misregistration and drift.
    pub seed: u64,
    /// Rig clock at the recording's first sample [s]; `None`: a time drawn
    /// from the recording's seed (somewhere in a long session).
    pub start_s: Option<f64>,
    /// Rig clock of the last tare [s]; `None`: tared at the recording's start.
    pub tare_s: Option<f64>,
    /// One-sigma cross-talk per off-diagonal term (0 = none).
    pub crosstalk_sigma: f64,
    /// Offset between the motion-capture and the F/T frame [m] (0 = none).
    pub misregistration_m: f64,
    /// Rotation between the two frames [rad] (0 = none).
    pub misregistration_rad: f64,
    /// Constant lag of the pose stream behind the F/T stream [s] (0 = none).
    pub mocap_latency_s: f64,
    /// One-sigma timestamp jitter of the pose stream [s] (0 = none).
    pub mocap_jitter_s: f64,
    /// Mean rate at which occlusion dropouts start [1/s] (0 = none).
    pub occlusion_rate_hz: f64,
    /// Mean length of a dropout [s].
    pub occlusion_mean_s: f64,
}

/// The default rig of the project (one bench, like the paper's).
pub const DEFAULT_RIG_SEED: u64 = 0x0B1E_5EED;

impl Default for RigConfig {
    fn default() -> Self {
        RigConfig {
            seed: DEFAULT_RIG_SEED,
            start_s: None,
            tare_s: None,
            crosstalk_sigma: 0.01,
            misregistration_m: 1.5e-3,
            misregistration_rad: 0.5f64.to_radians(),
            mocap_latency_s: 0.006,
            mocap_jitter_s: 0.001,
            occlusion_rate_hz: 1.0 / 30.0,
            occlusion_mean_s: 0.15,
        }
    }
}

impl RigConfig {
    /// A perfect rig: no cross-talk, registration exact, streams in step, no
    /// occlusions (the bias, if any, still drifts on the rig's clock).
    pub fn none() -> RigConfig {
        RigConfig {
            crosstalk_sigma: 0.0,
            misregistration_m: 0.0,
            misregistration_rad: 0.0,
            mocap_latency_s: 0.0,
            mocap_jitter_s: 0.0,
            occlusion_rate_hz: 0.0,
            ..RigConfig::default()
        }
    }

    /// Check the levels; the message names the field and value.
    pub fn validate(&self) -> Result<(), String> {
        for (n, v) in [
            ("rig.crosstalk_sigma", self.crosstalk_sigma),
            ("rig.misregistration_m", self.misregistration_m),
            ("rig.misregistration_rad", self.misregistration_rad),
            ("rig.mocap_latency_s", self.mocap_latency_s),
            ("rig.mocap_jitter_s", self.mocap_jitter_s),
            ("rig.occlusion_rate_hz", self.occlusion_rate_hz),
        ] {
            if !v.is_finite() || v < 0.0 {
                return Err(format!("sensor {n} must be finite and >= 0, got {v}"));
            }
        }
        if self.mocap_latency_s > 1.0 || self.mocap_jitter_s > 0.1 {
            return Err(format!(
                "sensor rig.mocap_latency_s must be <= 1 s and rig.mocap_jitter_s <= 0.1 s, got {} and {}",
                self.mocap_latency_s, self.mocap_jitter_s
            ));
        }
        if self.occlusion_rate_hz > 0.0
            && (!self.occlusion_mean_s.is_finite() || self.occlusion_mean_s <= 0.0)
        {
            return Err(format!(
                "sensor rig.occlusion_mean_s must be finite and > 0, got {}",
                self.occlusion_mean_s
            ));
        }
        for (n, v) in [("rig.start_s", self.start_s), ("rig.tare_s", self.tare_s)] {
            if let Some(v) = v {
                if !v.is_finite() || v < 0.0 {
                    return Err(format!("sensor {n} must be finite and >= 0, got {v}"));
                }
            }
        }
        Ok(())
    }
}

fn normal(rng: &mut ChaCha8Rng) -> f64 {
    rng.sample(StandardNormal)
}

/// The slow bias process of one rig: `d_c(t) = sigma_c sqrt(2/K) sum_k
/// cos(w_k t + phi_k)`, frequencies Lorentzian with width `1/tau`.
#[derive(Clone, Debug)]
pub struct Drift {
    omega: [[f64; DRIFT_TERMS]; 6],
    phase: [[f64; DRIFT_TERMS]; 6],
    amp: [f64; 6],
}

impl Drift {
    pub fn new(rig_seed: u64, sigma: [f64; 6], tau_s: f64) -> Drift {
        let mut rng = ChaCha8Rng::seed_from_u64(rig_seed ^ 0xD21F_7000);
        let mut omega = [[0.0; DRIFT_TERMS]; 6];
        let mut phase = [[0.0; DRIFT_TERMS]; 6];
        for c in 0..6 {
            for k in 0..DRIFT_TERMS {
                // Lorentzian (Cauchy) frequency: the spectrum of an OU process
                let u: f64 = rng.random_range(0.0..1.0);
                omega[c][k] = (std::f64::consts::PI * (u - 0.5)).tan() / tau_s;
                phase[c][k] = rng.random_range(0.0..std::f64::consts::TAU);
            }
        }
        let scale = (2.0 / DRIFT_TERMS as f64).sqrt();
        Drift {
            omega,
            phase,
            amp: sigma.map(|s| s * scale),
        }
    }

    /// The process at rig time `t_s`.
    pub fn at(&self, t_s: f64) -> [f64; 6] {
        std::array::from_fn(|c| {
            if self.amp[c] == 0.0 {
                return 0.0;
            }
            let s: f64 = (0..DRIFT_TERMS)
                .map(|k| (self.omega[c][k] * t_s + self.phase[c][k]).cos())
                .sum();
            self.amp[c] * s
        })
    }

    /// What a sensor tared at `tare_s` reads as bias at `t_s`; the
    /// difference of two samples has twice the variance, hence `1/sqrt(2)`,
    /// so the spread long after a tare is the configured one.
    pub fn bias(&self, t_s: f64, tare_s: f64) -> [f64; 6] {
        let (a, b) = (self.at(t_s), self.at(tare_s));
        std::array::from_fn(|c| (a[c] - b[c]) * std::f64::consts::FRAC_1_SQRT_2)
    }
}

/// The constant faults of one rig.
#[derive(Clone, Debug)]
pub struct RigFaults {
    /// Cross-talk: measured = `crosstalk * true` (N and N m).
    pub crosstalk: Matrix6<f64>,
    /// Motion-capture frame in the F/T (base) frame: recorded pose =
    /// `t_ft_mocap.inverse() * true pose`.
    pub t_ft_mocap: Isometry3<f64>,
}

impl RigFaults {
    pub fn of(cfg: &RigConfig) -> RigFaults {
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ 0xFA17_0000);
        let s = cfg.crosstalk_sigma;
        let crosstalk = Matrix6::from_fn(|r, c| {
            let z = normal(&mut rng);
            if r == c {
                1.0
            } else {
                let force_row = r < 3;
                let force_col = c < 3;
                let scale = match (force_row, force_col) {
                    (true, true) | (false, false) => 1.0,
                    // torque -> force [1/m], force -> torque [m]
                    (true, false) => 1.0 / CROSSTALK_ARM_M,
                    (false, true) => CROSSTALK_ARM_M,
                };
                s * scale * z
            }
        });
        let dir = |rng: &mut ChaCha8Rng| {
            let v = Vector3::new(normal(rng), normal(rng), normal(rng));
            Unit::new_normalize(v)
        };
        let offset = dir(&mut rng).into_inner() * cfg.misregistration_m;
        let axis = dir(&mut rng);
        let t_ft_mocap = Isometry3::from_parts(
            Translation3::from(offset),
            UnitQuaternion::from_axis_angle(&axis, cfg.misregistration_rad),
        );
        RigFaults {
            crosstalk,
            t_ft_mocap,
        }
    }

    pub fn apply_crosstalk(&self, w: &[f64; 6]) -> [f64; 6] {
        let v = self.crosstalk * Vector6::from_column_slice(w);
        [v[0], v[1], v[2], v[3], v[4], v[5]]
    }
}

/// The pose stream as it reaches the recorder: late, jittery, with gaps.
#[derive(Clone, Debug)]
pub struct PoseStream {
    dt_s: f64,
    latency_s: f64,
    jitter_s: f64,
    /// True poses of the last samples, newest last.
    history: std::collections::VecDeque<Isometry3<f64>>,
    capacity: usize,
    /// Per-sample probability that a dropout starts / ends.
    p_start: f64,
    p_end: f64,
    in_dropout: bool,
    held: Option<Isometry3<f64>>,
    rng: ChaCha8Rng,
}

impl PoseStream {
    pub fn new(cfg: &RigConfig, dt_s: f64, seed: u64) -> PoseStream {
        let reach = cfg.mocap_latency_s + 4.0 * cfg.mocap_jitter_s;
        let capacity = (reach / dt_s).ceil() as usize + 3;
        let p_start = if cfg.occlusion_rate_hz > 0.0 {
            1.0 - (-cfg.occlusion_rate_hz * dt_s).exp()
        } else {
            0.0
        };
        let p_end = if cfg.occlusion_rate_hz > 0.0 {
            1.0 - (-dt_s / cfg.occlusion_mean_s).exp()
        } else {
            1.0
        };
        PoseStream {
            dt_s,
            latency_s: cfg.mocap_latency_s,
            jitter_s: cfg.mocap_jitter_s,
            history: std::collections::VecDeque::with_capacity(capacity),
            capacity,
            p_start,
            p_end,
            in_dropout: false,
            held: None,
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// Whether the stream is inside a dropout now (for tests).
    pub fn in_dropout(&self) -> bool {
        self.in_dropout
    }

    /// Push the true pose of this sample; returns what the stream delivers.
    pub fn push(&mut self, truth: &Isometry3<f64>) -> Isometry3<f64> {
        if self.history.len() == self.capacity {
            self.history.pop_front();
        }
        self.history.push_back(*truth);
        // dropouts: a two-state Markov chain per sample
        if self.in_dropout {
            if self.rng.random::<f64>() < self.p_end {
                self.in_dropout = false;
            }
        } else if self.p_start > 0.0 && self.rng.random::<f64>() < self.p_start {
            self.in_dropout = true;
        }
        if self.in_dropout {
            if let Some(h) = self.held {
                return h;
            }
        }
        let jitter = if self.jitter_s > 0.0 {
            self.jitter_s * normal(&mut self.rng).clamp(-4.0, 4.0)
        } else {
            0.0
        };
        let lag = ((self.latency_s + jitter) / self.dt_s).max(0.0);
        let newest = self.history.len() - 1;
        let lag = lag.min(newest as f64);
        let i = lag.floor() as usize;
        let f = lag - i as f64;
        let a = &self.history[newest - i];
        let out = if f > 0.0 && i < newest {
            let b = &self.history[newest - i - 1];
            let p = a.translation.vector * (1.0 - f) + b.translation.vector * f;
            let q = a.rotation.nlerp(&b.rotation, f);
            Isometry3::from_parts(Translation3::from(p), q)
        } else {
            *a
        };
        self.held = Some(out);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drift_is_continuous_across_recordings_and_has_its_spread() {
        let sigma = [0.035, 0.035, 0.035, 1.7e-3, 1.7e-3, 1.7e-3];
        let d = Drift::new(3, sigma, 600.0);
        // tared at 0: zero there, continuous through any later time
        assert_eq!(d.bias(0.0, 0.0), [0.0; 6]);
        let a = d.bias(1000.0, 0.0);
        let b = d.bias(1000.0 + 1e-3, 0.0);
        assert!((a[2] - b[2]).abs() < 1e-6, "{a:?} {b:?}");
        // spread over many rigs, long after the tare, is the configured one
        let mut s2 = 0.0;
        let n = 400;
        for r in 0..n {
            let d = Drift::new(r, sigma, 600.0);
            s2 += d.bias(50_000.0, 0.0)[2].powi(2);
        }
        let sd = (s2 / n as f64).sqrt();
        assert!((sd / 0.035 - 1.0).abs() < 0.15, "bias sd {sd}");
        // slow: within one minute of the tare it has barely moved
        let mut early = 0.0;
        for r in 0..n {
            early += Drift::new(r, sigma, 600.0).bias(60.0, 0.0)[2].powi(2);
        }
        let early = (early / n as f64).sqrt();
        assert!(early < 0.6 * 0.035, "early drift {early}");
    }

    #[test]
    fn faults_are_the_configured_size_and_fixed_per_rig() {
        let cfg = RigConfig::default();
        let f = RigFaults::of(&cfg);
        let g = RigFaults::of(&cfg);
        assert_eq!(f.crosstalk, g.crosstalk);
        let off = f.t_ft_mocap.translation.vector.norm();
        assert!((off - 1.5e-3).abs() < 1e-12, "{off}");
        assert!((f.t_ft_mocap.rotation.angle() - 0.5f64.to_radians()).abs() < 1e-12);
        let mut s2 = 0.0;
        for r in 0..3 {
            for c in 0..3 {
                if r != c {
                    s2 += f.crosstalk[(r, c)].powi(2);
                }
            }
        }
        let rms = (s2 / 6.0).sqrt();
        assert!(rms > 0.002 && rms < 0.03, "force cross-talk rms {rms}");
        let other = RigFaults::of(&RigConfig { seed: 9, ..cfg });
        assert_ne!(other.crosstalk, f.crosstalk);
        let none = RigFaults::of(&RigConfig::none());
        assert_eq!(none.crosstalk, Matrix6::identity());
        assert_eq!(none.t_ft_mocap, Isometry3::identity());
    }

    #[test]
    fn the_pose_stream_lags_and_drops_out() {
        let dt = 1.0 / 360.0;
        let cfg = RigConfig {
            mocap_jitter_s: 0.0,
            occlusion_rate_hz: 0.0,
            ..RigConfig::default()
        };
        let mut s = PoseStream::new(&cfg, dt, 1);
        // a ramp in x at 1 m/s: the delivered pose is 6 ms behind
        let mut last = Isometry3::identity();
        for i in 0..100 {
            last = s.push(&Isometry3::translation(i as f64 * dt, 0.0, 0.0));
        }
        let lag = 99.0 * dt - last.translation.vector.x;
        assert!((lag - 0.006).abs() < 1e-9, "lag {lag}");
        // dropouts: the share of held samples is rate x mean length
        let cfg = RigConfig {
            occlusion_rate_hz: 1.0,
            occlusion_mean_s: 0.1,
            ..RigConfig::default()
        };
        let mut s = PoseStream::new(&cfg, dt, 2);
        let mut held = 0;
        let n = 360 * 600;
        for i in 0..n {
            s.push(&Isometry3::translation(i as f64, 0.0, 0.0));
            held += s.in_dropout() as usize;
        }
        let share = held as f64 / n as f64;
        let want = 0.1 / (1.0 + 0.1);
        assert!(
            (share / want - 1.0).abs() < 0.2,
            "dropout share {share} vs {want}"
        );
    }
}
