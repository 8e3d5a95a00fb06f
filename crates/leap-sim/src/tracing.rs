//! The paper's tracing task: an arm carries the passive soft wrist so that a
//! stylus on its platform slides along a curved, 3-D-printed contour, steered
//! only by the wrist's *estimated* wrench (no vision, no predefined path).
//!
//! The pieces, in the order a control step uses them:
//!
//! * [`Contour`]: the surface, fixed in the world. A bank whose plan curve is a
//!   smooth wave and whose face leans back by an angle that varies along the
//!   path, so the contact normal turns both in the plane and out of it. The
//!   traced path is its intersection with the stylus height `z_ref`; straight
//!   run-outs beyond both ends keep the face defined there.
//! * [`ContactSpec`] / [`contact_force`]: penalty contact (a stiff spring on the
//!   penetration, smoothed over a few hundredths of a millimetre so the statics'
//!   Newton never meets a kink) with regularised Coulomb friction: the
//!   tangential force opposes the tip's sliding velocity, bounded by `mu N`,
//!   viscous below a small slip speed (a step's tip displacement is all the
//!   quasi-static world knows of velocity).
//! * The wrist: any [`PassiveWrist`] (the six-HSA statics of
//!   [`crate::wrist`], or a stand-in in tests) solved for the platform pose
//!   under the contact wrench, which depends on that pose. Its servos hold
//!   their angles; the wrist is a passive sensor.
//! * The estimator: a callback given what the wrist's own sensors report (the
//!   camera's platform pose, the servo readings) that returns the base wrench
//!   in the base (F/T) frame; LEAP in the demo, the true base wrench in tests.
//!   The callback keeps this crate independent of the method.
//! * [`ControllerSpec`]: the arm is an ideal Cartesian position controller of
//!   the wrist base (its own dynamics are fast against the 100 Hz loop and not
//!   modelled); a PID on the estimated normal force moves the base into or out
//!   of the surface, and the base slides along the tangent of the estimated
//!   force direction. The estimate is tared in free air before the start, as
//!   one zeroes any force sensor.
//!
//! # Metric
//! A sample is *in contact* when the true normal force is at least
//! [`TracingSpec::contact_threshold_n`]. The *contact fraction* is the length
//! of new contour (the tip's progress beyond its previous furthest point,
//! measured along the path) covered while in contact, divided by the path
//! length: contour never reached counts as not in contact. A trial *fails
//! before the end* when it stops before the tip reaches the end of the path:
//! the tip is farther than [`TracingSpec::lost_distance_m`] from the surface
//! (it has left the object), the true contact force exceeds
//! [`TracingSpec::max_force_n`] (the arm's safety stop), the statics find no
//! equilibrium (the wrist over-deflected), or the time runs out
//! ([`TracingSpec::time_limit_factor`] times the nominal duration).

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector2, Vector3};
use rand::RngExt;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use leap_mechanism::Mechanism;

use crate::wrist::sensors::{WristSensorConfig, WristSensors};
use crate::wrist::WristModel;
use crate::SimError;

/// The curved surface: plan curve, lean and length.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ContourSpec {
    /// Extent of the traced path along world x.
    pub span_x_m: f64,
    /// Amplitude of the plan wave (world y).
    pub amplitude_m: f64,
    /// Wavelength of the plan wave along x.
    pub wavelength_m: f64,
    /// Mean lean of the face from vertical (0 = a vertical wall).
    pub lean_mean_rad: f64,
    /// Amplitude of the lean's variation along the path.
    pub lean_amplitude_rad: f64,
    /// Height of the traced line (the stylus height in the world).
    pub z_ref_m: f64,
    /// Spacing of the polyline that represents the plan curve.
    pub resolution_m: f64,
}

impl Default for ContourSpec {
    /// About 29 cm of path: 1.6 waves of 15 mm amplitude (tightest radius of
    /// curvature ~38 mm) on a face leaning 5 to 25 degrees.
    fn default() -> Self {
        ContourSpec {
            span_x_m: 0.24,
            amplitude_m: 0.015,
            wavelength_m: 0.15,
            lean_mean_rad: 15f64.to_radians(),
            lean_amplitude_rad: 10f64.to_radians(),
            z_ref_m: 0.0,
            resolution_m: 2.5e-4,
        }
    }
}

/// Where a point is relative to the surface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfacePoint {
    /// Arc length of the closest point of the plan curve, from the path's start
    /// (negative or beyond the length on the run-outs).
    pub s_m: f64,
    /// Signed distance to the face, positive on the free side.
    pub signed_distance_m: f64,
    /// Outward unit normal of the face (world frame).
    pub normal_world: Vector3<f64>,
}

/// The surface, tabulated.
#[derive(Clone, Debug)]
pub struct Contour {
    spec: ContourSpec,
    /// Plan polyline (world xy), run-outs included.
    points: Vec<Vector2<f64>>,
    /// Arc length of each point from the path's start.
    s: Vec<f64>,
    length_m: f64,
    /// Index range of the wave (between the run-outs) in `points`.
    first: usize,
    last: usize,
}

impl Contour {
    pub fn new(spec: &ContourSpec) -> Result<Contour, SimError> {
        let bad = |field: &str, message: String| SimError::InvalidSpec {
            what: format!("contour {field}"),
            message,
        };
        for (field, v) in [
            ("span_x_m", spec.span_x_m),
            ("wavelength_m", spec.wavelength_m),
            ("resolution_m", spec.resolution_m),
        ] {
            if !v.is_finite() || v <= 0.0 {
                return Err(bad(field, format!("must be finite and > 0, got {v}")));
            }
        }
        for (field, v) in [
            ("amplitude_m", spec.amplitude_m),
            ("lean_mean_rad", spec.lean_mean_rad),
            ("lean_amplitude_rad", spec.lean_amplitude_rad),
            ("z_ref_m", spec.z_ref_m),
        ] {
            if !v.is_finite() {
                return Err(bad(field, format!("must be finite, got {v}")));
            }
        }
        let max_lean = spec.lean_mean_rad.abs() + spec.lean_amplitude_rad.abs();
        if max_lean >= 60f64.to_radians() {
            return Err(bad(
                "lean_mean_rad + lean_amplitude_rad",
                format!(
                    "the face must lean less than 60 degrees from vertical, got {max_lean} rad"
                ),
            ));
        }
        if spec.resolution_m > spec.wavelength_m / 50.0 {
            return Err(bad(
                "resolution_m",
                format!(
                    "must resolve the wave (at most wavelength / 50 = {} m), got {}",
                    spec.wavelength_m / 50.0,
                    spec.resolution_m
                ),
            ));
        }
        let k = 2.0 * std::f64::consts::PI / spec.wavelength_m;
        let y = |x: f64| spec.amplitude_m * (k * x).sin();
        let dy = |x: f64| spec.amplitude_m * k * (k * x).cos();
        let n = (spec.span_x_m / spec.resolution_m).ceil() as usize;
        let mut points = Vec::with_capacity(n + 400);
        // Straight run-out before the start, along the start's tangent.
        let run_out = 0.05;
        let t0 = Vector2::new(1.0, dy(0.0)).normalize();
        let n_out = (run_out / spec.resolution_m).ceil() as usize;
        for i in (1..=n_out).rev() {
            points.push(Vector2::new(0.0, y(0.0)) - t0 * (i as f64 * spec.resolution_m));
        }
        let first = points.len();
        for i in 0..=n {
            let x = spec.span_x_m * i as f64 / n as f64;
            points.push(Vector2::new(x, y(x)));
        }
        let last = points.len() - 1;
        let t1 = Vector2::new(1.0, dy(spec.span_x_m)).normalize();
        let end = points[last];
        for i in 1..=n_out {
            points.push(end + t1 * (i as f64 * spec.resolution_m));
        }
        let mut s = vec![0.0; points.len()];
        for i in 1..points.len() {
            s[i] = s[i - 1] + (points[i] - points[i - 1]).norm();
        }
        let s0 = s[first];
        for v in &mut s {
            *v -= s0;
        }
        let length_m = s[last];
        Ok(Contour {
            spec: spec.clone(),
            points,
            s,
            length_m,
            first,
            last,
        })
    }

    pub fn spec(&self) -> &ContourSpec {
        &self.spec
    }

    /// Length of the path to trace (run-outs excluded).
    pub fn length_m(&self) -> f64 {
        self.length_m
    }

    /// Lean of the face at arc length `s_m`.
    pub fn lean_rad(&self, s_m: f64) -> f64 {
        let u = (s_m / self.length_m).clamp(0.0, 1.0);
        self.spec.lean_mean_rad
            + self.spec.lean_amplitude_rad * (3.0 * std::f64::consts::PI * u).sin()
    }

    /// Plan point and in-plane free-side normal at arc length `s_m` (clamped
    /// to the tabulated curve).
    pub fn plan_at(&self, s_m: f64) -> (Vector2<f64>, Vector2<f64>) {
        let i = match self.s.binary_search_by(|v| v.total_cmp(&s_m)) {
            Ok(i) => i,
            Err(i) => i,
        }
        .clamp(1, self.points.len() - 1);
        let (a, b) = (self.points[i - 1], self.points[i]);
        let seg = b - a;
        let len = seg.norm();
        let u = ((s_m - self.s[i - 1]) / len).clamp(0.0, 1.0);
        let t = seg / len;
        (a + seg * u, Vector2::new(t.y, -t.x))
    }

    /// Points of the traced line (plan curve at `z_ref`, world xy) every
    /// `step_m`, for plots.
    pub fn path_xy(&self, step_m: f64) -> Vec<[f64; 2]> {
        let n = (self.length_m / step_m.max(1e-4)).ceil() as usize;
        (0..=n)
            .map(|i| {
                let (p, _) = self.plan_at(self.length_m * i as f64 / n as f64);
                [p.x, p.y]
            })
            .collect()
    }

    /// Closest point, signed distance and normal of the face for a world point.
    ///
    /// The face at height `z` is the plan curve moved by `(z - z_ref) tan(lean)`
    /// into the solid (a bank narrowing upwards), so the signed distance is
    /// `(d_plan + (z - z_ref) tan(lean)) cos(lean)` and the outward normal
    /// `cos(lean) n_plan + sin(lean) z`, exact for a locally straight face.
    pub fn project(&self, p_world: &Point3<f64>) -> SurfacePoint {
        let q = Vector2::new(p_world.x, p_world.y);
        let mut best = (f64::INFINITY, 1usize, 0.0f64);
        for i in 1..self.points.len() {
            let a = self.points[i - 1];
            let seg = self.points[i] - a;
            let u = ((q - a).dot(&seg) / seg.norm_squared()).clamp(0.0, 1.0);
            let d2 = (a + seg * u - q).norm_squared();
            if d2 < best.0 {
                best = (d2, i, u);
            }
        }
        let (_, i, u) = best;
        let a = self.points[i - 1];
        let seg = self.points[i] - a;
        let len = seg.norm();
        let (n_plan, s_m, d_plan) = if i > self.first && i <= self.last {
            // On the wave: refine on the analytic curve so that distance and
            // normal are smooth (a polyline's normal jumps at every vertex,
            // and the statics' Newton would see those jumps as force kinks).
            let sp = &self.spec;
            let k = 2.0 * std::f64::consts::PI / sp.wavelength_m;
            let mut x = a.x + seg.x * u;
            for _ in 0..4 {
                let (sn, cs) = (k * x).sin_cos();
                let (y, dy, ddy) = (
                    sp.amplitude_m * sn,
                    sp.amplitude_m * k * cs,
                    -sp.amplitude_m * k * k * sn,
                );
                let f = (x - q.x) + (y - q.y) * dy;
                let df = 1.0 + dy * dy + (y - q.y) * ddy;
                if df.abs() < 1e-12 {
                    break;
                }
                x -= f / df;
            }
            let x = x.clamp(0.0, sp.span_x_m);
            let (sn, cs) = (k * x).sin_cos();
            let c = Vector2::new(x, sp.amplitude_m * sn);
            let dy = sp.amplitude_m * k * cs;
            let n_plan = Vector2::new(dy, -1.0) / (1.0 + dy * dy).sqrt();
            // Arc length: the main points are uniform in x.
            let f = x / sp.span_x_m * (self.last - self.first) as f64;
            let j = (f.floor() as usize).min(self.last - self.first - 1);
            let w = f - j as f64;
            let s_m = self.s[self.first + j] * (1.0 - w) + self.s[self.first + j + 1] * w;
            (n_plan, s_m, (q - c).dot(&n_plan))
        } else {
            let t = seg / len;
            let n_plan = Vector2::new(t.y, -t.x);
            (
                n_plan,
                self.s[i - 1] + u * len,
                (q - (a + seg * u)).dot(&n_plan),
            )
        };
        let lean = self.lean_rad(s_m);
        let (sl, cl) = lean.sin_cos();
        let dz = p_world.z - self.spec.z_ref_m;
        SurfacePoint {
            s_m,
            signed_distance_m: (d_plan + dz * lean.tan()) * cl,
            normal_world: Vector3::new(n_plan.x * cl, n_plan.y * cl, sl),
        }
    }
}

/// Penalty contact with regularised Coulomb friction.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ContactSpec {
    /// Normal stiffness of the stylus tip on the printed surface: 2 N/mm, a
    /// rounded PLA tip on a PLA print with the stylus' own bending.
    pub normal_stiffness_n_per_m: f64,
    /// Width of the smooth onset of the normal force (softplus).
    pub smoothing_m: f64,
    /// Coulomb coefficient (0.3, PLA on PLA).
    pub friction_coefficient: f64,
    /// Below this sliding speed friction is viscous (regularisation).
    pub slip_speed_m_per_s: f64,
}

impl Default for ContactSpec {
    fn default() -> Self {
        ContactSpec {
            normal_stiffness_n_per_m: 2000.0,
            smoothing_m: 5.0e-5,
            friction_coefficient: 0.3,
            slip_speed_m_per_s: 2.0e-3,
        }
    }
}

impl ContactSpec {
    fn validate(&self) -> Result<(), SimError> {
        for (field, v, zero_ok) in [
            (
                "normal_stiffness_n_per_m",
                self.normal_stiffness_n_per_m,
                false,
            ),
            ("smoothing_m", self.smoothing_m, false),
            ("friction_coefficient", self.friction_coefficient, true),
            ("slip_speed_m_per_s", self.slip_speed_m_per_s, false),
        ] {
            if !v.is_finite() || v < 0.0 || (!zero_ok && v == 0.0) {
                return Err(SimError::InvalidSpec {
                    what: format!("contact {field}"),
                    message: format!(
                        "must be finite and {} 0, got {v}",
                        if zero_ok { ">=" } else { ">" }
                    ),
                });
            }
        }
        Ok(())
    }
}

/// The force of the surface on the stylus tip.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactForce {
    /// Total force on the tip, world frame.
    pub force_world_n: Vector3<f64>,
    /// Normal force magnitude (>= 0).
    pub normal_n: f64,
    /// Friction force, world frame (tangent to the face).
    pub friction_world_n: Vector3<f64>,
    /// Depth of the tip below the face (negative when outside).
    pub penetration_m: f64,
}

/// Contact force for a tip at `surface` sliding with `tip_velocity_world`.
///
/// The normal force is `k w softplus(penetration / w)`: `k * penetration`
/// once the tip is a few `w` deep, vanishing smoothly outside.
pub fn contact_force(
    spec: &ContactSpec,
    surface: &SurfacePoint,
    tip_velocity_world: &Vector3<f64>,
) -> ContactForce {
    let pen = -surface.signed_distance_m;
    let w = spec.smoothing_m;
    let x = pen / w;
    let softplus = if x > 30.0 {
        x
    } else if x < -30.0 {
        0.0
    } else {
        x.exp().ln_1p()
    };
    let normal_n = spec.normal_stiffness_n_per_m * w * softplus;
    let n = surface.normal_world;
    let v_t = tip_velocity_world - n * tip_velocity_world.dot(&n);
    let speed = (v_t.norm_squared() + spec.slip_speed_m_per_s.powi(2)).sqrt();
    let friction = -v_t * (spec.friction_coefficient * normal_n / speed);
    ContactForce {
        force_world_n: n * normal_n + friction,
        normal_n,
        friction_world_n: friction,
        penetration_m: pen,
    }
}

/// What a passive wrist must do for the task: settle under a pose-dependent
/// external wrench with its servos held.
pub trait PassiveWrist {
    /// The mechanism: actuator count, servo range, camera and tag frames.
    fn mechanism(&self) -> &Mechanism;
    /// Equilibrium for servo angles and an external wrench on the platform
    /// (`[fx fy fz tx ty tz]`, base frame, torque about the platform origin)
    /// that may depend on the platform pose `T_base_platform`.
    fn settle(
        &self,
        servo_rad: &[f64],
        external: &dyn Fn(&Isometry3<f64>) -> [f64; 6],
        warm_start: Option<&Isometry3<f64>>,
    ) -> Result<Settled, SimError>;
}

/// A settled wrist.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Settled {
    pub t_base_platform: Isometry3<f64>,
    /// Total wrench of the HSAs on the base (what the F/T sensor would read),
    /// base frame, torque about the base origin.
    pub base_wrench: [f64; 6],
}

/// How the wrist is held by the arm.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MountSpec {
    /// Stylus tip along the platform's +z axis from the platform origin.
    pub stylus_length_m: f64,
    /// Held servo angles (the wrist is passive); empty = every servo at the
    /// end of its range nearest zero (the HSAs at rest length).
    pub servo_rad: Vec<f64>,
}

impl Default for MountSpec {
    fn default() -> Self {
        MountSpec {
            stylus_length_m: 0.04,
            servo_rad: Vec::new(),
        }
    }
}

/// The arm's force-steered contour following (tuned on the undamaged wrist).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ControllerSpec {
    /// Normal force the PID holds.
    pub target_force_n: f64,
    /// Proportional gain: base speed into the surface per newton of error.
    pub kp_m_per_s_per_n: f64,
    pub ki_m_per_s2_per_n: f64,
    pub kd_m_per_n: f64,
    /// Sliding speed along the estimated tangent while in contact.
    pub speed_m_per_s: f64,
    /// Fraction of the sliding speed kept while searching for contact.
    pub search_speed_fraction: f64,
    /// Cap on the base speed along the normal.
    pub max_normal_speed_m_per_s: f64,
    /// Time constant of the low-pass on the force estimate.
    pub force_filter_s: f64,
    /// Estimated horizontal force above which its direction updates the normal.
    pub contact_detect_n: f64,
    /// Time constant of the normal direction's update.
    pub normal_filter_s: f64,
}

impl Default for ControllerSpec {
    fn default() -> Self {
        ControllerSpec {
            target_force_n: 1.0,
            kp_m_per_s_per_n: 0.01,
            ki_m_per_s2_per_n: 0.01,
            kd_m_per_n: 0.0,
            speed_m_per_s: 0.015,
            search_speed_fraction: 0.3,
            max_normal_speed_m_per_s: 0.02,
            force_filter_s: 0.03,
            contact_detect_n: 0.3,
            normal_filter_s: 0.05,
        }
    }
}

/// One trial's settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TracingSpec {
    pub contour: ContourSpec,
    pub contact: ContactSpec,
    pub mount: MountSpec,
    pub controller: ControllerSpec,
    /// The wrist's camera and servo feedback (its F/T part is not used: the
    /// task has no F/T sensor).
    pub sensors: WristSensorConfig,
    /// Control period (the camera's 100 Hz).
    pub dt_s: f64,
    /// Free-air samples averaged for the tare before the start.
    pub tare_samples: usize,
    /// Stand-off of the tip from the face at the start: fixed part.
    pub start_gap_m: f64,
    /// Seeded extra stand-off, uniform in [0, this].
    pub start_gap_jitter_m: f64,
    /// Seeded start heading error (uniform in +-this) of the approach direction.
    pub start_heading_jitter_rad: f64,
    /// True normal force that counts as contact.
    pub contact_threshold_n: f64,
    /// Tip this far from the face (free side) = the contour is lost.
    pub lost_distance_m: f64,
    /// True contact force above this stops the arm (safety stop).
    pub max_force_n: f64,
    /// Trial time limit as a multiple of path length / sliding speed.
    pub time_limit_factor: f64,
    /// Seed of sensor noise and start offset.
    pub seed: u64,
}

impl Default for TracingSpec {
    fn default() -> Self {
        TracingSpec {
            contour: ContourSpec::default(),
            contact: ContactSpec::default(),
            mount: MountSpec::default(),
            controller: ControllerSpec::default(),
            sensors: WristSensorConfig::default(),
            dt_s: 0.01,
            tare_samples: 20,
            start_gap_m: 2.0e-3,
            start_gap_jitter_m: 2.0e-3,
            start_heading_jitter_rad: 5f64.to_radians(),
            contact_threshold_n: 0.05,
            lost_distance_m: 0.025,
            max_force_n: 10.0,
            time_limit_factor: 2.5,
            seed: 0,
        }
    }
}

/// Why a trial stopped.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// The tip reached the end of the path.
    Completed,
    /// Tip farther than `lost_distance_m` from the surface.
    LostContour,
    /// True contact force above `max_force_n`.
    ExcessForce,
    /// No equilibrium of the wrist (over-deflected); the message says why.
    WristOverload(String),
    /// Time limit reached before the end.
    TimedOut,
}

impl Outcome {
    pub fn completed(&self) -> bool {
        matches!(self, Outcome::Completed)
    }
}

/// A trial, sample by sample (every control step), and its summary.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TracingTrial {
    pub t_s: Vec<f64>,
    /// Stylus tip, world frame.
    pub tip_world_m: Vec<[f64; 3]>,
    /// Progress along the path of the tip's closest point.
    pub progress_m: Vec<f64>,
    /// True normal force.
    pub normal_force_n: Vec<f64>,
    /// The controller's (filtered, tared) estimate of the force along its normal.
    pub estimated_normal_force_n: Vec<f64>,
    pub in_contact: Vec<bool>,
    pub outcome: Outcome,
    /// Path length covered in contact / path length.
    pub contact_fraction: f64,
    /// Furthest progress / path length.
    pub completed_fraction: f64,
    pub path_length_m: f64,
    /// Mean absolute error of the tared estimate of the contact force
    /// (world, 3-D) against the truth, over the trial.
    pub force_estimate_mae_n: f64,
    /// Newton iterations of the statics are not counted here; the number of
    /// control steps run.
    pub steps: usize,
}

/// What the wrist's instruments report at one control step.
#[derive(Clone, Copy, Debug)]
pub struct WristReadings<'a> {
    /// The camera's `T_base_platform` (with its noise).
    pub t_base_platform_sensed: &'a Isometry3<f64>,
    /// The servo driver's position feedback (quantised).
    pub servo_rad_sensed: &'a [f64],
    /// What an ideal F/T sensor under the base would read. Only the
    /// reference conditions (tests, "F/T sensor" runs) may use it: a wrist in
    /// the field has no such sensor, and LEAP's estimate must not look at it.
    pub base_wrench_true: &'a [f64; 6],
}

/// The estimator's signature: the wrist's readings in, base wrench (base
/// frame, torque about the base origin) out.
pub type WrenchEstimator<'a> = dyn FnMut(&WristReadings<'_>) -> Result<[f64; 6], String> + 'a;

/// The arm holds the base upside down (wrist pointing at the floor): base
/// frame turned by pi about world x.
pub fn base_rotation_world() -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
}

fn rotate2(v: Vector2<f64>, a: f64) -> Vector2<f64> {
    let (s, c) = a.sin_cos();
    Vector2::new(c * v.x - s * v.y, s * v.x + c * v.y)
}

impl TracingSpec {
    pub fn validate(&self) -> Result<(), SimError> {
        self.contact.validate()?;
        let c = &self.controller;
        let checks: [(&str, f64, bool); 16] = [
            ("dt_s", self.dt_s, false),
            ("start_gap_m", self.start_gap_m, true),
            ("start_gap_jitter_m", self.start_gap_jitter_m, true),
            (
                "start_heading_jitter_rad",
                self.start_heading_jitter_rad,
                true,
            ),
            ("contact_threshold_n", self.contact_threshold_n, false),
            ("lost_distance_m", self.lost_distance_m, false),
            ("max_force_n", self.max_force_n, false),
            ("time_limit_factor", self.time_limit_factor, false),
            ("mount.stylus_length_m", self.mount.stylus_length_m, true),
            ("controller.target_force_n", c.target_force_n, false),
            ("controller.kp_m_per_s_per_n", c.kp_m_per_s_per_n, true),
            ("controller.ki_m_per_s2_per_n", c.ki_m_per_s2_per_n, true),
            ("controller.kd_m_per_n", c.kd_m_per_n, true),
            ("controller.speed_m_per_s", c.speed_m_per_s, false),
            ("controller.force_filter_s", c.force_filter_s, true),
            ("controller.normal_filter_s", c.normal_filter_s, true),
        ];
        for (field, v, zero_ok) in checks {
            if !v.is_finite() || v < 0.0 || (!zero_ok && v == 0.0) {
                return Err(SimError::InvalidSpec {
                    what: format!("tracing {field}"),
                    message: format!(
                        "must be finite and {} 0, got {v}",
                        if zero_ok { ">=" } else { ">" }
                    ),
                });
            }
        }
        for (field, v) in [
            ("controller.search_speed_fraction", c.search_speed_fraction),
            (
                "controller.max_normal_speed_m_per_s",
                c.max_normal_speed_m_per_s,
            ),
            ("controller.contact_detect_n", c.contact_detect_n),
        ] {
            if !v.is_finite() || v < 0.0 {
                return Err(SimError::InvalidSpec {
                    what: format!("tracing {field}"),
                    message: format!("must be finite and >= 0, got {v}"),
                });
            }
        }
        self.sensors
            .validate()
            .map_err(|message| SimError::InvalidSpec {
                what: "tracing sensors".into(),
                message,
            })?;
        if self.tare_samples == 0 {
            return Err(SimError::InvalidSpec {
                what: "tracing tare_samples".into(),
                message: "must be at least 1".into(),
            });
        }
        Ok(())
    }
}

/// The external wrench on the platform for a platform pose, given the base's
/// world pose and the tip's previous world position (for its velocity).
fn platform_wrench(
    contour: &Contour,
    contact: &ContactSpec,
    t_world_base: &Isometry3<f64>,
    stylus_m: f64,
    tip_prev_world: &Point3<f64>,
    dt_s: f64,
    t_base_platform: &Isometry3<f64>,
) -> ([f64; 6], ContactForce, Point3<f64>, SurfacePoint) {
    let tip_base = t_base_platform * Point3::new(0.0, 0.0, stylus_m);
    let tip_world = t_world_base * tip_base;
    let surface = contour.project(&tip_world);
    let v = (tip_world - tip_prev_world) / dt_s;
    let cf = contact_force(contact, &surface, &v);
    let f_base = t_world_base.rotation.inverse() * cf.force_world_n;
    let r = tip_base - Point3::from(t_base_platform.translation.vector);
    let tq = r.cross(&f_base);
    (
        [f_base.x, f_base.y, f_base.z, tq.x, tq.y, tq.z],
        cf,
        tip_world,
        surface,
    )
}

/// Runs one trial of the tracing task.
///
/// The wrist is settled in free air, the base placed so that the tip sits the
/// seeded stand-off in front of the path's start, the estimate tared over
/// `tare_samples` camera frames, and then the loop runs until the tip reaches
/// the end of the path or a failure (see the module docs) stops it.
pub fn run_trial(
    wrist: &dyn PassiveWrist,
    spec: &TracingSpec,
    estimator: &mut WrenchEstimator<'_>,
) -> Result<TracingTrial, SimError> {
    spec.validate()?;
    let contour = Contour::new(&spec.contour)?;
    let mech = wrist.mechanism().clone();
    let a = mech.actuator_count();
    let servo: Vec<f64> = if spec.mount.servo_rad.is_empty() {
        let (lo, hi) = mech.servo_range_rad();
        vec![0.0f64.clamp(lo, hi); a]
    } else if spec.mount.servo_rad.len() == a {
        spec.mount.servo_rad.clone()
    } else {
        return Err(SimError::Mismatch {
            what: "tracing mount.servo_rad".into(),
            message: format!(
                "{} servo angles for a wrist of {a} actuators",
                spec.mount.servo_rad.len()
            ),
        });
    };
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    let gap = spec.start_gap_m + spec.start_gap_jitter_m * rng.random::<f64>();
    let heading = spec.start_heading_jitter_rad * (2.0 * rng.random::<f64>() - 1.0);
    let mut sensors = WristSensors::new(&spec.sensors, spec.dt_s, spec.seed ^ 0x7ac1_9e57);
    let stylus = spec.mount.stylus_length_m;
    let r_wb = base_rotation_world();
    let ctl = &spec.controller;
    let dt = spec.dt_s;

    // Free-air equilibrium and the start placement.
    let free = wrist.settle(&servo, &|_: &Isometry3<f64>| [0.0; 6], None)?;
    let tip_free_base = free.t_base_platform * Point3::new(0.0, 0.0, stylus);
    let (p0, n0) = contour.plan_at(0.0);
    let lean0 = contour.lean_rad(0.0);
    // At z_ref the face is at the plan curve; stand off along the plan normal
    // by gap / cos(lean) so the signed distance is `gap`.
    let tip_start = Point3::new(
        p0.x + n0.x * gap / lean0.cos(),
        p0.y + n0.y * gap / lean0.cos(),
        spec.contour.z_ref_m,
    );
    let mut base_pos = tip_start.coords - r_wb * tip_free_base.coords;
    let mut t_world_base = Isometry3::from_parts(Translation3::from(base_pos), r_wb);

    // Tare: the mean free-air estimate becomes the zero.
    let mut bias = [0.0; 6];
    for _ in 0..spec.tare_samples {
        let sensed = sensors.measure_platform(&mech, &free.t_base_platform);
        let servo_read = sensors.measure_servos(&servo);
        let w = estimator(&WristReadings {
            t_base_platform_sensed: &sensed,
            servo_rad_sensed: &servo_read,
            base_wrench_true: &free.base_wrench,
        })
        .map_err(|m| SimError::InvalidSpec {
            what: "tracing wrench estimate (tare)".into(),
            message: m,
        })?;
        for (b, v) in bias.iter_mut().zip(w) {
            *b += v / spec.tare_samples as f64;
        }
    }

    // Controller state: the approach direction is the operator's one input.
    let mut n_hat = rotate2(n0, heading);
    let mut f_filt = Vector3::zeros();
    let mut integral = 0.0f64;
    let mut prev_err: Option<f64> = None;
    let force_alpha = if ctl.force_filter_s > 0.0 {
        dt / (ctl.force_filter_s + dt)
    } else {
        1.0
    };
    let normal_alpha = if ctl.normal_filter_s > 0.0 {
        dt / (ctl.normal_filter_s + dt)
    } else {
        1.0
    };

    let length = contour.length_m();
    let max_steps = (spec.time_limit_factor * length / ctl.speed_m_per_s / dt).ceil() as usize;
    let mut trial = TracingTrial {
        t_s: Vec::new(),
        tip_world_m: Vec::new(),
        progress_m: Vec::new(),
        normal_force_n: Vec::new(),
        estimated_normal_force_n: Vec::new(),
        in_contact: Vec::new(),
        outcome: Outcome::TimedOut,
        contact_fraction: 0.0,
        completed_fraction: 0.0,
        path_length_m: length,
        force_estimate_mae_n: 0.0,
        steps: 0,
    };
    let mut tip_prev = tip_start;
    let mut warm = free.t_base_platform;
    let mut s_max = contour.project(&tip_start).s_m.max(0.0);
    let mut contact_len = 0.0;
    let mut err_sum = 0.0;
    for step in 0..max_steps {
        // 1. The wrist settles under the contact at the commanded base pose.
        let external = |t_bp: &Isometry3<f64>| {
            platform_wrench(
                &contour,
                &spec.contact,
                &t_world_base,
                stylus,
                &tip_prev,
                dt,
                t_bp,
            )
            .0
        };
        let settled = match wrist.settle(&servo, &external, Some(&warm)) {
            Ok(s) => s,
            Err(e) => {
                trial.outcome = Outcome::WristOverload(e.to_string());
                break;
            }
        };
        warm = settled.t_base_platform;
        let (_, cf, tip, surface) = platform_wrench(
            &contour,
            &spec.contact,
            &t_world_base,
            stylus,
            &tip_prev,
            dt,
            &settled.t_base_platform,
        );
        tip_prev = tip;

        // 2. Truth and the metric.
        let in_contact = cf.normal_n >= spec.contact_threshold_n;
        if surface.s_m > s_max {
            let ds = surface.s_m.min(length) - s_max;
            if in_contact && ds > 0.0 {
                contact_len += ds;
            }
            s_max = surface.s_m.max(s_max);
        }

        // 3. What the wrist's own sensors tell the controller.
        let sensed = sensors.measure_platform(&mech, &settled.t_base_platform);
        let servo_read = sensors.measure_servos(&servo);
        let w = estimator(&WristReadings {
            t_base_platform_sensed: &sensed,
            servo_rad_sensed: &servo_read,
            base_wrench_true: &settled.base_wrench,
        })
        .map_err(|m| SimError::InvalidSpec {
            what: format!("tracing wrench estimate at t = {:.2} s", step as f64 * dt),
            message: m,
        })?;
        if w.iter().any(|v| !v.is_finite()) {
            return Err(SimError::NonFinite {
                what: "tracing wrench estimate".into(),
                t_s: step as f64 * dt,
                wrench: w,
            });
        }
        // The HSAs pass the platform's load to the base: the tared base force
        // is the contact force (base frame).
        let f_base = Vector3::new(w[0] - bias[0], w[1] - bias[1], w[2] - bias[2]);
        let f_world = r_wb * f_base;
        err_sum += (f_world - cf.force_world_n).norm();
        f_filt += (f_world - f_filt) * force_alpha;

        // 4. Steering: normal from the force direction, PID on its magnitude.
        let f_h = Vector2::new(f_filt.x, f_filt.y);
        if f_h.norm() > ctl.contact_detect_n {
            let n_meas = f_h / f_h.norm();
            let n_new = n_hat + (n_meas - n_hat) * normal_alpha;
            if n_new.norm() > 1e-9 {
                n_hat = n_new.normalize();
            }
        }
        let f_n = f_h.dot(&n_hat).max(0.0);
        let err = ctl.target_force_n - f_n;
        integral += err * dt;
        // Anti-windup: the integral alone never asks for more than the cap.
        if ctl.ki_m_per_s2_per_n > 0.0 {
            let cap = ctl.max_normal_speed_m_per_s / ctl.ki_m_per_s2_per_n;
            integral = integral.clamp(-cap, cap);
        }
        let d_err = prev_err.map(|p| (err - p) / dt).unwrap_or(0.0);
        prev_err = Some(err);
        let v_in = (ctl.kp_m_per_s_per_n * err
            + ctl.ki_m_per_s2_per_n * integral
            + ctl.kd_m_per_n * d_err)
            .clamp(-ctl.max_normal_speed_m_per_s, ctl.max_normal_speed_m_per_s);
        // Tangent: the normal turned a quarter turn, so a wall on the left of
        // the travel direction is followed forwards.
        let t_hat = Vector2::new(-n_hat.y, n_hat.x);
        let speed = if f_n > ctl.contact_detect_n {
            ctl.speed_m_per_s
        } else {
            ctl.speed_m_per_s * ctl.search_speed_fraction
        };
        let v = t_hat * speed - n_hat * v_in;

        trial.t_s.push(step as f64 * dt);
        trial.tip_world_m.push([tip.x, tip.y, tip.z]);
        trial.progress_m.push(surface.s_m);
        trial.normal_force_n.push(cf.normal_n);
        trial.estimated_normal_force_n.push(f_n);
        trial.in_contact.push(in_contact);
        trial.steps = step + 1;

        // 5. End or failure.
        if surface.s_m >= length {
            trial.outcome = Outcome::Completed;
            break;
        }
        if cf.normal_n > spec.max_force_n {
            trial.outcome = Outcome::ExcessForce;
            break;
        }
        if surface.signed_distance_m > spec.lost_distance_m {
            trial.outcome = Outcome::LostContour;
            break;
        }

        // 6. The arm moves the base.
        base_pos += Vector3::new(v.x, v.y, 0.0) * dt;
        t_world_base = Isometry3::from_parts(Translation3::from(base_pos), r_wb);
    }
    trial.contact_fraction = (contact_len / length).clamp(0.0, 1.0);
    trial.completed_fraction = (s_max / length).clamp(0.0, 1.0);
    trial.force_estimate_mae_n = if trial.steps > 0 {
        err_sum / trial.steps as f64
    } else {
        0.0
    };
    Ok(trial)
}

/// The six-HSA wrist: its statics with the gravity of its spec (set it for
/// the mount: pointing down, gravity is +z in the base frame).
impl PassiveWrist for WristModel {
    fn mechanism(&self) -> &Mechanism {
        WristModel::mechanism(self)
    }

    fn settle(
        &self,
        servo_rad: &[f64],
        external: &dyn Fn(&Isometry3<f64>) -> [f64; 6],
        warm_start: Option<&Isometry3<f64>>,
    ) -> Result<Settled, SimError> {
        let e = self.equilibrium(servo_rad, external, warm_start)?;
        Ok(Settled {
            t_base_platform: e.t_base_platform,
            base_wrench: e.base_wrench,
        })
    }
}

/// A linear 6-D spring between base and platform: a stand-in wrist whose
/// equilibrium is known in closed form for constant loads, for tests of the
/// task's physics and controller apart from the HSA statics.
#[derive(Clone, Debug)]
pub struct SpringWrist {
    /// Only its camera frames and servo range are used.
    pub mechanism: Mechanism,
    /// Unloaded `T_base_platform`.
    pub rest: Isometry3<f64>,
    /// Stiffness of the platform's deviation from rest, `[x y z rx ry rz]`
    /// (N/m, N m/rad), base frame, about the platform origin.
    pub stiffness: [f64; 6],
}

impl SpringWrist {
    /// Roughly the soft wrist's compliance: soft sideways, stiff along its axis.
    pub fn wrist_like() -> SpringWrist {
        let mechanism = Mechanism::paper_wrist();
        SpringWrist {
            rest: mechanism.rest_platform_pose(),
            mechanism,
            stiffness: [300.0, 300.0, 2000.0, 2.0, 2.0, 1.0],
        }
    }

    fn pose(&self, x: &nalgebra::Vector6<f64>) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::from(self.rest.translation.vector + Vector3::new(x[0], x[1], x[2])),
            UnitQuaternion::from_scaled_axis(Vector3::new(x[3], x[4], x[5])) * self.rest.rotation,
        )
    }
}

impl PassiveWrist for SpringWrist {
    fn mechanism(&self) -> &Mechanism {
        &self.mechanism
    }

    fn settle(
        &self,
        _servo_rad: &[f64],
        external: &dyn Fn(&Isometry3<f64>) -> [f64; 6],
        warm_start: Option<&Isometry3<f64>>,
    ) -> Result<Settled, SimError> {
        use nalgebra::{Matrix6, Vector6};
        let residual = |x: &Vector6<f64>| {
            let e = external(&self.pose(x));
            Vector6::from_iterator((0..6).map(|i| e[i] - self.stiffness[i] * x[i]))
        };
        let mut x = match warm_start {
            Some(w) => {
                let dp = w.translation.vector - self.rest.translation.vector;
                let dr = (w.rotation * self.rest.rotation.inverse()).scaled_axis();
                Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
            }
            None => Vector6::zeros(),
        };
        let mut r = residual(&x);
        for _ in 0..60 {
            if r.norm() < 1e-10 {
                break;
            }
            let mut j = Matrix6::zeros();
            for c in 0..6 {
                let h = if c < 3 { 1e-7 } else { 1e-6 };
                let mut xp = x;
                xp[c] += h;
                j.set_column(c, &((residual(&xp) - r) / h));
            }
            let Some(dx) = j.lu().solve(&(-r)) else {
                return Err(SimError::InvalidSpec {
                    what: "spring wrist statics".into(),
                    message: "singular Jacobian".into(),
                });
            };
            let mut step = 1.0;
            loop {
                let xn = x + dx * step;
                let rn = residual(&xn);
                if rn.norm() < r.norm() || step < 1e-4 {
                    x = xn;
                    r = rn;
                    break;
                }
                step *= 0.5;
            }
        }
        if r.norm() > 1e-6 {
            return Err(SimError::InvalidSpec {
                what: "spring wrist statics".into(),
                message: format!("no equilibrium (residual {:.3e})", r.norm()),
            });
        }
        let t = self.pose(&x);
        let e = external(&t);
        let f = Vector3::new(e[0], e[1], e[2]);
        let tq = Vector3::new(e[3], e[4], e[5]) + t.translation.vector.cross(&f);
        Ok(Settled {
            t_base_platform: t,
            base_wrench: [f.x, f.y, f.z, tq.x, tq.y, tq.z],
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flat_wall() -> ContourSpec {
        ContourSpec {
            amplitude_m: 0.0,
            lean_mean_rad: 0.0,
            lean_amplitude_rad: 0.0,
            span_x_m: 0.08,
            ..ContourSpec::default()
        }
    }

    fn truth(r: &WristReadings<'_>) -> Result<[f64; 6], String> {
        Ok(*r.base_wrench_true)
    }

    #[test]
    fn contour_distance_and_normal_match_the_geometry() {
        let c = Contour::new(&ContourSpec::default()).unwrap();
        assert!(
            c.length_m() > 0.25 && c.length_m() < 0.35,
            "{}",
            c.length_m()
        );
        // A point 3 mm off the plan curve at z_ref, along the plan normal.
        let (p, n) = c.plan_at(0.1);
        let q = Point3::new(p.x + n.x * 0.003, p.y + n.y * 0.003, 0.0);
        let sp = c.project(&q);
        let lean = c.lean_rad(0.1);
        assert!((sp.s_m - 0.1).abs() < 1e-3, "{}", sp.s_m);
        assert!((sp.signed_distance_m - 0.003 * lean.cos()).abs() < 2e-5);
        assert!((sp.normal_world.z - lean.sin()).abs() < 1e-3);
        assert!((sp.normal_world.norm() - 1.0).abs() < 1e-12);
        // Higher up the bank recedes: the same plan point is farther out.
        let up = c.project(&Point3::new(q.x, q.y, 0.01));
        assert!(up.signed_distance_m > sp.signed_distance_m + 0.009 * lean.sin());
        // Inside the solid the distance is negative.
        let inside = c.project(&Point3::new(p.x - n.x * 0.002, p.y - n.y * 0.002, 0.0));
        assert!(inside.signed_distance_m < -0.0015);
    }

    #[test]
    fn bad_contour_and_contact_settings_name_the_field() {
        let e = Contour::new(&ContourSpec {
            wavelength_m: 0.0,
            ..ContourSpec::default()
        })
        .unwrap_err()
        .to_string();
        assert!(e.contains("wavelength_m"), "{e}");
        let spec = TracingSpec {
            contact: ContactSpec {
                friction_coefficient: f64::NAN,
                ..ContactSpec::default()
            },
            ..TracingSpec::default()
        };
        let e = spec.validate().unwrap_err().to_string();
        assert!(e.contains("friction_coefficient"), "{e}");
    }

    #[test]
    fn stylus_pressed_with_a_known_force_penetrates_force_over_stiffness() {
        let contact = ContactSpec::default();
        let k = contact.normal_stiffness_n_per_m;
        let c = Contour::new(&flat_wall()).unwrap();
        // The wall's face is the line y = 0, free side y < 0, normal -y.
        // A spring wrist pushed into it: known force from the wrist's spring.
        let wrist = SpringWrist::wrist_like();
        let r_wb = base_rotation_world();
        let stylus = 0.04;
        let free_tip = wrist.rest * Point3::new(0.0, 0.0, stylus);
        for push in [0.002, 0.005, 0.01] {
            // Base placed so that the unloaded tip would sit `push` inside.
            let base = Point3::new(0.04, push, 0.0).coords - r_wb * free_tip.coords;
            let t_wb = Isometry3::from_parts(Translation3::from(base), r_wb);
            let tip0 = t_wb * free_tip;
            let ext = |t: &Isometry3<f64>| {
                // At rest (no sliding), friction is zero: prev = current tip.
                let tip = t_wb * (t * Point3::new(0.0, 0.0, stylus));
                let sp = c.project(&tip);
                let cf = contact_force(&contact, &sp, &Vector3::zeros());
                let f = t_wb.rotation.inverse() * cf.force_world_n;
                let r = tip - t_wb * Point3::from(t.translation.vector);
                let tq = (t_wb.rotation.inverse() * r).cross(&f);
                [f.x, f.y, f.z, tq.x, tq.y, tq.z]
            };
            let s = wrist.settle(&[0.0; 6], &ext, None).unwrap();
            let tip = t_wb * (s.t_base_platform * Point3::new(0.0, 0.0, stylus));
            let sp = c.project(&tip);
            let cf = contact_force(&contact, &sp, &Vector3::zeros());
            // The F/T reading equals the contact force (base frame).
            let f_world = r_wb * Vector3::new(s.base_wrench[0], s.base_wrench[1], s.base_wrench[2]);
            assert!((f_world - cf.force_world_n).norm() < 1e-6);
            let n = f_world.norm();
            assert!(n > 0.2, "push {push}: force {n}");
            // Independently of the contact law's own form: the wall and the
            // wrist are two springs in series along the wall's normal, so the
            // force is the push over the sum of their compliances. The wrist's
            // compliance at the tip, from its diagonal stiffness about the
            // platform origin (small rotations): a tip force f is the wrench
            // (f, r x f), which moves the tip by C_t f + (C_r (r x f)) x r.
            let r_tip = wrist.rest.rotation * Vector3::new(0.0, 0.0, stylus);
            let nrm = r_wb.inverse() * Vector3::new(0.0, -1.0, 0.0);
            let kk = wrist.stiffness;
            let rot = r_tip.cross(&nrm);
            let rot = Vector3::new(rot.x / kk[3], rot.y / kk[4], rot.z / kk[5]);
            let d = Vector3::new(nrm.x / kk[0], nrm.y / kk[1], nrm.z / kk[2]) + rot.cross(&r_tip);
            let k_tip = 1.0 / d.dot(&nrm);
            let want = push / (1.0 / k + 1.0 / k_tip);
            assert!(
                (n / want - 1.0).abs() < 0.05,
                "push {push}: force {n} N, series springs {want} N (k_tip {k_tip})"
            );
            let pen = -sp.signed_distance_m;
            assert!(pen > 0.0 && pen < push, "push {push}: penetration {pen}");
            assert!(tip0.y > tip.y, "the wrist gives way");
        }
    }

    #[test]
    fn friction_opposes_sliding_and_is_bounded_by_mu_n() {
        let contact = ContactSpec::default();
        let mu = contact.friction_coefficient;
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..500 {
            let n = Vector3::new(
                rng.random::<f64>() - 0.5,
                rng.random::<f64>() - 0.5,
                rng.random::<f64>() - 0.5,
            )
            .normalize();
            let sp = SurfacePoint {
                s_m: 0.0,
                signed_distance_m: -1e-3 * rng.random::<f64>(),
                normal_world: n,
            };
            let v = Vector3::new(
                rng.random::<f64>() - 0.5,
                rng.random::<f64>() - 0.5,
                rng.random::<f64>() - 0.5,
            ) * 0.1;
            let cf = contact_force(&contact, &sp, &v);
            let v_t = v - n * v.dot(&n);
            let ft = cf.friction_world_n;
            assert!(ft.dot(&n).abs() < 1e-12, "friction is tangent");
            assert!(ft.norm() <= mu * cf.normal_n * (1.0 + 1e-12));
            if v_t.norm() > 1e-6 {
                assert!(ft.dot(&v_t) < 0.0, "friction opposes sliding");
                // Fast sliding: full Coulomb.
                if v_t.norm() > 50.0 * contact.slip_speed_m_per_s {
                    assert!(ft.norm() > 0.999 * mu * cf.normal_n);
                }
            }
        }
        // Outside the surface: no force.
        let far = SurfacePoint {
            s_m: 0.0,
            signed_distance_m: 3e-3,
            normal_world: Vector3::z(),
        };
        assert!(contact_force(&contact, &far, &Vector3::x()).normal_n < 1e-12);
    }

    #[test]
    fn truth_sensor_keeps_contact_on_a_flat_wall() {
        let spec = TracingSpec {
            contour: flat_wall(),
            seed: 5,
            ..TracingSpec::default()
        };
        let trial = run_trial(&SpringWrist::wrist_like(), &spec, &mut truth).unwrap();
        assert!(trial.outcome.completed(), "{:?}", trial.outcome);
        assert!(trial.contact_fraction > 0.9, "{}", trial.contact_fraction);
        // Once in contact the force settles at the target.
        let tail = &trial.normal_force_n[trial.steps / 2..];
        let mean = tail.iter().sum::<f64>() / tail.len() as f64;
        assert!(
            (mean - spec.controller.target_force_n).abs() < 0.2,
            "{mean}"
        );
    }

    #[test]
    fn an_estimate_that_reads_zero_never_finds_contact_stably() {
        // A sensor that reports nothing drives the base into the wall until the
        // safety stop: the metric can fail.
        let spec = TracingSpec {
            contour: flat_wall(),
            ..TracingSpec::default()
        };
        let mut zero = |_: &WristReadings<'_>| Ok([0.0; 6]);
        let trial = run_trial(&SpringWrist::wrist_like(), &spec, &mut zero).unwrap();
        assert!(!trial.outcome.completed(), "{:?}", trial.outcome);
    }

    #[test]
    fn trials_are_deterministic_given_the_seed() {
        let spec = TracingSpec {
            contour: ContourSpec {
                span_x_m: 0.05,
                ..ContourSpec::default()
            },
            seed: 11,
            ..TracingSpec::default()
        };
        let w = SpringWrist::wrist_like();
        let a = run_trial(&w, &spec, &mut truth).unwrap();
        let b = run_trial(&w, &spec, &mut truth).unwrap();
        assert_eq!(a, b);
        let c = run_trial(&w, &TracingSpec { seed: 12, ..spec }, &mut truth).unwrap();
        assert_ne!(a.tip_world_m, c.tip_world_m);
    }
}
