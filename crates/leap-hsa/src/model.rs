//! The HSA digital twin: pose of the top cap (and servo angle) in, wrench on
//! the base out.
//!
//! # Elastic core along the auxetic path
//! The lattice ([`crate::lattice`]) is rebuilt, stress-free, at a grid of
//! twists along its auxetic path (every [`GRID_STEP_DEG`] deg from -90 deg to
//! +360 deg of twist in the extending direction) and condensed at each to the
//! 6x6 stiffness `K(theta)` of the top cap ([`crate::frame`]). From each `K`
//! comes the *mechanism direction*: the top motion per unit twist that needs
//! no force other than a torque about the axis (solve `K_rr m_r = -K_r,theta`),
//! and the *path stiffness* `k_p = K_tt - K_tr K_rr^-1 K_rt` (twist stiffness
//! with everything else free). Integrating the mechanism direction over twist
//! gives the rest path: rest length (it grows with twist, the handedness sets
//! the sign) and, for damaged or imperfect specimens, the small sideways drift
//! and tilt of the top as it twists. Integrating `k_p` gives the holding
//! torque. These are tabulated every degree (cubic interpolation of the
//! grid), so that a sample costs a table lookup.
//!
//! For a pose, the lattice twist `theta` is the twist of the top about the
//! axis (swing-twist decomposition), minus the servo angle. A pose cannot tell
//! `theta` from `theta + 360 deg`. A caller that knows the twist (a recording
//! follows a continuous trajectory) names it (`*_near`); for a pose alone the
//! reading of least elastic energy (path energy plus the linear energy of the
//! deviation) is taken, and [`HsaModel::check_pose`] rejects the pose when the
//! reading a turn away needs less than [`AMBIGUITY_ENERGY_MARGIN`] more energy:
//! such a pose is genuinely ambiguous. Beyond the grid the twist acts once,
//! through the holding torque extrapolated with the end path stiffness.
//! The elastic external load on the top is then
//! `G = K(theta) delta + [0 0 0 0 0 tau_hold(theta)]`, with `delta` the 6-D
//! deviation (translation, rotation vector) of the top from `rest_pose(theta)`.
//! This is exactly the linear frame model for small motions about the relaxed
//! state, and follows the near-mechanism for large twist.
//!
//! # Beyond linear
//! * Compression softening and buckling: the compressive axial load saturates
//!   smoothly (beyond 60% of it) at the buckling load `P_cr` of the lattice
//!   itself: the weakest mode of the geometric-stiffness eigenproblem of the
//!   rebuilt lattice, both caps clamped (the top's whole pose is prescribed),
//!   from [`crate::reference::buckling`], every [`BUCKLING_STEP_DEG`] of twist
//!   and interpolated between (about 1.5 N untwisted; a cut or burn lowers
//!   it). The Euler formula of the condensed column used before
//!   ([`euler_formula_load_n`]) was 40% high untwisted and 25 times too high at
//!   360 deg, where the struts' own modes come first. The shortening past the
//!   cap goes into the buckling mode: it is taken out of the deviation, so
//!   the rows coupled to the axial one (the twist torque) saturate with it.
//!   As the mode grows, the load and the torque fall along the lines through
//!   the reference's own buckled equilibria at 6 and 16 mm, the second
//!   followed on from the first ([`crate::reference::post_buckling`], at the
//!   eigenproblem's twists), held beyond 20 mm into the mode.
//! * Pre-stress: the lattice as built is not a perfect mechanism, so twisted
//!   onto the rest path of the rebuilt lattices it already pulls (intact,
//!   1.05 N at 180 deg): the reference's axial force there
//!   ([`crate::reference::prestress`], by continuation along the twist at
//!   every build) is added to the axial load, before the buckling cap.
//! * Tension stiffening: a pulled lattice gains the second-order term
//!   `(P / 2) (dK/dP) d` on its axial and twist deviation, `dK/dP` the secant
//!   of the reference's own condensed tangent between rest and a 3 mm pull
//!   ([`crate::reference::pull`]; no fitted factor): a pull straightens the
//!   helices (the torque grows more slowly than the pull), turns a cut's
//!   free members into line with the load (docs/twin.md section 13) and
//!   bends a cut lattice pulled straight.
//! * The axial load on the bending: the load acts along the column's current
//!   chord, so a pulled HSA pulls its top back toward the axis like a taut
//!   string and a compressed one pushes it away (P-delta). Pulled, the
//!   bending block is the reference's own tangent at the pull, `K + P
//!   dK/dP`, on the top's offset and tilt from the base axis (docs/twin.md
//!   section 17: the beam-column of a uniform column put two to four times
//!   the reference's moment on a pulled top); compressed, the exact
//!   beam-column increments of [`crate::beam_column`] (per bending plane,
//!   `EI` from the condensed stiffness). Before either, pulled HSAs had a
//!   tenth of the reference's side forces; the phenomenological bending
//!   factors they replace (`1 - 0.9 P/P_cr`, `1 + 0.3 T/P_cr` capped at 1.5)
//!   could not reach a string's `T/L`.
//! * Not modelled: the side forces and cap moments of the buckled state
//!   (the reference's buckled lattice pushes sideways by up to a fifth of the
//!   axial load, in a direction its imperfections and the hand's motion
//!   choose).
//! * Viscoelasticity: a Prony series of polypropylene with three internal
//!   states ([`PRONY_TAU_S`], [`PRONY_FRACTION`]) on the internal force state,
//!   the load on the top cap (lattice frame, about the top point), updated by
//!   the exact exponential integrator for a piecewise-linear input, and only
//!   then moved to the base with the current moment arm (a moment-arm change
//!   at constant force does not relax); the quasi-static wrench is the fully
//!   relaxed one.
//! * Failures are errors: a hinge chain or a non-twist block that cannot be
//!   factorised is [`HsaError::Factorisation`], never a zero matrix.
//!
//! # Wrench convention
//! The returned wrench is what the HSA exerts on its base: the external load
//! on the top, moved to the base origin (the lattice is massless, so base and
//! top wrenches balance), base frame, `[fx, fy, fz, tx, ty, tz]`, N and N m.

// Parallel fixed-size arrays (6 wrench components, 5 rest-path values,
// 3 Prony terms) read clearest with index loops.
#![allow(clippy::needless_range_loop)]

use nalgebra::{Isometry3, Matrix6, Translation3, UnitQuaternion, Vector3, Vector6};

use crate::beam_column;
use crate::frame;
use crate::lattice::{self, Deviations, Params};
use crate::reference;
use crate::spec::{HsaError, HsaSpec};
use rayon::prelude::*;

/// Spacing of the rebuilt lattice geometries along the twist path [deg].
pub const GRID_STEP_DEG: f64 = 30.0;
/// Handed-twist range of the grid [deg] (negative = contracting direction).
pub const GRID_MIN_DEG: f64 = -90.0;
pub const GRID_MAX_DEG: f64 = 360.0;
/// Relaxation times of the Prony series [s].
pub const PRONY_TAU_S: [f64; 3] = [0.3, 3.0, 30.0];
/// Fraction of the instantaneous modulus that relaxes with each time constant
/// (polypropylene relaxes roughly 10-20% per decade of time at room temperature).
pub const PRONY_FRACTION: [f64; 3] = [0.12, 0.10, 0.10];
/// Compressive load (fraction of P_cr) where softening starts.
const BUCKLE_ONSET: f64 = 0.6;
/// The top's bending degrees of freedom `[ux, uy, wx, wy]` in the 6-vector.
const BENDING_DOF: [usize; 4] = [0, 1, 3, 4];
/// Shortening taken into the buckling mode over which the load and torque
/// follow the lines through the reference's two buckled points [m], about
/// 20.5 mm of shortening: the deepest a buckling move of the default motion
/// goes (20 mm), to which the reference was checked (docs/twin.md section
/// 18); deeper they are held (nothing here has checked the lattice further,
/// where the struts of a real one start to touch).
const POST_BUCKLING_RANGE_M: f64 = 20.0e-3;
/// Twist spacing of the buckling eigenproblems [deg] (a multiple of
/// [`GRID_STEP_DEG`] that divides the grid's span; the load changes by about
/// 10% per 90 deg, and each eigenproblem costs about 15 ms).
pub const BUCKLING_STEP_DEG: f64 = 90.0;

/// Table resolution [deg].
const TABLE_STEP_DEG: f64 = 1.0;
/// How far past the ends of the grid a reading of the twist may lie [rad]
/// (the twist there acts through the holding torque, extrapolated with the
/// end path stiffness).
const BEYOND_GRID_RAD: f64 = 0.5;
/// A pose is on an ambiguous branch when its second-best reading of the twist
/// (a turn away) needs less than this much more elastic energy, relative to
/// the best reading: neither state is then clearly the one the lattice is in.
pub const AMBIGUITY_ENERGY_MARGIN: f64 = 0.5;

/// One row of the fine twist table.
#[derive(Clone, Copy, Debug)]
struct Row {
    k: Matrix6<f64>,
    /// rest position of the top and tilt (rx, ry) of its frame, lattice frame
    rest: [f64; 5],
    hold_torque: f64,
    /// Elastic energy stored along the rest path from twist 0 [J]
    /// (the integral of the holding torque over twist).
    path_energy: f64,
    p_cr: f64,
    /// dK/dP in tension (see [`GridPoint::pull_stiffening_per_n`]).
    pull_stiffening: Matrix6<f64>,
    /// [`GridPoint::post_buckling_rate`], [`GridPoint::post_buckling_knot_m`],
    /// [`GridPoint::deep_post_buckling_rate`].
    post_buckling: [f64; 5],
    /// See [`GridPoint::prestress_n`].
    prestress_n: f64,
}

/// A built HSA model of one spec. Cheap to query, built once.
#[derive(Clone, Debug)]
pub struct HsaModel {
    spec: HsaSpec,
    /// signed lattice twist of the first row [rad]
    theta0: f64,
    step: f64,
    rows: Vec<Row>,
    /// Coarse grid results, kept for characterisation.
    grid: Vec<GridPoint>,
    prony_ratio: [f64; 3],
}

/// Results of one rebuilt and condensed lattice geometry.
#[derive(Clone, Debug)]
pub struct GridPoint {
    /// Signed lattice twist [rad].
    pub twist_rad: f64,
    /// Condensed top stiffness, base axes, about the top master.
    pub k: Matrix6<f64>,
    /// Geometric length of the rebuilt lattice [m].
    pub geometric_length_m: f64,
    /// Mechanism direction per unit twist: (dx, dy, dz, drx, dry).
    pub mechanism: [f64; 5],
    /// Path (holding) stiffness about the axis [N m/rad].
    pub path_stiffness: f64,
    /// Buckling load of the lattice at rest at this twist, top clamped [N]
    /// (geometric-stiffness eigenproblem, interpolated between every
    /// [`BUCKLING_STEP_DEG`]).
    pub p_cr: f64,
    /// Growth of the condensed stiffness with the axial tension, dK/dP [K's
    /// units per N]: the reference's secant between the tangent at rest and at
    /// a 3 mm pull ([`reference::pull`]), interpolated like the buckling load.
    pub pull_stiffening_per_n: Matrix6<f64>,
    /// How the axial load and the twist torque on the top change per metre
    /// of shortening past the cap, `[N/m, N m/m]`: the line from the cap to
    /// the reference's own buckled equilibrium at 6 mm (4.5 mm where it
    /// finds none there; [`reference::post_buckling`]), interpolated like
    /// the buckling load;
    /// from the nearest twist that has one where the reference found none.
    pub post_buckling_rate: [f64; 2],
    /// Shortening taken into the mode at the reference's first buckled
    /// point [m], where the rate changes to [`GridPoint::deep_post_buckling_rate`].
    pub post_buckling_knot_m: f64,
    /// The rate beyond the knot, `[N/m, N m/m]`: the line on to the
    /// reference's buckled equilibrium at 16 mm
    /// ([`reference::post_buckling::DEEP_SHORTENING_M`]), from the nearest
    /// twist that has one where the reference did not reach it, the first
    /// rate where none did.
    pub deep_post_buckling_rate: [f64; 2],
    /// The axial force the as-built lattice carries on this rest pose beyond
    /// what the rebuilt one does [N] (> 0: it pulls; reference minus
    /// production, [`reference::prestress`]).
    pub prestress_n: f64,
}

/// Viscoelastic memory of one HSA (Prony internal states). The states hold
/// the internal force of the material: the load on the top cap, lattice
/// frame, about the top point, before it is moved to the base, so that a
/// change of moment arm at constant force does not relax.
#[derive(Clone, Debug, Default)]
pub struct HsaState {
    started: bool,
    last_eq: Vector6<f64>,
    internal: [Vector6<f64>; 3],
}

/// One reading of a pose: a lattice twist (one branch of the turn the pose
/// shows) and what the lattice does there.
#[derive(Clone, Copy, Debug)]
struct Reading {
    /// Signed lattice twist [rad].
    theta: f64,
    /// Quasi-static external load on the top, lattice frame, about the top point.
    g_top: Vector6<f64>,
    /// Elastic energy of the reading [J] (linear, about the rest path).
    energy_j: f64,
}

/// A pose moved into the lattice frame (the base end turned by the servo).
#[derive(Clone, Copy, Debug)]
struct LatticePose {
    p_lat: Vector3<f64>,
    q_lat: UnitQuaternion<f64>,
    /// sin and cos of the servo angle.
    sin_cos: (f64, f64),
}

impl LatticePose {
    fn of(top_in_base: &Isometry3<f64>, servo_rad: f64) -> LatticePose {
        let (s, c) = servo_rad.sin_cos();
        let p = top_in_base.translation.vector;
        LatticePose {
            p_lat: Vector3::new(c * p.x + s * p.y, -s * p.x + c * p.y, p.z),
            q_lat: rot_z(-servo_rad) * top_in_base.rotation,
            sin_cos: (s, c),
        }
    }

    /// The wrench on the base from the load `g` on the top (lattice frame,
    /// about the top point): moved to the base origin, base frame.
    fn base_wrench(&self, g: &Vector6<f64>) -> Vector6<f64> {
        let (s, c) = self.sin_cos;
        let f = Vector3::new(g[0], g[1], g[2]);
        let t = Vector3::new(g[3], g[4], g[5]) + self.p_lat.cross(&f);
        Vector6::new(
            c * f.x - s * f.y,
            s * f.x + c * f.y,
            f.z,
            c * t.x - s * t.y,
            s * t.x + c * t.y,
            t.z,
        )
    }
}

/// Condensed stiffness of `spec` at one signed lattice twist, with given
/// modulus and relative horizontal stiffness (the calibration entry point).
pub fn condensed_at(
    spec: &HsaSpec,
    dev: &Deviations,
    twist_rad: f64,
    params: &Params,
) -> Result<(Matrix6<f64>, f64), HsaError> {
    let twist_h = twist_rad * spec.handedness.sign();
    let lat = lattice::build_lattice(spec, dev, twist_h, params);
    let asm = frame::assemble(&lat).map_err(|e| HsaError::Factorisation {
        damage: spec.damage.to_string(),
        twist_deg: twist_rad.to_degrees(),
        what: format!("the hinge chain of link {:?}", e.link),
    })?;
    let k = frame::condense(&asm).map_err(|(pivot, value)| HsaError::Singular {
        damage: spec.damage.to_string(),
        twist_deg: twist_rad.to_degrees(),
        pivot,
        value,
    })?;
    Ok((k, lat.top_master.z))
}

/// The lattice of a spec at a signed twist (for tests of the frame model).
pub fn lattice_at(spec: &HsaSpec, twist_rad: f64) -> lattice::Lattice {
    let dev = Deviations::of(spec.specimen);
    lattice::build_lattice(
        spec,
        &dev,
        twist_rad * spec.handedness.sign(),
        &Params::default(),
    )
}

/// Axial stiffness with the top free to twist, tilt and x, y held.
pub fn kz_twist_free(k: &Matrix6<f64>) -> f64 {
    k[(2, 2)] - k[(2, 5)] * k[(5, 2)] / k[(5, 5)]
}

/// Axial stiffness with the top clamped against twist (and tilt, x, y).
pub fn kz_twist_clamped(k: &Matrix6<f64>) -> f64 {
    k[(2, 2)]
}

/// Mechanism direction and path stiffness of a condensed stiffness; `None`
/// when the five non-twist DOF are not positive definite (never zeros: a
/// zero mechanism would silently pin the rest path).
fn mechanism_of(k: &Matrix6<f64>) -> Option<([f64; 5], f64)> {
    let idx = [0usize, 1, 2, 3, 4];
    let krr = nalgebra::Matrix5::from_fn(|r, c| k[(idx[r], idx[c])]);
    let krt = nalgebra::Vector5::from_fn(|r, _| k[(idx[r], 5)]);
    let m = -krr.cholesky()?.solve(&krt);
    let kp = k[(5, 5)] + krt.dot(&m);
    Some(([m[0], m[1], m[2], m[3], m[4]], kp))
}

/// The global Euler load `4 pi^2 EI / L^2` of the lattice as a clamped
/// column, `EI` from the condensed stiffness: what the production model used
/// before it took the eigenproblem's load (kept for `characterize`, which
/// shows how far off it is: about 40% high untwisted, 25x at 360 deg).
pub fn euler_formula_load_n(k: &Matrix6<f64>, length: f64) -> f64 {
    // bending in x-z plane: lateral x with tilt about y; in y-z: y with tilt about x
    let ei_x = length * (k[(4, 4)] - k[(0, 4)] * k[(0, 4)] / k[(0, 0)]);
    let ei_y = length * (k[(3, 3)] - k[(1, 3)] * k[(1, 3)] / k[(1, 1)]);
    let ei = 0.5 * (ei_x + ei_y).max(0.0);
    // both ends clamped (the top's pose is prescribed): effective length L/2
    4.0 * std::f64::consts::PI.powi(2) * ei / (length * length)
}

/// The compressive axial load with the buckling cap: linear up to
/// `BUCKLE_ONSET` of `p_cr`, then saturating smoothly at `p_cr` (tension
/// passes unchanged).
fn capped_axial(axial: f64, p_cr: f64) -> f64 {
    if -axial > BUCKLE_ONSET * p_cr {
        let span = (1.0 - BUCKLE_ONSET) * p_cr;
        let x = -axial - BUCKLE_ONSET * p_cr;
        -(BUCKLE_ONSET * p_cr + span * (x / span).tanh())
    } else {
        axial
    }
}

/// `[axial, twist]` rates of each coarse grid point (every `every`-th of
/// `grid`, `coarse` its buckling) and where they change: `[axial rate,
/// twist rate, knot, deep axial rate, deep twist rate]`. The first rate
/// carries the production model's capped load at the reference's first
/// buckled shortening onto the reference's own buckled wrench there, per
/// metre of shortening taken into the mode (the knot: how much that is);
/// the deep rate carries it on from there to the reference's wrench at
/// [`reference::post_buckling::DEEP_SHORTENING_M`]. A point whose buckled
/// solve failed takes its nearest neighbour's rates; one whose deep solve
/// failed, its nearest neighbour's deep rate, or its own first rate where no
/// point has one.
fn post_buckling_rates(
    grid: &[GridPoint],
    every: usize,
    coarse: &[reference::buckling::Buckling],
) -> Vec<[f64; 5]> {
    // the production model's pure compression by `s` at a grid point (no
    // bending offset, so the beam-column adds nothing): shortening into the
    // mode and the deviation left in the axial DOF
    let compressed = |k: &Matrix6<f64>, p_cr: f64, s: f64| {
        let axial = -k[(2, 2)] * s;
        let into_mode = (capped_axial(axial, p_cr) - axial) / k[(2, 2)];
        (into_mode, -s + into_mode)
    };
    let own: Vec<Option<[f64; 3]>> = coarse
        .iter()
        .enumerate()
        .map(|(j, b)| {
            let (s_b, w) = b.buckled?;
            let k = &grid[j * every].k;
            let (into_mode, d2) = compressed(k, b.critical_load_n, s_b);
            let rate = [
                (w[2] - k[(2, 2)] * d2) / into_mode,
                (w[5] - k[(5, 2)] * d2) / into_mode,
                into_mode,
            ];
            (into_mode > 0.0 && rate.iter().all(|v| v.is_finite())).then_some(rate)
        })
        .collect();
    let nearest = |j: usize, has: &dyn Fn(usize) -> bool| {
        (0..coarse.len())
            .flat_map(|d| [j.checked_sub(d), Some(j + d)])
            .flatten()
            .find(|&i| i < coarse.len() && has(i))
    };
    let first: Vec<[f64; 3]> = (0..own.len())
        .map(|j| {
            nearest(j, &|i| own[i].is_some())
                .and_then(|i| own[i])
                .unwrap_or([0.0; 3])
        })
        .collect();
    let deep_own: Vec<Option<[f64; 2]>> = coarse
        .iter()
        .enumerate()
        .map(|(j, b)| {
            own[j]?;
            let (s_d, w) = b.deep_buckled?;
            let k = &grid[j * every].k;
            let [rz, rt, knot] = first[j];
            let (into_mode, d2) = compressed(k, b.critical_load_n, s_d);
            let deeper = into_mode - knot;
            let rate = [
                (w[2] - k[(2, 2)] * d2 - rz * knot) / deeper,
                (w[5] - k[(5, 2)] * d2 - rt * knot) / deeper,
            ];
            (deeper > 0.0 && rate.iter().all(|v| v.is_finite())).then_some(rate)
        })
        .collect();
    (0..own.len())
        .map(|j| {
            let [rz, rt, knot] = first[j];
            let [dz, dt] = nearest(j, &|i| deep_own[i].is_some())
                .and_then(|i| deep_own[i])
                .unwrap_or([rz, rt]);
            [rz, rt, knot, dz, dt]
        })
        .collect()
}

/// Energy along the rest path: the trapezoid of the holding torque from
/// twist 0 (row `i0`).
fn path_energy_from_hold(rows: &mut [Row], i0: usize, step: f64) {
    rows[i0].path_energy = 0.0;
    for i in (i0 + 1)..rows.len() {
        let e =
            rows[i - 1].path_energy + 0.5 * step * (rows[i - 1].hold_torque + rows[i].hold_torque);
        rows[i].path_energy = e;
    }
    for i in (0..i0).rev() {
        let e =
            rows[i + 1].path_energy - 0.5 * step * (rows[i + 1].hold_torque + rows[i].hold_torque);
        rows[i].path_energy = e;
    }
}

/// Catmull-Rom interpolation on a uniform grid at fractional index `u`.
fn catmull(vals: &[f64], u: f64) -> f64 {
    let n = vals.len();
    let i = (u.floor() as isize).clamp(0, n as isize - 2) as usize;
    let t = u - i as f64;
    let p1 = vals[i];
    let p2 = vals[i + 1];
    let p0 = if i > 0 { vals[i - 1] } else { 2.0 * p1 - p2 };
    let p3 = if i + 2 < n {
        vals[i + 2]
    } else {
        2.0 * p2 - p1
    };
    let t2 = t * t;
    let t3 = t2 * t;
    0.5 * (2.0 * p1
        + (-p0 + p2) * t
        + (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) * t2
        + (-p0 + 3.0 * p1 - 3.0 * p2 + p3) * t3)
}

/// Twist of a rotation about z (swing-twist decomposition), in (-pi, pi].
fn twist_about_z(q: &UnitQuaternion<f64>) -> f64 {
    let (w, z) = (q.w, q.k);
    if w == 0.0 && z == 0.0 {
        return 0.0; // pure 180 deg swing: twist undefined, take 0
    }
    let t = 2.0 * z.atan2(w);
    wrap_pi(t)
}

fn wrap_pi(a: f64) -> f64 {
    let two_pi = 2.0 * std::f64::consts::PI;
    let mut x = a % two_pi;
    if x > std::f64::consts::PI {
        x -= two_pi;
    } else if x <= -std::f64::consts::PI {
        x += two_pi;
    }
    x
}

/// Bending stiffness `EI` [N m^2] of the column of length `l` in its x-z and
/// y-z planes, from the condensed stiffness: the top's rotation stiffness
/// with its lateral translation free, times the length.
fn bending_ei(k: &Matrix6<f64>, l: f64) -> (f64, f64) {
    (
        l * (k[(4, 4)] - k[(0, 4)] * k[(0, 4)] / k[(0, 0)]),
        l * (k[(3, 3)] - k[(1, 3)] * k[(1, 3)] / k[(1, 1)]),
    )
}

fn rot_z(a: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), a)
}

impl HsaModel {
    pub fn build(spec: &HsaSpec) -> Result<HsaModel, HsaError> {
        spec.validate()?;
        if let Some(m) = built::get(spec) {
            return Ok(m);
        }
        let m = HsaModel::build_with(spec, &Params::default())?;
        built::put(spec, &m);
        Ok(m)
    }

    /// Build with given material constants (calibration and studies).
    pub fn build_with(spec: &HsaSpec, params: &Params) -> Result<HsaModel, HsaError> {
        spec.validate()?;
        let dev = Deviations::of(spec.specimen);
        let hand = spec.handedness.sign();
        let n_grid = ((GRID_MAX_DEG - GRID_MIN_DEG) / GRID_STEP_DEG).round() as usize + 1;
        let mut grid = Vec::with_capacity(n_grid);
        for g in 0..n_grid {
            // ascending signed twist
            let th_deg = if hand > 0.0 {
                GRID_MIN_DEG + g as f64 * GRID_STEP_DEG
            } else {
                -GRID_MAX_DEG + g as f64 * GRID_STEP_DEG
            };
            let twist = th_deg.to_radians();
            let (k, len) = condensed_at(spec, &dev, twist, params)?;
            let (mechanism, path_stiffness) =
                mechanism_of(&k).ok_or_else(|| HsaError::Factorisation {
                    damage: spec.damage.to_string(),
                    twist_deg: th_deg,
                    what: "the stiffness of the five non-twist DOF (mechanism direction)".into(),
                })?;
            grid.push(GridPoint {
                twist_rad: twist,
                k,
                geometric_length_m: len,
                mechanism,
                path_stiffness,
                p_cr: f64::NAN,
                pull_stiffening_per_n: Matrix6::repeat(f64::NAN),
                post_buckling_rate: [f64::NAN; 2],
                post_buckling_knot_m: f64::NAN,
                deep_post_buckling_rate: [f64::NAN; 2],
                prestress_n: 0.0,
            });
        }
        // the buckling load from the lattice's own eigenproblem, every
        // BUCKLING_STEP_DEG (it varies slowly with twist), interpolated between
        let every = (BUCKLING_STEP_DEG / GRID_STEP_DEG).round() as usize;
        // each point solves its lattice's eigenproblem, its 3 mm pull and its
        // buckled branch (about 0.2 s): in parallel, in order
        let coarse_twists: Vec<f64> = grid.iter().step_by(every).map(|g| g.twist_rad).collect();
        let coarse: Vec<reference::buckling::Buckling> = coarse_twists
            .par_iter()
            .map(|&twist_rad| {
                let lat = lattice::build_lattice(spec, &dev, twist_rad * hand, params);
                reference::buckling::buckling_of_lattice(&lat, &spec.damage.to_string())
            })
            .collect::<Result<_, _>>()?;
        let coarse_pcr: Vec<f64> = coarse.iter().map(|b| b.critical_load_n).collect();
        let coarse_stiff_k: Vec<Vec<f64>> = (0..36)
            .map(|e| {
                coarse
                    .iter()
                    .map(|b| b.pull_stiffening_per_n[(e / 6, e % 6)])
                    .collect()
            })
            .collect();
        let coarse_post: Vec<[f64; 5]> = post_buckling_rates(&grid, every, &coarse);
        let coarse_post_cols: [Vec<f64>; 5] =
            std::array::from_fn(|e| coarse_post.iter().map(|c| c[e]).collect());
        for (i, g) in grid.iter_mut().enumerate() {
            g.p_cr = catmull(&coarse_pcr, i as f64 / every as f64);
            let [rz, rt, knot, dz, dt] = coarse_post_cols
                .each_ref()
                .map(|c| catmull(c, i as f64 / every as f64));
            g.post_buckling_rate = [rz, rt];
            g.post_buckling_knot_m = knot;
            g.deep_post_buckling_rate = [dz, dt];
            g.pull_stiffening_per_n = Matrix6::from_fn(|r, c| {
                catmull(&coarse_stiff_k[r * 6 + c], i as f64 / every as f64)
            });
        }
        let theta0 = grid[0].twist_rad;
        let gstep = GRID_STEP_DEG.to_radians();
        let step = TABLE_STEP_DEG.to_radians();
        let n_rows = ((grid[n_grid - 1].twist_rad - theta0) / step).round() as usize + 1;
        let col = |f: &dyn Fn(&GridPoint) -> f64| -> Vec<f64> { grid.iter().map(f).collect() };
        let kcols: Vec<Vec<f64>> = (0..36)
            .map(|e| col(&|g: &GridPoint| g.k[(e / 6, e % 6)]))
            .collect();
        let mcols: Vec<Vec<f64>> = (0..5)
            .map(|e| col(&|g: &GridPoint| g.mechanism[e]))
            .collect();
        let kp = col(&|g: &GridPoint| g.path_stiffness);
        let pcr = col(&|g: &GridPoint| g.p_cr);
        let post: [Vec<f64>; 5] = [
            col(&|g: &GridPoint| g.post_buckling_rate[0]),
            col(&|g: &GridPoint| g.post_buckling_rate[1]),
            col(&|g: &GridPoint| g.post_buckling_knot_m),
            col(&|g: &GridPoint| g.deep_post_buckling_rate[0]),
            col(&|g: &GridPoint| g.deep_post_buckling_rate[1]),
        ];
        let skcols: Vec<Vec<f64>> = (0..36)
            .map(|e| col(&|g: &GridPoint| g.pull_stiffening_per_n[(e / 6, e % 6)]))
            .collect();
        let at = |vals: &[f64], theta: f64| catmull(vals, (theta - theta0) / gstep);
        // integrand samples on the fine table (plus midpoints for Simpson)
        let mut rows = Vec::with_capacity(n_rows);
        for i in 0..n_rows {
            let theta = theta0 + i as f64 * step;
            let k = Matrix6::from_fn(|r, c| at(&kcols[r * 6 + c], theta));
            let k = 0.5 * (k + k.transpose());
            rows.push(Row {
                k,
                rest: [0.0; 5],
                hold_torque: 0.0,
                path_energy: 0.0,
                p_cr: at(&pcr, theta).max(1e-6),
                post_buckling: post.each_ref().map(|c| at(c, theta)),
                prestress_n: 0.0,
                pull_stiffening: {
                    let sk = Matrix6::from_fn(|r, c| at(&skcols[r * 6 + c], theta));
                    0.5 * (sk + sk.transpose())
                },
            });
        }
        // integrate the mechanism direction and path stiffness from twist 0
        let i0 = ((0.0 - theta0) / step).round() as usize;
        let length0 = grid
            .iter()
            .find(|g| g.twist_rad.abs() < 1e-9)
            .map(|g| g.geometric_length_m)
            .unwrap_or(lattice::REST_LENGTH_M);
        let integrand = |theta: f64| -> [f64; 6] {
            [
                at(&mcols[0], theta),
                at(&mcols[1], theta),
                at(&mcols[2], theta),
                at(&mcols[3], theta),
                at(&mcols[4], theta),
                at(&kp, theta),
            ]
        };
        let simpson = |a: f64, b: f64| -> [f64; 6] {
            let (fa, fm, fb) = (integrand(a), integrand(0.5 * (a + b)), integrand(b));
            let mut out = [0.0; 6];
            for e in 0..6 {
                out[e] = (b - a) / 6.0 * (fa[e] + 4.0 * fm[e] + fb[e]);
            }
            out
        };
        let mut acc = [0.0; 6];
        acc[2] = length0;
        let set = |row: &mut Row, acc: &[f64; 6]| {
            row.rest.copy_from_slice(&acc[..5]);
            row.hold_torque = acc[5];
        };
        set(&mut rows[i0], &acc);
        for i in (i0 + 1)..n_rows {
            let a = theta0 + (i - 1) as f64 * step;
            let d = simpson(a, a + step);
            for e in 0..6 {
                acc[e] += d[e];
            }
            set(&mut rows[i], &acc);
        }
        let mut acc = [0.0; 6];
        acc[2] = length0;
        for i in (0..i0).rev() {
            let b = theta0 + (i + 1) as f64 * step;
            let d = simpson(b, b - step);
            for e in 0..6 {
                acc[e] += d[e];
            }
            set(&mut rows[i], &acc);
        }
        path_energy_from_hold(&mut rows, i0, step);
        let total: f64 = PRONY_FRACTION.iter().sum();
        let mut prony_ratio = [0.0; 3];
        for (r, g) in prony_ratio.iter_mut().zip(PRONY_FRACTION) {
            *r = g / (1.0 - total);
        }
        let mut m = HsaModel {
            spec: spec.clone(),
            theta0,
            step,
            rows,
            grid,
            prony_ratio,
        };
        m.add_prestress(params)?;
        Ok(m)
    }

    /// The as-built lattice's axial pre-stress on the rest path
    /// ([`reference::prestress`]): the reference's axial force at every grid
    /// twist's rest pose, by continuation from rest (both directions at
    /// once), less the production model's there (zero up to the chord
    /// law's share), interpolated on the fine table like the
    /// stiffness, and added to the axial load before the buckling cap (a
    /// pre-tensioned lattice takes more shortening to buckle).
    ///
    /// Only the axial force is taken. The twist torque differs on the rest
    /// path too (the reference's holding torque is 20-30% lower from 90 deg
    /// on), but along the recorded trajectories the production model's
    /// torque already matches the reference's to 2.6-4.8%: its steeper
    /// axial-twist coupling makes up for the higher holding torque in the
    /// pulled poses. Taking the reference's torque offset as well (18:00 UTC
    /// probe, docs/twin.md section 16), or the torque that would make the
    /// offset conservative (`fz0'(theta) dz - fz0 z_rest'(theta)`, from the
    /// energy `fz0 (z - z_rest)`), moved the torque's error against the
    /// reference to 8-12%. The price of the force alone: a stiffness that is
    /// not symmetric in the axial-twist pair, so the twist-free spring
    /// constant at large twist rises with the pre-stress's growth (150 deg:
    /// 1.02 N/mm against the reference's 0.77; 0.69 without it), while the
    /// twist-held one, the condition of Good et al.'s servo, moves onto the
    /// reference's (4.17 against 4.12 N/mm; 3.80 without it: the pre-tension
    /// keeps the measurement's compression off the buckling cap).
    fn add_prestress(&mut self, params: &Params) -> Result<(), HsaError> {
        let i0 = self
            .grid
            .iter()
            .position(|g| g.twist_rad.abs() < 1e-9)
            .expect("the grid holds twist 0");
        let twists: Vec<f64> = self.grid.iter().map(|g| g.twist_rad).collect();
        let up: Vec<usize> = ((i0 + 1)..twists.len()).collect();
        let down: Vec<usize> = (0..i0).rev().collect();
        let chain = |idx: &[usize]| -> Vec<Isometry3<f64>> {
            idx.iter()
                .map(|&i| self.rest_pose(twists[i], 0.0))
                .collect()
        };
        let (cu, cd) = (chain(&up), chain(&down));
        let (wu, wd) = rayon::join(
            || reference::prestress::wrenches_along(&self.spec, params, &cu),
            || reference::prestress::wrenches_along(&self.spec, params, &cd),
        );
        let (wu, wd) = (wu?, wd?);
        let mut off = vec![0.0; twists.len()];
        for (idx, poses, ws) in [(&up, &cu, &wu), (&down, &cd, &wd)] {
            for ((&i, pose), w) in idx.iter().zip(poses).zip(ws) {
                let prod = self.wrench_quasi_static_near(pose, 0.0, twists[i]);
                off[i] = w[2] - prod[2];
            }
        }
        if let Some(bad) = off.iter().position(|v| !v.is_finite()) {
            return Err(HsaError::NonFinite {
                quantity: format!(
                    "the as-built lattice's axial pre-stress at {:.0} deg of twist [N]",
                    twists[bad].to_degrees()
                ),
                value: off[bad],
            });
        }
        for (g, o) in self.grid.iter_mut().zip(&off) {
            g.prestress_n = *o;
        }
        let gstep = GRID_STEP_DEG.to_radians();
        for (i, row) in self.rows.iter_mut().enumerate() {
            row.prestress_n = catmull(&off, i as f64 * self.step / gstep);
        }
        Ok(())
    }

    pub fn spec(&self) -> &HsaSpec {
        &self.spec
    }

    /// The rebuilt and condensed lattice geometries along the twist path.
    pub fn grid(&self) -> &[GridPoint] {
        &self.grid
    }

    fn theta_range(&self) -> (f64, f64) {
        (
            self.theta0,
            self.theta0 + (self.rows.len() - 1) as f64 * self.step,
        )
    }

    /// Interpolated table row at signed lattice twist (clamped to the grid).
    fn row_at(&self, theta: f64) -> Row {
        let u = ((theta - self.theta0) / self.step).clamp(0.0, (self.rows.len() - 1) as f64);
        let i = (u.floor() as usize).min(self.rows.len() - 2);
        let t = u - i as f64;
        let (a, b) = (&self.rows[i], &self.rows[i + 1]);
        let mut rest = [0.0; 5];
        for e in 0..5 {
            rest[e] = a.rest[e] + t * (b.rest[e] - a.rest[e]);
        }
        Row {
            k: a.k + (b.k - a.k) * t,
            rest,
            hold_torque: a.hold_torque + t * (b.hold_torque - a.hold_torque),
            path_energy: a.path_energy + t * (b.path_energy - a.path_energy),
            p_cr: a.p_cr + t * (b.p_cr - a.p_cr),
            pull_stiffening: a.pull_stiffening + (b.pull_stiffening - a.pull_stiffening) * t,
            post_buckling: std::array::from_fn(|e| {
                a.post_buckling[e] + t * (b.post_buckling[e] - a.post_buckling[e])
            }),
            prestress_n: a.prestress_n + t * (b.prestress_n - a.prestress_n),
        }
    }

    /// Holding torque and path energy at any twist: inside the grid from the
    /// table, beyond it extrapolated with the end path stiffness (the twist
    /// past the grid counts once, here, and nowhere else).
    fn hold_and_energy(&self, theta: f64) -> (f64, f64) {
        let (lo, hi) = self.theta_range();
        let tc = theta.clamp(lo, hi);
        let row = self.row_at(tc);
        let n = self.rows.len();
        let kp = if theta > hi {
            (self.rows[n - 1].hold_torque - self.rows[n - 2].hold_torque) / self.step
        } else if theta < lo {
            (self.rows[1].hold_torque - self.rows[0].hold_torque) / self.step
        } else {
            0.0
        };
        let d = theta - tc;
        (
            row.hold_torque + kp * d,
            row.path_energy + row.hold_torque * d + 0.5 * kp * d * d,
        )
    }

    /// The reading of a pose on lattice twist `theta` (any branch).
    fn read_at(&self, lp: &LatticePose, theta: f64) -> Reading {
        let (lo, hi) = self.theta_range();
        let row = self.row_at(theta.clamp(lo, hi));
        // rest pose at theta itself (length extrapolated past the grid)
        let r0 = UnitQuaternion::from_scaled_axis(Vector3::new(row.rest[3], row.rest[4], 0.0))
            * rot_z(theta);
        let rest_chord = Vector3::new(row.rest[0], row.rest[1], self.rest_length_m(theta));
        let mut dp = lp.p_lat - rest_chord;
        // The axial deviation is the chord's stretch, as a corotational beam
        // measures it: a top moved sideways at its rest height lengthens the
        // column by about `r^2 / 2L`, which a pulled taut lattice answers with
        // the axial stiffness (docs/twin.md section 19).
        dp.z = lp.p_lat.norm() - rest_chord.norm();
        dp.z += self.bowing_stretch_m(&row, lp, &r0, &rest_chord, &dp);
        let dw = (lp.q_lat * r0.inverse()).scaled_axis();
        let delta = Vector6::new(dp.x, dp.y, dp.z, dw.x, dw.y, dw.z);
        let (hold, path_energy) = self.hold_and_energy(theta);
        // where the top is relative to the base axis (not to the rest path):
        // the axial load acts along the column's current chord
        let chord = [
            lp.p_lat.x,
            lp.p_lat.y,
            row.rest[3] + dw.x,
            row.rest[4] + dw.y,
        ];
        let mut g_top = self.elastic_load(&row, &delta, &chord, self.rest_length_m(theta));
        g_top[5] += hold;
        // (the pre-stress's force is not in the energy: a term fz0 dz with no
        // stored energy of its own beside it would make a shortened reading a
        // turn on, where fz0 is large, look cheaper than the untwisted pull)
        let energy_j = path_energy + hold * delta[5] + 0.5 * delta.dot(&(row.k * delta));
        Reading {
            theta,
            g_top,
            energy_j,
        }
    }

    /// The column's bowing beyond the rest path's [m]: a bent column is
    /// longer than its chord, so at a given chord the lattice is stretched by
    /// the bend (a top swung sideways at constant chord, or tilted, pulls, as
    /// the reference's lattice does; docs/twin.md section 19). Per bending
    /// plane the ends' rotations from the chord (the base's axis and the
    /// top's) give the exact tensioned beam's bowing
    /// ([`beam_column::bowing_m`]), EI from the condensed stiffness as in the
    /// beam-column; the tension it causes lowers it, so the axial load and
    /// the bowing are solved together (one unknown, monotone: bisection).
    fn bowing_stretch_m(
        &self,
        row: &Row,
        lp: &LatticePose,
        r0: &UnitQuaternion<f64>,
        rest_chord: &Vector3<f64>,
        dp: &Vector3<f64>,
    ) -> f64 {
        let l = rest_chord.norm();
        let k = &row.k;
        let (ei_xz, ei_yz) = bending_ei(k, l);
        // slopes against the base axis (dx/dz, dy/dz): the beam's own end
        // rotations to second order, without a transcendental per call
        let incl = |v: &Vector3<f64>| (v.x / v.z, v.y / v.z);
        let ends = |chord: &Vector3<f64>, top_axis: &Vector3<f64>| {
            let (cx, cy) = incl(chord);
            let (tx, ty) = incl(top_axis);
            [(-cx, tx - cx), (-cy, ty - cy)]
        };
        let bow = |e: &[(f64, f64); 2], p: f64| {
            beam_column::bowing_m(e[0].0, e[0].1, p, ei_xz, l)
                + beam_column::bowing_m(e[1].0, e[1].1, p, ei_yz, l)
        };
        let now = ends(&lp.p_lat, &(lp.q_lat * Vector3::z()));
        let rest = bow(&ends(rest_chord, &(r0 * Vector3::z())), 0.0);
        // the axial load without the bowing, as elastic_load reads it
        let dw = (lp.q_lat * r0.inverse()).scaled_axis();
        let delta = Vector6::new(dp.x, dp.y, dp.z, dw.x, dw.y, dw.z);
        let p0 = (k * delta)[2] + row.prestress_n;
        let kzz = k[(2, 2)];
        // the load with the bowing of its own tension: f(p) = p - p0 - kzz
        // (bow(p) - rest), increasing in p (the bowing falls with tension)
        let unloaded = bow(&now, 0.0) - rest;
        let hi = p0 + kzz * unloaded;
        if hi.is_nan() || hi <= 0.0 {
            return unloaded;
        }
        // regula falsi (Illinois) on the bracket [max(p0, 0), hi]
        let f = |p: f64| p - p0 - kzz * (bow(&now, p) - rest);
        let (mut a, mut b) = (p0.max(0.0), hi);
        let (mut fa, mut fb) = (f(a), f(b));
        if fa >= 0.0 {
            return bow(&now, a) - rest;
        }
        let mut side = 0;
        for _ in 0..60 {
            let c = (a * fb - b * fa) / (fb - fa);
            let fc = f(c);
            if fc.abs() < 1e-9 * (1.0 + hi.abs()) || (b - a).abs() < 1e-12 {
                return bow(&now, c) - rest;
            }
            if fc < 0.0 {
                (a, fa) = (c, fc);
                if side == -1 {
                    fb *= 0.5;
                }
                side = -1;
            } else {
                (b, fb) = (c, fc);
                if side == 1 {
                    fa *= 0.5;
                }
                side = 1;
            }
        }
        bow(&now, 0.5 * (a + b)) - rest
    }

    /// Every reading of the pose's turn whose twist lies on the grid (or
    /// just past it), lowest energy first.
    fn readings(&self, lp: &LatticePose) -> Vec<Reading> {
        let base = twist_about_z(&lp.q_lat);
        let (lo, hi) = self.theta_range();
        let two_pi = 2.0 * std::f64::consts::PI;
        let mut out: Vec<Reading> = (-2..=2)
            .map(|n| base + two_pi * n as f64)
            .filter(|th| *th >= lo - BEYOND_GRID_RAD && *th <= hi + BEYOND_GRID_RAD)
            .map(|th| self.read_at(lp, th))
            .collect();
        out.sort_by(|a, b| a.energy_j.total_cmp(&b.energy_j));
        out
    }

    /// The reading of least elastic energy; with `check`, an error when the
    /// next reading a turn away is nearly as low (an ambiguous branch) or
    /// when no reading lies on the grid.
    fn best_reading(&self, lp: &LatticePose, check: bool) -> Result<Reading, HsaError> {
        let r = self.readings(lp);
        let Some(best) = r.first().copied() else {
            let (lo, hi) = self.theta_range();
            return Err(HsaError::OutOfRange {
                quantity: "lattice twist [rad]".into(),
                value: twist_about_z(&lp.q_lat),
                min: lo - BEYOND_GRID_RAD,
                max: hi + BEYOND_GRID_RAD,
            });
        };
        if check {
            if let Some(next) = r.get(1) {
                if next.energy_j - best.energy_j < AMBIGUITY_ENERGY_MARGIN * best.energy_j {
                    return Err(HsaError::AmbiguousTwist {
                        twist_a_deg: best.theta.to_degrees(),
                        energy_a_mj: best.energy_j * 1e3,
                        twist_b_deg: next.theta.to_degrees(),
                        energy_b_mj: next.energy_j * 1e3,
                    });
                }
            }
        }
        Ok(best)
    }

    /// The reading on the branch nearest a known lattice twist (a trajectory
    /// knows its twist; a pose alone does not).
    fn reading_near(&self, lp: &LatticePose, twist_hint_rad: f64) -> Reading {
        let base = twist_about_z(&lp.q_lat);
        let two_pi = 2.0 * std::f64::consts::PI;
        let n = ((twist_hint_rad - base) / two_pi).round();
        self.read_at(lp, base + two_pi * n)
    }

    /// Lattice twist [rad] the model reads for a pose alone: the branch of
    /// least elastic energy; an error on an ambiguous branch.
    pub fn lattice_twist_of(
        &self,
        top_in_base: &Isometry3<f64>,
        servo_rad: f64,
    ) -> Result<f64, HsaError> {
        self.best_reading(&LatticePose::of(top_in_base, servo_rad), true)
            .map(|r| r.theta)
    }

    /// The lattice twist [rad] behind [`HsaModel::wrench_quasi_static`]: the
    /// least-energy branch even where the next is nearly as low (the wrist's
    /// statics read its HSAs so); `None` off the twist grid.
    pub fn lattice_twist_least_energy(
        &self,
        top_in_base: &Isometry3<f64>,
        servo_rad: f64,
    ) -> Option<f64> {
        self.best_reading(&LatticePose::of(top_in_base, servo_rad), false)
            .ok()
            .map(|r| r.theta)
    }

    /// Check a pose alone: finite, inside the lattice's physical range, and
    /// on a twist branch the model can tell (see [`AMBIGUITY_ENERGY_MARGIN`]).
    pub fn check_pose(&self, top_in_base: &Isometry3<f64>, servo_rad: f64) -> Result<(), HsaError> {
        self.check_pose_ranges(top_in_base, servo_rad)?;
        self.best_reading(&LatticePose::of(top_in_base, servo_rad), true)
            .map(|_| ())
    }

    /// Check a pose whose lattice twist is known (near `twist_hint_rad`, as a
    /// continuous trajectory knows it): the ranges, and the twist on the grid.
    pub fn check_pose_near(
        &self,
        top_in_base: &Isometry3<f64>,
        servo_rad: f64,
        twist_hint_rad: f64,
    ) -> Result<(), HsaError> {
        self.check_pose_ranges(top_in_base, servo_rad)?;
        let r = self.reading_near(&LatticePose::of(top_in_base, servo_rad), twist_hint_rad);
        let (lo, hi) = self.theta_range();
        let (min, max) = (lo - BEYOND_GRID_RAD, hi + BEYOND_GRID_RAD);
        if !twist_hint_rad.is_finite() || r.theta < min || r.theta > max {
            return Err(HsaError::OutOfRange {
                quantity: "lattice twist [rad]".into(),
                value: r.theta,
                min,
                max,
            });
        }
        Ok(())
    }

    fn check_pose_ranges(
        &self,
        top_in_base: &Isometry3<f64>,
        servo_rad: f64,
    ) -> Result<(), HsaError> {
        let p = top_in_base.translation.vector;
        let q = top_in_base.rotation.quaternion();
        for (name, v) in [
            ("x [m]", p.x),
            ("y [m]", p.y),
            ("z [m]", p.z),
            ("qw", q.w),
            ("qx", q.i),
            ("qy", q.j),
            ("qz", q.k),
            ("servo angle [rad]", servo_rad),
        ] {
            if !v.is_finite() {
                return Err(HsaError::NonFinite {
                    quantity: name.into(),
                    value: v,
                });
            }
        }
        let range = |quantity: &str, value: f64, min: f64, max: f64| {
            if value < min || value > max {
                Err(HsaError::OutOfRange {
                    quantity: quantity.into(),
                    value,
                    min,
                    max,
                })
            } else {
                Ok(())
            }
        };
        range("rotation quaternion norm", q.norm(), 0.999, 1.001)?;
        range("length z [m]", p.z, 0.040, 0.110)?;
        range(
            "lateral offset sqrt(x^2+y^2) [m]",
            p.xy().norm(),
            0.0,
            0.040,
        )?;
        let axis = top_in_base.rotation * Vector3::z();
        let tilt = axis.z.clamp(-1.0, 1.0).acos();
        range(
            "tilt of the top axis [rad]",
            tilt,
            0.0,
            std::f64::consts::FRAC_PI_2,
        )?;
        range(
            "servo angle [rad]",
            servo_rad,
            -2.0 * std::f64::consts::PI,
            2.0 * std::f64::consts::PI,
        )?;
        Ok(())
    }

    /// Relaxed (equilibrium) wrench on the base for a pose alone, on the
    /// twist branch of least elastic energy ([`HsaModel::check_pose`] says
    /// whether that branch is unambiguous).
    pub fn wrench_quasi_static(
        &self,
        top_in_base: &Isometry3<f64>,
        servo_rad: f64,
    ) -> Vector6<f64> {
        let lp = LatticePose::of(top_in_base, servo_rad);
        match self.best_reading(&lp, false) {
            Ok(r) => lp.base_wrench(&r.g_top),
            Err(_) => Vector6::repeat(f64::NAN),
        }
    }

    /// Relaxed wrench on the base for a pose whose lattice twist is near
    /// `twist_hint_rad` (the branch nearest the hint is taken).
    pub fn wrench_quasi_static_near(
        &self,
        top_in_base: &Isometry3<f64>,
        servo_rad: f64,
        twist_hint_rad: f64,
    ) -> Vector6<f64> {
        let lp = LatticePose::of(top_in_base, servo_rad);
        lp.base_wrench(&self.reading_near(&lp, twist_hint_rad).g_top)
    }

    /// External load on the top about its rest point: linear stiffness with
    /// compression softening/buckling and P-delta bending.
    fn elastic_load(
        &self,
        row: &Row,
        delta: &Vector6<f64>,
        chord: &[f64; 4],
        length_m: f64,
    ) -> Vector6<f64> {
        let lin = row.k * delta;
        // > 0 tension (top pulled up), < 0 compression; the as-built
        // lattice's pre-stress on the rest path is part of it
        let axial = lin[2] + row.prestress_n;
        let axial_eff = capped_axial(axial, row.p_cr);
        // Past the cap the extra shortening goes into the buckling mode, not
        // into axial strain of the lattice: it is taken out of the deviation,
        // so that every row coupled to the axial one (the twist torque above
        // all) stops growing with it, as the reference solver shows.
        let mut d = *delta;
        let into_mode = (axial_eff - axial) / row.k[(2, 2)];
        d[2] += into_mode;
        let mut out = row.k * d;
        // the as-built lattice's pre-stress on the rest path
        out[2] += row.prestress_n;
        // and as the mode grows the buckled lattice's load and torque fall
        // (a cut lattice's plateau lies below its eigenvalue load): along the
        // lines through the reference's own buckled equilibria
        let [rz, rt, knot, deep_z, deep_t] = row.post_buckling;
        let along = into_mode.min(POST_BUCKLING_RANGE_M);
        let (first, deeper) = (along.min(knot), (along - knot).max(0.0));
        let post = [rz * first + deep_z * deeper, rt * first + deep_t * deeper];
        out[2] += post[0];
        out[5] += post[1];
        let axial_eff = axial_eff + post[0];
        // In tension the pull changes the lattice itself (the struts turn into
        // line with it, a cut's free members first): the second-order term
        // `w = K d + (P / 2) (dK/dP) d` of the axial and twist columns, with
        // `dK/dP` the reference's own secant between rest and a 3 mm pull
        // (docs/twin.md section 13), in every row: a cut lattice pulled
        // straight bends (its bending rows couple to the pull).
        if axial > 0.0 {
            let s = &row.pull_stiffening;
            let mut tension = axial;
            for i in 0..6 {
                let w = 0.5 * axial * (s[(i, 2)] * d[2] + s[(i, 5)] * d[5]);
                out[i] += w;
                if i == 2 {
                    tension += w;
                }
            }
            // The bending block at the pulled lattice's own tangent, `K +
            // P dK/dP`, on where the top is relative to the base axis (the
            // load acts along the current chord, so a pulled HSA pulls its
            // top back like a taut string). The beam-column of a uniform
            // column it replaces put two to four times the reference's
            // moment on a pulled top (docs/twin.md section 17).
            let [x, y, rx, ry] = *chord;
            let c = [x, y, 0.0, rx, ry, 0.0];
            for i in BENDING_DOF {
                let sc: f64 = BENDING_DOF.iter().map(|&j| s[(i, j)] * c[j]).sum();
                out[i] += tension * sc;
            }
            return out;
        }
        // In compression the load P < 0 acts on the column's bending along
        // its current chord: exact beam-column increments
        // ([`crate::beam_column`]) on where the top is relative to the base
        // axis, per bending plane (x with ry, y with -rx), EI of the plane
        // from the condensed stiffness (P-delta up to the buckling cap).
        let [x, y, rx, ry] = *chord;
        let l = length_m;
        let k = &row.k;
        let (ei_xz, ei_yz) = bending_ei(k, l);
        let (vv, vt, tt) = beam_column::top_end_increment(axial_eff, ei_xz, l);
        out[0] += vv * x - vt * ry;
        out[4] += -vt * x + tt * ry;
        let (vv, vt, tt) = beam_column::top_end_increment(axial_eff, ei_yz, l);
        out[1] += vv * y + vt * rx;
        out[3] += vt * y + tt * rx;
        out
    }

    pub fn new_state(&self) -> HsaState {
        HsaState::default()
    }

    /// Advance the viscoelastic memory by `dt_s` to the given pose; returns
    /// the wrench on the base. The first call starts from a relaxed state at
    /// that pose (no history). The twist branch is the one of least energy.
    pub fn step(
        &self,
        s: &mut HsaState,
        top_in_base: &Isometry3<f64>,
        servo_rad: f64,
        dt_s: f64,
    ) -> Vector6<f64> {
        let lp = LatticePose::of(top_in_base, servo_rad);
        match self.best_reading(&lp, false) {
            Ok(r) => self.relax(s, &lp, &r.g_top, dt_s),
            Err(_) => Vector6::repeat(f64::NAN),
        }
    }

    /// As [`HsaModel::step`], on the twist branch nearest `twist_hint_rad`
    /// (what a recording knows from its continuous trajectory).
    pub fn step_near(
        &self,
        s: &mut HsaState,
        top_in_base: &Isometry3<f64>,
        servo_rad: f64,
        twist_hint_rad: f64,
        dt_s: f64,
    ) -> Vector6<f64> {
        let lp = LatticePose::of(top_in_base, servo_rad);
        let r = self.reading_near(&lp, twist_hint_rad);
        self.relax(s, &lp, &r.g_top, dt_s)
    }

    /// Where a top held in a compliant holder settles: the holder prescribes
    /// the pose `top_in_base` except for the turn about the top's own axis,
    /// which it resists with a torsional spring of `k_holder_nm_per_rad`;
    /// the top turns by `phi` until the lattice's axial torque on it balances
    /// the spring (`g_z(phi) + k phi = 0`, Newton from `phi_guess_rad`).
    /// Returns the settled pose and `phi`. The lattice's torque rises with
    /// `phi` (positive twist stiffness), so the balance has one root.
    pub fn settle_in_holder(
        &self,
        top_in_base: &Isometry3<f64>,
        servo_rad: f64,
        twist_hint_rad: f64,
        k_holder_nm_per_rad: f64,
        phi_guess_rad: f64,
    ) -> (Isometry3<f64>, f64) {
        let turned = |phi: f64| top_in_base * rot_z(phi);
        let mut phi = phi_guess_rad;
        for _ in 0..8 {
            let pose = turned(phi);
            let lp = LatticePose::of(&pose, servo_rad);
            let r = self.reading_near(&lp, twist_hint_rad + phi);
            let (lo, hi) = self.theta_range();
            let k_tt = self.row_at(r.theta.clamp(lo, hi)).k[(5, 5)];
            let f = r.g_top[5] + k_holder_nm_per_rad * phi;
            let step = f / (k_tt + k_holder_nm_per_rad).max(1e-12);
            phi -= step;
            if step.abs() < 1e-9 {
                break;
            }
        }
        (turned(phi), phi)
    }

    /// Prony relaxation of the internal force state (the load on the top),
    /// then the move to the base with the current moment arm.
    fn relax(
        &self,
        s: &mut HsaState,
        lp: &LatticePose,
        eq: &Vector6<f64>,
        dt_s: f64,
    ) -> Vector6<f64> {
        let eq = *eq;
        if !s.started || dt_s.is_nan() || dt_s <= 0.0 || !dt_s.is_finite() {
            if !s.started {
                s.started = true;
                s.last_eq = eq;
                s.internal = [Vector6::zeros(); 3];
            }
            let mut w = eq;
            for h in &s.internal {
                w += h;
            }
            return lp.base_wrench(&w);
        }
        let d_eq = eq - s.last_eq;
        let mut w = eq;
        for i in 0..3 {
            let tau = PRONY_TAU_S[i];
            let x = dt_s / tau;
            let decay = (-x).exp();
            // exact for an input that is linear over the step
            let gain = if x > 1e-8 {
                (1.0 - decay) / x
            } else {
                1.0 - 0.5 * x
            };
            s.internal[i] = s.internal[i] * decay + d_eq * (self.prony_ratio[i] * gain);
            w += s.internal[i];
        }
        s.last_eq = eq;
        lp.base_wrench(&w)
    }

    /// Length of the rest path at signed lattice twist [m]: the zero-load
    /// length of the lattice rebuilt stress-free there (the lattice as built
    /// carries [`HsaModel::axial_prestress_n`] at it).
    pub fn rest_length_m(&self, twist_rad: f64) -> f64 {
        let (lo, hi) = self.theta_range();
        let tc = twist_rad.clamp(lo, hi);
        let row = self.row_at(tc);
        // beyond the grid, extrapolate with the end slope
        let slope = if twist_rad > hi {
            (self.rows[self.rows.len() - 1].rest[2] - self.rows[self.rows.len() - 2].rest[2])
                / self.step
        } else if twist_rad < lo {
            (self.rows[1].rest[2] - self.rows[0].rest[2]) / self.step
        } else {
            0.0
        };
        row.rest[2] + slope * (twist_rad - tc)
    }

    /// The axial force the as-built lattice carries on the rest pose of a
    /// lattice twist [N] (> 0: it pulls; [`GridPoint::prestress_n`],
    /// interpolated; held beyond the grid).
    pub fn axial_prestress_n(&self, twist_rad: f64) -> f64 {
        let (lo, hi) = self.theta_range();
        self.row_at(twist_rad.clamp(lo, hi)).prestress_n
    }

    /// Pose of the top on the rest path at a lattice twist and servo angle: on the
    /// axis (up to the drift of a damaged lattice), turned by twist + servo.
    pub fn rest_pose(&self, twist_rad: f64, servo_rad: f64) -> Isometry3<f64> {
        let (lo, hi) = self.theta_range();
        let row = self.row_at(twist_rad.clamp(lo, hi));
        let z = self.rest_length_m(twist_rad);
        let servo = rot_z(servo_rad);
        let p = servo * Vector3::new(row.rest[0], row.rest[1], z);
        let r = servo
            * UnitQuaternion::from_scaled_axis(Vector3::new(row.rest[3], row.rest[4], 0.0))
            * rot_z(twist_rad);
        Isometry3::from_parts(Translation3::from(p), r)
    }

    /// Condensed 6x6 top stiffness at a lattice twist, lattice frame, about
    /// the top cap's rest point [N/m, N, N m/rad].
    pub fn stiffness_at(&self, twist_rad: f64) -> Matrix6<f64> {
        let (lo, hi) = self.theta_range();
        self.row_at(twist_rad.clamp(lo, hi)).k
    }

    /// Holding torque about the axis at the rest pose of a lattice twist [N m].
    pub fn holding_torque_nm(&self, twist_rad: f64) -> f64 {
        let (lo, hi) = self.theta_range();
        self.row_at(twist_rad.clamp(lo, hi)).hold_torque
    }

    /// Buckling load of the lattice at a lattice twist [N] (its
    /// eigenproblem; see [`GridPoint::p_cr`]).
    pub fn critical_load_n(&self, twist_rad: f64) -> f64 {
        let (lo, hi) = self.theta_range();
        self.row_at(twist_rad.clamp(lo, hi)).p_cr
    }
}

/// Models built with the default materials, by spec. A recording and its
/// test window of one specimen, and a wrist made again for each of its
/// trials, build the same HSA again; a build solves 16 lattice geometries
/// and six eigenproblems with their pulled and buckled equilibria (about a
/// second), a clone copies a few hundred kB. A build is a pure function of
/// its spec, so a hit returns exactly what a build would.
mod built {
    use std::sync::Mutex;

    use super::HsaModel;
    use crate::spec::HsaSpec;

    /// Models kept (first in, first out): 64 at about 0.3 MB each.
    const CAPACITY: usize = 64;

    static MODELS: Mutex<Vec<(HsaSpec, HsaModel)>> = Mutex::new(Vec::new());

    pub(super) fn get(spec: &HsaSpec) -> Option<HsaModel> {
        let models = MODELS.lock().unwrap_or_else(|e| e.into_inner());
        models
            .iter()
            .find(|(s, _)| s == spec)
            .map(|(_, m)| m.clone())
    }

    pub(super) fn put(spec: &HsaSpec, model: &HsaModel) {
        let mut models = MODELS.lock().unwrap_or_else(|e| e.into_inner());
        if models.iter().any(|(s, _)| s == spec) {
            return;
        }
        if models.len() == CAPACITY {
            models.remove(0);
        }
        models.push((spec.clone(), model.clone()));
    }
}
