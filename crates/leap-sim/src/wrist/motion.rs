//! What moves the wrist in a recording, all seeded and deterministic.
//!
//! * Teleoperation ([`TeleopConfig`]): like the paper's SpaceMouse sessions,
//!   a commanded platform pose glides (smoothstep) between random targets
//!   inside a fraction of the range of motion (the smaller of the rigid one
//!   and the paper's measured table), holding at each; rigid
//!   IK turns it into servo commands and each servo follows at most at its
//!   speed limit (180 deg in 0.2 s for the paper's Feetech servos).
//! * Hand loads ([`HandLoadConfig`]): a person pushing, pulling and twisting
//!   the platform: episodes of a smooth (sin^2 envelope) wrench with random
//!   direction and size up to the stated maxima, separated by pauses. Without
//!   loads the base F/T sensor reads only the platform's weight, which carries
//!   no information for adaptation.
//! * Arm tilt: the arm holding the wrist turns it, so gravity (platform and
//!   payload weight) changes direction in the base frame.

// Fixed-size per-axis arrays (6 pose axes, 4 features) read clearest with
// index loops.
#![allow(clippy::needless_range_loop)]

use leap_mechanism::{apply_increment, Mechanism, RangeOfMotion};
use nalgebra::{Isometry3, UnitQuaternion, Vector3, Vector6};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Random-target teleoperation of the platform.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TeleopConfig {
    /// Targets lie within this fraction of the rigid half-stroke on each axis.
    pub range_fraction: f64,
    /// Duration of a glide between targets [s], drawn uniformly.
    pub move_s: (f64, f64),
    /// Hold at a target [s], drawn uniformly.
    pub hold_s: (f64, f64),
    /// Strokes the targets stay within as well as the rigid ones (x, y, z
    /// [m], roll, pitch, yaw [rad]): by default the paper's measured range
    /// of motion, which is what its operators could reach.
    pub stroke_limit: [f64; 6],
}

impl Default for TeleopConfig {
    fn default() -> Self {
        TeleopConfig {
            range_fraction: 0.7,
            move_s: (0.3, 1.5),
            hold_s: (0.2, 1.5),
            stroke_limit: RangeOfMotion::paper().as_array(),
        }
    }
}

/// Hand loads on the platform (applied at the platform origin).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HandLoadConfig {
    /// Largest sideways force per axis (x, y) [N].
    pub lateral_force_n: f64,
    /// Largest push down onto the platform [N].
    pub push_force_n: f64,
    /// Largest pull up [N].
    pub pull_force_n: f64,
    /// Largest torque about x and y [N m].
    pub tilt_torque_nm: f64,
    /// Largest torque about z [N m].
    pub twist_torque_nm: f64,
    /// Episode length [s], drawn uniformly.
    pub episode_s: (f64, f64),
    /// Pause between episodes [s], drawn uniformly.
    pub pause_s: (f64, f64),
}

impl Default for HandLoadConfig {
    fn default() -> Self {
        HandLoadConfig {
            lateral_force_n: 1.5,
            push_force_n: 3.0,
            pull_force_n: 3.0,
            tilt_torque_nm: 0.04,
            twist_torque_nm: 0.05,
            episode_s: (0.8, 3.0),
            pause_s: (0.2, 1.5),
        }
    }
}

impl HandLoadConfig {
    /// No hand on the platform.
    pub fn none() -> HandLoadConfig {
        HandLoadConfig {
            lateral_force_n: 0.0,
            push_force_n: 0.0,
            pull_force_n: 0.0,
            tilt_torque_nm: 0.0,
            twist_torque_nm: 0.0,
            ..HandLoadConfig::default()
        }
    }
}

fn uniform(rng: &mut ChaCha8Rng, (lo, hi): (f64, f64)) -> f64 {
    if hi > lo {
        rng.random_range(lo..hi)
    } else {
        lo
    }
}

fn smoothstep(u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    u * u * (3.0 - 2.0 * u)
}

/// A piecewise glide between waypoints of a vector quantity (targets, loads).
struct Glide<const N: usize> {
    /// (start time, duration of the glide, value at its end); held until the next.
    legs: Vec<(f64, f64, [f64; N])>,
    start: [f64; N],
}

impl<const N: usize> Glide<N> {
    fn at(&self, t: f64) -> [f64; N] {
        let mut from = self.start;
        for (t0, dur, to) in &self.legs {
            if t < *t0 {
                return from;
            }
            if t < t0 + dur {
                let s = smoothstep((t - t0) / dur);
                let mut out = [0.0; N];
                for k in 0..N {
                    out[k] = from[k] + s * (to[k] - from[k]);
                }
                return out;
            }
            from = *to;
        }
        from
    }
}

/// The commanded platform pose over a recording.
pub struct TeleopPath {
    rest: Isometry3<f64>,
    glide: Glide<6>,
}

impl TeleopPath {
    /// Targets drawn inside `range_fraction` of the rigid stroke (and of
    /// `stroke_limit`), each
    /// reachable by rigid IK (rejection sampling; after 50 misses the target
    /// shrinks towards rest).
    pub fn new(
        m: &Mechanism,
        rom: &RangeOfMotion,
        cfg: &TeleopConfig,
        seconds: f64,
        seed: u64,
    ) -> TeleopPath {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x007E_1E0B);
        let rest = m.rest_platform_pose();
        let rigid = rom.as_array();
        let half: [f64; 6] =
            std::array::from_fn(|k| 0.5 * rigid[k].min(cfg.stroke_limit[k]) * cfg.range_fraction);
        let mut legs = Vec::new();
        let mut t = uniform(&mut rng, cfg.hold_s);
        while t < seconds {
            let mut target = [0.0; 6];
            let mut shrink = 1.0;
            for attempt in 0..200 {
                if attempt > 0 && attempt % 50 == 0 {
                    shrink *= 0.5;
                }
                for k in 0..6 {
                    target[k] = if half[k] > 0.0 {
                        rng.random_range(-half[k]..half[k]) * shrink
                    } else {
                        0.0
                    };
                }
                if m.reachable_rigid(&apply_increment(&rest, &Vector6::from(target))) {
                    break;
                }
                target = [0.0; 6];
            }
            let dur = uniform(&mut rng, cfg.move_s);
            legs.push((t, dur, target));
            t += dur + uniform(&mut rng, cfg.hold_s);
        }
        TeleopPath {
            rest,
            glide: Glide {
                legs,
                start: [0.0; 6],
            },
        }
    }

    /// Commanded platform pose at time `t`.
    pub fn command_at(&self, t_s: f64) -> Isometry3<f64> {
        apply_increment(&self.rest, &Vector6::from(self.glide.at(t_s)))
    }

    /// Servo command for the pose at `t`: rigid IK; a path point between two
    /// reachable targets may itself be out of reach, and is then pulled
    /// towards rest until it is.
    pub fn servo_command_at(&self, m: &Mechanism, t_s: f64) -> Vec<f64> {
        let d = Vector6::from(self.glide.at(t_s));
        let mut scale = 1.0;
        for _ in 0..30 {
            if let Ok(s) = m.inverse_kinematics_rigid(&apply_increment(&self.rest, &(d * scale))) {
                return s;
            }
            scale *= 0.8;
        }
        vec![0.0; m.actuator_count()]
    }
}

/// Move each servo towards its command at most `max_step` per sample.
pub fn rate_limit(actual: &mut [f64], command: &[f64], max_step_rad: f64) {
    for (a, c) in actual.iter_mut().zip(command) {
        *a += (c - *a).clamp(-max_step_rad, max_step_rad);
    }
}

/// Hand load episodes over a recording.
pub struct HandLoads {
    episodes: Vec<(f64, f64, [f64; 6])>,
}

impl HandLoads {
    pub fn new(cfg: &HandLoadConfig, seconds: f64, seed: u64) -> HandLoads {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x4A2D_10AD);
        let mut episodes = Vec::new();
        let mut t = uniform(&mut rng, cfg.pause_s);
        let sym = |rng: &mut ChaCha8Rng, m: f64| {
            if m > 0.0 {
                rng.random_range(-m..m)
            } else {
                0.0
            }
        };
        while t < seconds {
            let dur = uniform(&mut rng, cfg.episode_s);
            let fz = if rng.random_bool(0.5) {
                -uniform(&mut rng, (0.0, cfg.push_force_n.max(0.0)))
            } else {
                uniform(&mut rng, (0.0, cfg.pull_force_n.max(0.0)))
            };
            let peak = [
                sym(&mut rng, cfg.lateral_force_n),
                sym(&mut rng, cfg.lateral_force_n),
                fz,
                sym(&mut rng, cfg.tilt_torque_nm),
                sym(&mut rng, cfg.tilt_torque_nm),
                sym(&mut rng, cfg.twist_torque_nm),
            ];
            episodes.push((t, dur, peak));
            t += dur + uniform(&mut rng, cfg.pause_s);
        }
        HandLoads { episodes }
    }

    /// External wrench on the platform at `t` (base frame, about the platform origin).
    pub fn at(&self, t_s: f64) -> [f64; 6] {
        for (t0, dur, peak) in &self.episodes {
            if t_s >= *t0 && t_s < t0 + dur {
                let e = (std::f64::consts::PI * (t_s - t0) / dur).sin().powi(2);
                return peak.map(|p| p * e);
            }
        }
        [0.0; 6]
    }
}

/// Gravity direction over a recording: the arm turns the wrist by up to
/// `max_tilt_rad` from upright, gliding between random tilts.
pub struct ArmTilt {
    glide: Glide<2>,
    g: f64,
}

impl ArmTilt {
    pub fn new(max_tilt_rad: f64, gravity_mps2: f64, seconds: f64, seed: u64) -> ArmTilt {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x00A7_3711);
        let mut legs = Vec::new();
        if max_tilt_rad > 0.0 {
            let mut t = uniform(&mut rng, (0.5, 2.0));
            while t < seconds {
                let tilt = max_tilt_rad * rng.random_range(0.0f64..1.0).sqrt();
                let az = rng.random_range(0.0..std::f64::consts::TAU);
                let dur = uniform(&mut rng, (1.0, 3.0));
                legs.push((t, dur, [tilt * az.cos(), tilt * az.sin()]));
                t += dur + uniform(&mut rng, (1.0, 4.0));
            }
        }
        ArmTilt {
            glide: Glide {
                legs,
                start: [0.0; 2],
            },
            g: gravity_mps2,
        }
    }

    /// Gravity in the base frame at `t`.
    pub fn gravity_at(&self, t_s: f64) -> Vector3<f64> {
        let [a, b] = self.glide.at(t_s);
        UnitQuaternion::from_scaled_axis(Vector3::new(a, b, 0.0)) * Vector3::new(0.0, 0.0, -self.g)
    }
}
