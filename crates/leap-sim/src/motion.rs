//! Hand-like motions of the HSA's top cap relative to its base.
//!
//! The paper's data were recorded "by hand using a handle affixed to the end of an
//! HSA", covering bending, twisting, compression, extension and buckling. A hand
//! does not trace sinusoids: it makes point-to-point movements, pauses, and
//! mixes behaviours. This module models that as a chain of via-points joined by
//! minimum-jerk movements (Flash and Hogan's model of human reaching: smooth,
//! bell-shaped speed, zero velocity and acceleration at the ends), with random
//! durations (0.5-4 s by default, so the content lies at roughly 0.1-2 Hz), speed
//! caps, random pauses, and a small slow wander so that a "still" hand is not
//! perfectly still.
//!
//! A via-point lives in [`HandCoords`], six numbers measured from the HSA's
//! twist-dependent rest pose (`HsaModel::rest_pose(twist)`): lateral offset of the
//! top, twist about the axis, axial change from the rest length at that twist
//! (positive = extension), and a tilt added to the tilt a bent column takes. Each
//! via-point is drawn for one behaviour ([`Behaviour`]) and accepted only if the
//! caller's feasibility test (the recorder uses `HsaModel::check_pose` with a
//! margin) passes at the via-point and along the movement to it; otherwise it is
//! pulled back toward the current (feasible) point. So every sample of a
//! trajectory stays within the model's physical range.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Relative frequency of each behaviour when the next via-point is drawn.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MotionWeights {
    pub bending: f64,
    pub twisting: f64,
    pub compression: f64,
    pub extension: f64,
    pub buckling: f64,
    /// All coordinates at once, as a hand does when it is not thinking about it.
    pub mixture: f64,
    /// Back to the rest pose.
    pub rest: f64,
}

impl Default for MotionWeights {
    fn default() -> Self {
        MotionWeights {
            bending: 0.22,
            twisting: 0.20,
            compression: 0.14,
            extension: 0.12,
            buckling: 0.08,
            mixture: 0.19,
            rest: 0.05,
        }
    }
}

/// One kind of hand movement (the paper's list plus mixtures and rest).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Behaviour {
    Bending,
    Twisting,
    Compression,
    Extension,
    Buckling,
    Mixture,
    Rest,
}

/// How the hand moves the top of the HSA. Lengths in m, angles in rad, times in s.
///
/// The defaults are sized for the paper's 68 mm HSA held by hand: a lateral
/// reach of 10 mm (about 15 % of the length, a clear bend that stays in the
/// elastic range), twist mostly within +-180 degrees with occasional excursions
/// toward the full turn a single HSA allows, 6 mm of extension and 10 mm of
/// compression (2-3.5 N at the measured 0.34 N/mm), and buckling as 14-20 mm of
/// compression (20-30 % of the length) with a 4-8 mm sideways offset. Amplitudes
/// beyond what the model accepts are pulled back by the feasibility test.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MotionConfig {
    pub weights: MotionWeights,
    /// Largest lateral offset of the top in bending.
    pub max_lateral_m: f64,
    /// Tilt of the top per lateral offset, relative to a constant-curvature bend
    /// (tilt = gain x 2 x offset / length). 1 = a column bent into an arc, a
    /// pure moment with no shear at the base (Fx, Fy near zero). A hand moving
    /// a handle sideways translates it and turns it less than the free arc;
    /// the default 0.5 puts lateral shear into every bend, so that Fx and Fy
    /// carry signal as on the real rig (the tilt jitter varies it further).
    pub bend_tilt_gain: f64,
    /// Standard deviation of the extra tilt a hand adds to the bend.
    pub tilt_jitter_rad: f64,
    /// Twist of ordinary twisting moves in the extending (handed) direction.
    /// Twist in [`HandCoords`] is handed: positive extends the HSA, whatever
    /// its handedness (the recorder applies the sign).
    pub typical_twist_rad: f64,
    /// Twist of the occasional large twist in the extending direction (the
    /// physical limit of a single HSA is one full turn).
    pub max_twist_rad: f64,
    /// Twist against the handed direction (the HSA contracts and soon locks;
    /// the model's lattice path covers a quarter turn that way).
    pub max_contracting_twist_rad: f64,
    /// Probability that a twisting move aims beyond the typical range.
    pub large_twist_probability: f64,
    pub max_extension_m: f64,
    pub max_compression_m: f64,
    /// Compression of a buckling move (drawn in 0.7-1 of this).
    pub buckling_compression_m: f64,
    /// Sideways offset of a buckling move (drawn in 0.5-1 of this).
    pub buckling_lateral_m: f64,
    /// Range of movement durations; longer moves are forced by the speed caps.
    pub move_duration_s: [f64; 2],
    pub max_lateral_speed_m_per_s: f64,
    pub max_axial_speed_m_per_s: f64,
    pub max_twist_speed_rad_per_s: f64,
    /// Probability of a pause after a movement, and its duration range.
    pub pause_probability: f64,
    pub pause_s: [f64; 2],
    /// Probability that a coordinate the behaviour does not drive keeps its
    /// value (otherwise it drifts to a small random value).
    pub hold_probability: f64,
    /// Amplitudes of the slow wander (0.1-0.5 Hz) laid over everything.
    pub wander_lateral_m: f64,
    pub wander_axial_m: f64,
    pub wander_twist_rad: f64,
    /// Rest before the first movement.
    pub lead_in_s: f64,
    /// Servo angle at the base: `None` for a single HSA on a fixed base (rows
    /// carry no servo column; the physics sees 0); `Some(a)` for a base turned
    /// to a fixed angle, as in the wrist.
    pub servo_rad: Option<f64>,
    /// Torsional stiffness of the hand's hold on the handle about the HSA's
    /// axis [N m/rad]: the top turns until the lattice's axial torque
    /// balances it, and the recorded pose carries the twist that results.
    /// `None`: a rigid holder (the twist is prescribed exactly).
    #[serde(default = "default_holder_torsion")]
    pub holder_torsion_nm_per_rad: Option<f64>,
}

/// The hand as a compliant holder (the estimate and its reasoning live with
/// the spring-constant measurement, `leap_hsa::characterize`).
pub const HOLDER_TORSION_NM_PER_RAD: f64 = leap_hsa::characterize::HAND_HOLDER_TORSION_NM_PER_RAD;

fn default_holder_torsion() -> Option<f64> {
    Some(HOLDER_TORSION_NM_PER_RAD)
}

impl Default for MotionConfig {
    fn default() -> Self {
        MotionConfig {
            weights: MotionWeights::default(),
            max_lateral_m: 0.010,
            bend_tilt_gain: 0.5,
            tilt_jitter_rad: 0.03,
            typical_twist_rad: PI,
            max_twist_rad: 2.0 * PI,
            max_contracting_twist_rad: 0.5 * PI,
            large_twist_probability: 0.1,
            max_extension_m: 0.006,
            max_compression_m: 0.010,
            buckling_compression_m: 0.020,
            buckling_lateral_m: 0.008,
            move_duration_s: [0.5, 4.0],
            max_lateral_speed_m_per_s: 0.05,
            max_axial_speed_m_per_s: 0.04,
            max_twist_speed_rad_per_s: 4.0,
            pause_probability: 0.3,
            pause_s: [0.2, 2.0],
            hold_probability: 0.5,
            wander_lateral_m: 0.0003,
            wander_axial_m: 0.0002,
            wander_twist_rad: 0.01,
            lead_in_s: 0.5,
            servo_rad: None,
            holder_torsion_nm_per_rad: default_holder_torsion(),
        }
    }
}

impl MotionConfig {
    /// Check the configuration; the message names the field and value.
    pub fn validate(&self) -> Result<(), String> {
        let w = &self.weights;
        let weights = [
            ("bending", w.bending),
            ("twisting", w.twisting),
            ("compression", w.compression),
            ("extension", w.extension),
            ("buckling", w.buckling),
            ("mixture", w.mixture),
            ("rest", w.rest),
        ];
        for (n, v) in weights {
            if !v.is_finite() || v < 0.0 {
                return Err(format!(
                    "motion weight {n} must be finite and >= 0, got {v}"
                ));
            }
        }
        if weights.iter().map(|(_, v)| v).sum::<f64>() <= 0.0 {
            return Err("motion weights are all zero".into());
        }
        let nonneg = [
            ("max_lateral_m", self.max_lateral_m),
            ("bend_tilt_gain", self.bend_tilt_gain),
            ("tilt_jitter_rad", self.tilt_jitter_rad),
            ("typical_twist_rad", self.typical_twist_rad),
            ("max_twist_rad", self.max_twist_rad),
            ("max_contracting_twist_rad", self.max_contracting_twist_rad),
            ("max_extension_m", self.max_extension_m),
            ("max_compression_m", self.max_compression_m),
            ("buckling_compression_m", self.buckling_compression_m),
            ("buckling_lateral_m", self.buckling_lateral_m),
            ("wander_lateral_m", self.wander_lateral_m),
            ("wander_axial_m", self.wander_axial_m),
            ("wander_twist_rad", self.wander_twist_rad),
            ("lead_in_s", self.lead_in_s),
        ];
        for (n, v) in nonneg {
            if !v.is_finite() || v < 0.0 {
                return Err(format!("motion {n} must be finite and >= 0, got {v}"));
            }
        }
        let positive = [
            ("max_lateral_speed_m_per_s", self.max_lateral_speed_m_per_s),
            ("max_axial_speed_m_per_s", self.max_axial_speed_m_per_s),
            ("max_twist_speed_rad_per_s", self.max_twist_speed_rad_per_s),
        ];
        for (n, v) in positive {
            if !v.is_finite() || v <= 0.0 {
                return Err(format!("motion {n} must be finite and > 0, got {v}"));
            }
        }
        for (n, v) in [
            ("large_twist_probability", self.large_twist_probability),
            ("pause_probability", self.pause_probability),
            ("hold_probability", self.hold_probability),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(format!("motion {n} must be in [0, 1], got {v}"));
            }
        }
        for (n, r) in [
            ("move_duration_s", self.move_duration_s),
            ("pause_s", self.pause_s),
        ] {
            if !(r[0].is_finite() && r[1].is_finite() && r[0] > 0.0 && r[1] >= r[0]) {
                return Err(format!(
                    "motion {n} must be a range 0 < min <= max, got [{}, {}]",
                    r[0], r[1]
                ));
            }
        }
        if let Some(s) = self.servo_rad {
            if !s.is_finite() {
                return Err(format!("motion servo_rad must be finite, got {s}"));
            }
        }
        if let Some(k) = self.holder_torsion_nm_per_rad {
            if !k.is_finite() || k <= 0.0 {
                return Err(format!(
                    "motion holder_torsion_nm_per_rad must be finite and > 0 (or absent for a rigid holder), got {k}"
                ));
            }
        }
        Ok(())
    }

    fn servo(&self) -> f64 {
        self.servo_rad.unwrap_or(0.0)
    }
}

/// Where the hand holds the top, measured from the HSA's rest pose at the
/// current twist.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct HandCoords {
    /// Offset of the top perpendicular to the axis, in the base frame.
    pub lateral_m: [f64; 2],
    /// Handed twist of the top about the axis: positive extends the HSA
    /// (`rest_pose` takes it times the handedness sign).
    pub twist_rad: f64,
    /// Change of length from the rest length at this twist; positive extends.
    pub axial_m: f64,
    /// Tilt beyond the bend's own tilt, as a rotation vector (x, y).
    pub tilt_rad: [f64; 2],
}

impl HandCoords {
    fn to_array(self) -> [f64; 6] {
        [
            self.lateral_m[0],
            self.lateral_m[1],
            self.twist_rad,
            self.axial_m,
            self.tilt_rad[0],
            self.tilt_rad[1],
        ]
    }
    fn from_array(a: [f64; 6]) -> HandCoords {
        HandCoords {
            lateral_m: [a[0], a[1]],
            twist_rad: a[2],
            axial_m: a[3],
            tilt_rad: [a[4], a[5]],
        }
    }
    /// Every coordinate multiplied by `f` (used for feasibility margins).
    pub fn scaled(self, f: f64) -> HandCoords {
        HandCoords::from_array(self.to_array().map(|v| v * f))
    }

    /// The top's pose for these coordinates, given the HSA's rest pose at this
    /// twist (`rest_pose(handedness_sign x twist_rad)`): translation by the lateral and axial offsets, and the rotation of a
    /// bent column (about the axis perpendicular to the offset, by
    /// `gain x 2 x offset / length`, the tip angle of a constant-curvature arc)
    /// followed by the extra tilt, applied on top of the rest rotation.
    pub fn pose(&self, rest: &Isometry3<f64>, bend_tilt_gain: f64) -> Isometry3<f64> {
        let [lx, ly] = self.lateral_m;
        let length = rest.translation.vector.z.abs().max(1e-3);
        let r = (lx * lx + ly * ly).sqrt();
        let bend = if r > 0.0 {
            let angle = bend_tilt_gain * 2.0 * r / length;
            UnitQuaternion::from_scaled_axis(Vector3::new(-ly, lx, 0.0) * (angle / r))
        } else {
            UnitQuaternion::identity()
        };
        let extra =
            UnitQuaternion::from_scaled_axis(Vector3::new(self.tilt_rad[0], self.tilt_rad[1], 0.0));
        let rotation = extra * bend * rest.rotation;
        let t = rest.translation.vector + Vector3::new(lx, ly, self.axial_m);
        Isometry3::from_parts(Translation3::from(t), rotation)
    }
}

/// One minimum-jerk movement (or a pause, when `from == to`).
#[derive(Clone, Debug)]
struct Move {
    t0: f64,
    t1: f64,
    from: [f64; 6],
    to: [f64; 6],
}

/// Minimum-jerk position profile on [0, 1].
fn min_jerk(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
}

fn lerp(a: &[f64; 6], b: &[f64; 6], s: f64) -> [f64; 6] {
    let mut o = [0.0; 6];
    for i in 0..6 {
        o[i] = a[i] + (b[i] - a[i]) * s;
    }
    o
}

/// A seeded hand trajectory, sampled in increasing time.
#[derive(Clone, Debug)]
pub struct HandTrajectory {
    moves: Vec<Move>,
    cursor: usize,
    /// Wander: per coordinate (lateral x, y, twist, axial), three (amplitude,
    /// angular frequency, phase) sinusoids.
    wander: [[(f64, f64, f64); 3]; 4],
    lead_in_s: f64,
    duration_s: f64,
}

/// Draw the behaviour of the next via-point.
fn draw_behaviour(w: &MotionWeights, rng: &mut ChaCha8Rng) -> Behaviour {
    let table = [
        (Behaviour::Bending, w.bending),
        (Behaviour::Twisting, w.twisting),
        (Behaviour::Compression, w.compression),
        (Behaviour::Extension, w.extension),
        (Behaviour::Buckling, w.buckling),
        (Behaviour::Mixture, w.mixture),
        (Behaviour::Rest, w.rest),
    ];
    let total: f64 = table.iter().map(|(_, v)| v).sum();
    let mut x = rng.random::<f64>() * total;
    for (b, v) in table {
        if x < v {
            return b;
        }
        x -= v;
    }
    Behaviour::Rest
}

fn uniform(rng: &mut ChaCha8Rng, a: f64, b: f64) -> f64 {
    a + (b - a) * rng.random::<f64>()
}

fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    rng.sample(rand_distr::StandardNormal)
}

/// A via-point for behaviour `b` from the current point `cur`.
fn draw_target(cfg: &MotionConfig, b: Behaviour, cur: &[f64; 6], rng: &mut ChaCha8Rng) -> [f64; 6] {
    // Coordinates a behaviour does not drive: held, or a small random value.
    let mut t = *cur;
    let small = [
        0.15 * cfg.max_lateral_m,
        0.15 * cfg.max_lateral_m,
        0.15 * cfg
            .typical_twist_rad
            .min(cfg.max_contracting_twist_rad.max(1e-9) * 2.0),
        0.10 * cfg.max_compression_m.min(cfg.max_extension_m.max(1e-9)),
        0.5 * cfg.tilt_jitter_rad,
        0.5 * cfg.tilt_jitter_rad,
    ];
    for i in 0..6 {
        if rng.random::<f64>() >= cfg.hold_probability {
            t[i] = uniform(rng, -small[i], small[i]);
        }
    }
    let dir = uniform(rng, 0.0, 2.0 * PI);
    let jitter = |rng: &mut ChaCha8Rng| cfg.tilt_jitter_rad * gaussian(rng);
    match b {
        Behaviour::Bending => {
            let r = uniform(rng, 0.2, 1.0) * cfg.max_lateral_m;
            t[0] = r * dir.cos();
            t[1] = r * dir.sin();
            t[4] = jitter(rng);
            t[5] = jitter(rng);
        }
        Behaviour::Twisting => {
            let range = if rng.random::<f64>() < cfg.large_twist_probability {
                cfg.max_twist_rad
            } else {
                cfg.typical_twist_rad
            };
            t[2] = if rng.random::<f64>() < 0.75 {
                uniform(rng, 0.2, 1.0) * range
            } else {
                -uniform(rng, 0.2, 1.0) * cfg.max_contracting_twist_rad
            };
        }
        Behaviour::Compression => {
            t[3] = -uniform(rng, 0.2, 1.0) * cfg.max_compression_m;
        }
        Behaviour::Extension => {
            t[3] = uniform(rng, 0.2, 1.0) * cfg.max_extension_m;
        }
        Behaviour::Buckling => {
            let r = uniform(rng, 0.5, 1.0) * cfg.buckling_lateral_m;
            t[0] = r * dir.cos();
            t[1] = r * dir.sin();
            t[3] = -uniform(rng, 0.7, 1.0) * cfg.buckling_compression_m;
            t[4] = jitter(rng);
            t[5] = jitter(rng);
        }
        Behaviour::Mixture => {
            let r = uniform(rng, 0.0, 0.8) * cfg.max_lateral_m;
            t[0] = r * dir.cos();
            t[1] = r * dir.sin();
            t[2] = uniform(
                rng,
                -0.8 * cfg.max_contracting_twist_rad,
                0.8 * cfg.typical_twist_rad,
            );
            t[3] = uniform(rng, -0.8 * cfg.max_compression_m, 0.8 * cfg.max_extension_m);
            t[4] = jitter(rng);
            t[5] = jitter(rng);
        }
        Behaviour::Rest => t = [0.0; 6],
    }
    t
}

impl HandTrajectory {
    /// Generate a trajectory covering `[0, seconds + tail_s]` (before 0 and after
    /// the end the hand is still). `feasible` must accept the zero (rest)
    /// coordinates; it is asked about candidate via-points and intermediate points
    /// of each movement, and rejected targets are pulled back toward the current
    /// point. Deterministic given `seed`.
    pub fn generate(
        cfg: &MotionConfig,
        seconds: f64,
        tail_s: f64,
        seed: u64,
        feasible: &mut dyn FnMut(&HandCoords) -> bool,
    ) -> HandTrajectory {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut wander = [[(0.0, 0.0, 0.0); 3]; 4];
        let amps = [
            cfg.wander_lateral_m,
            cfg.wander_lateral_m,
            cfg.wander_twist_rad,
            cfg.wander_axial_m,
        ];
        for (c, a) in amps.iter().enumerate() {
            for term in wander[c].iter_mut() {
                let f = uniform(&mut rng, 0.1, 0.5);
                // Three sinusoids of amplitude a/sqrt(3): RMS about a/sqrt(2).
                *term = (
                    a / 3f64.sqrt(),
                    2.0 * PI * f,
                    uniform(&mut rng, 0.0, 2.0 * PI),
                );
            }
        }
        let end = seconds + tail_s;
        let mut moves = Vec::new();
        let mut t = cfg.lead_in_s;
        let mut cur = [0.0; 6];
        moves.push(Move {
            t0: f64::NEG_INFINITY,
            t1: t,
            from: cur,
            to: cur,
        });
        let speed = [
            cfg.max_lateral_speed_m_per_s,
            cfg.max_lateral_speed_m_per_s,
            cfg.max_twist_speed_rad_per_s,
            cfg.max_axial_speed_m_per_s,
        ];
        while t < end {
            let b = draw_behaviour(&cfg.weights, &mut rng);
            let mut target = draw_target(cfg, b, &cur, &mut rng);
            let mut ok = false;
            for _ in 0..12 {
                let path_ok = [1.0, 0.25, 0.5, 0.75]
                    .iter()
                    .all(|&s| feasible(&HandCoords::from_array(lerp(&cur, &target, s))));
                if path_ok {
                    ok = true;
                    break;
                }
                target = lerp(&cur, &target, 0.6);
            }
            if !ok {
                target = cur;
            }
            let mut dur = uniform(&mut rng, cfg.move_duration_s[0], cfg.move_duration_s[1]);
            // Peak speed of a minimum-jerk move is 1.875 x distance / duration.
            let lateral = ((target[0] - cur[0]).powi(2) + (target[1] - cur[1]).powi(2)).sqrt();
            dur = dur
                .max(1.875 * lateral / speed[0])
                .max(1.875 * (target[2] - cur[2]).abs() / speed[2])
                .max(1.875 * (target[3] - cur[3]).abs() / speed[3]);
            moves.push(Move {
                t0: t,
                t1: t + dur,
                from: cur,
                to: target,
            });
            t += dur;
            cur = target;
            if rng.random::<f64>() < cfg.pause_probability {
                let p = uniform(&mut rng, cfg.pause_s[0], cfg.pause_s[1]);
                moves.push(Move {
                    t0: t,
                    t1: t + p,
                    from: cur,
                    to: cur,
                });
                t += p;
            }
        }
        HandTrajectory {
            moves,
            cursor: 0,
            wander,
            lead_in_s: cfg.lead_in_s,
            duration_s: end,
        }
    }

    /// The time the trajectory was generated to cover.
    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }

    /// The hand coordinates at time `t`; fastest when called with increasing `t`.
    pub fn coords_at(&mut self, t: f64) -> HandCoords {
        if self.cursor >= self.moves.len() || t < self.moves[self.cursor].t0 {
            self.cursor = 0;
        }
        while self.cursor + 1 < self.moves.len() && t >= self.moves[self.cursor].t1 {
            self.cursor += 1;
        }
        let m = &self.moves[self.cursor];
        let s = if t >= m.t1 {
            1.0
        } else if m.t0.is_finite() && m.t1 > m.t0 {
            min_jerk((t - m.t0) / (m.t1 - m.t0))
        } else {
            0.0
        };
        let mut q = lerp(&m.from, &m.to, s);
        // Wander fades in after the lead-in so the recording starts at rest.
        let fade = ((t - self.lead_in_s) / 0.5).clamp(0.0, 1.0);
        if fade > 0.0 {
            for (c, terms) in self.wander.iter().enumerate() {
                let w: f64 = terms
                    .iter()
                    .map(|(a, om, ph)| a * (om * t + ph).sin())
                    .sum();
                q[c] += fade * w;
            }
        }
        HandCoords::from_array(q)
    }
}

/// The servo angle the physics sees for this configuration.
pub(crate) fn physics_servo(cfg: &MotionConfig) -> f64 {
    cfg.servo()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rest(twist: f64) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 0.068 + 0.0023 * twist.abs()),
            UnitQuaternion::from_scaled_axis(Vector3::z() * twist),
        )
    }

    fn sample(traj: &mut HandTrajectory, seconds: f64, hz: f64) -> Vec<HandCoords> {
        (0..(seconds * hz) as usize)
            .map(|i| traj.coords_at(i as f64 / hz))
            .collect()
    }

    #[test]
    fn deterministic_given_seed_and_different_across_seeds() {
        let cfg = MotionConfig::default();
        let mut ok = |_: &HandCoords| true;
        let a = sample(
            &mut HandTrajectory::generate(&cfg, 60.0, 1.0, 7, &mut ok),
            60.0,
            50.0,
        );
        let b = sample(
            &mut HandTrajectory::generate(&cfg, 60.0, 1.0, 7, &mut ok),
            60.0,
            50.0,
        );
        let c = sample(
            &mut HandTrajectory::generate(&cfg, 60.0, 1.0, 8, &mut ok),
            60.0,
            50.0,
        );
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    #[test]
    fn feasibility_test_bounds_every_sample() {
        // A stand-in range: |lateral| <= 6 mm and axial >= -8 mm.
        let cfg = MotionConfig::default();
        let mut ok = |q: &HandCoords| {
            let s = q.scaled(1.05);
            s.lateral_m[0].hypot(s.lateral_m[1]) <= 0.006 && s.axial_m >= -0.008
        };
        let mut traj = HandTrajectory::generate(&cfg, 300.0, 1.0, 3, &mut ok);
        let qs = sample(&mut traj, 300.0, 360.0);
        let mut max_lat = 0.0f64;
        let mut min_ax = 0.0f64;
        for q in &qs {
            max_lat = max_lat.max(q.lateral_m[0].hypot(q.lateral_m[1]));
            min_ax = min_ax.min(q.axial_m);
        }
        // Wander (0.3 mm) may add to an accepted point, within the 5 % margin's reach.
        assert!(max_lat <= 0.006 + 0.0006, "lateral reached {max_lat}");
        assert!(min_ax >= -0.008 - 0.0004, "axial reached {min_ax}");
        // The test did not make the motion trivial: it still uses the range.
        assert!(max_lat > 0.004, "lateral only reached {max_lat}");
        assert!(min_ax < -0.005, "compression only reached {min_ax}");
    }

    #[test]
    fn motion_covers_all_behaviours_and_is_band_limited() {
        let cfg = MotionConfig::default();
        let mut ok = |_: &HandCoords| true;
        let hz = 100.0;
        let mut traj = HandTrajectory::generate(&cfg, 600.0, 1.0, 11, &mut ok);
        let qs = sample(&mut traj, 600.0, hz);
        let twist_max = qs.iter().map(|q| q.twist_rad.abs()).fold(0.0, f64::max);
        let ext_max = qs.iter().map(|q| q.axial_m).fold(0.0, f64::max);
        let comp_max = qs.iter().map(|q| -q.axial_m).fold(0.0, f64::max);
        let lat_max = qs
            .iter()
            .map(|q| q.lateral_m[0].hypot(q.lateral_m[1]))
            .fold(0.0, f64::max);
        assert!(twist_max > 0.6 * PI, "twist only {twist_max}");
        assert!(ext_max > 0.004, "extension only {ext_max}");
        assert!(
            comp_max > 0.013,
            "no buckling-depth compression: {comp_max}"
        );
        assert!(lat_max > 0.007, "lateral only {lat_max}");
        // Twist stays within the physical single-HSA limit of one full turn.
        assert!(twist_max <= 2.0 * PI + 0.05);
        // Hand-like speeds: axial speed capped near 4 cm/s, lateral near 5 cm/s.
        let (mut max_ax_speed, mut max_lat_speed) = (0.0f64, 0.0f64);
        for w in qs.windows(2) {
            max_ax_speed = max_ax_speed.max((w[1].axial_m - w[0].axial_m).abs() * hz);
            let (dx, dy) = (
                w[1].lateral_m[0] - w[0].lateral_m[0],
                w[1].lateral_m[1] - w[0].lateral_m[1],
            );
            max_lat_speed = max_lat_speed.max(dx.hypot(dy) * hz);
        }
        assert!(max_ax_speed < 0.045, "axial speed {max_ax_speed}");
        assert!(max_lat_speed < 0.055, "lateral speed {max_lat_speed}");
        // Pauses exist: a fair share of samples where the hand barely moves.
        let still = qs
            .windows(2)
            .filter(|w| (w[1].axial_m - w[0].axial_m).abs() * hz < 1e-3)
            .count();
        assert!(still > qs.len() / 10, "only {still} still samples");
    }

    #[test]
    fn pose_follows_rest_pose_and_bends_consistently() {
        let q = HandCoords {
            lateral_m: [0.005, 0.0],
            twist_rad: 1.0,
            axial_m: -0.002,
            tilt_rad: [0.0, 0.0],
        };
        let r = rest(1.0);
        let p = q.pose(&r, 1.0);
        assert!((p.translation.vector.z - (r.translation.vector.z - 0.002)).abs() < 1e-12);
        assert!((p.translation.vector.x - 0.005).abs() < 1e-12);
        // The top's axis leans toward the offset (+x) by 2 d / L.
        let axis = p.rotation * Vector3::z();
        let lean = axis.x.atan2(axis.z);
        let want = 2.0 * 0.005 / r.translation.vector.z;
        assert!((lean - want).abs() < 1e-9, "lean {lean} vs {want}");
        assert!(axis.y.abs() < 1e-12);
        assert!(MotionConfig::default().validate().is_ok());
        let bad = MotionConfig {
            pause_s: [2.0, 1.0],
            ..MotionConfig::default()
        };
        assert!(bad.validate().unwrap_err().contains("pause_s"));
    }
}
