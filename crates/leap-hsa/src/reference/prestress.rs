//! The as-built lattice twisted along the production model's rest path: the
//! wrench it already carries there.
//!
//! The production model rebuilds the lattice stress-free at each twist, so it
//! reads zero axial force on its own rest path. The lattice as printed is not
//! a perfect mechanism: twisted to the same pose it is stretched against its
//! own geometry and pulls (intact, 1.05 N at 180 deg) while its holding torque
//! is lower than the rebuilt lattice's path stiffness integrates to (docs/twin.md
//! section 16). Reached by continuation along the twist, each pose
//! warm-started from the last two equilibria (from rest the solver finds no
//! equilibrium past about 200 deg), with chord iterations on the material
//! tangent first: the intact rest path is lightly stressed, so that tangent
//! converges as fast as the consistent one at a sixth of its cost (an intact
//! build's 15 twists take about 0.07 s); where it stalls (a cut lattice),
//! Newton with the consistent tangent goes on from there, and where that
//! fails, the stepped solve from the last equilibrium. The equilibrium is
//! the residual's, whatever the tangent; its stability is checked with the
//! consistent tangent at the chain's end, and a chain that ends unstable is
//! solved again the slow way (stepped, with the search for a stable branch).

use nalgebra::{Isometry3, Vector6};

use super::newton::{self, NewtonOptions, SolveStats, TangentKind};
use super::structure::{NodeKind, State, Structure, StructureOptions};
use crate::lattice::{self, Deviations, Params};
use crate::spec::{HsaError, HsaSpec};

/// Residual force of these solves [N]: against 1e-4 N the offsets move by at
/// most 3 mN over the 54 single damages (the F/T sensor's noise is 49 mN),
/// and a damaged lattice's chain costs half as much.
const TOL_N: f64 = 1e-2;

/// Chord iterations on the material tangent before a pose turns to Newton
/// with the consistent one (an intact lattice converges in 3-5; a cut one
/// often stalls near 0.1 N, where its members are held by their stress).
const MATERIAL_ITERATIONS: usize = 8;

/// The next state's first guess: each free node carried on by the motion
/// between the last two equilibria, in cylindrical coordinates about the
/// HSA's axis (the lattice turns about it: a straight-line secant would cut
/// the nodes' arcs short by `r dtheta^2`, 1.6 mm for a 30 deg step), and
/// each node's frame by the same rotation again.
fn extrapolate(st: &Structure, prev: &State, cur: &State) -> State {
    let mut s = cur.clone();
    for (i, k) in st.kind.iter().enumerate() {
        if let NodeKind::Free(_) = *k {
            let (c, p) = (cur.x[i], prev.x[i]);
            let (rc, rp) = (c.xy().norm(), p.xy().norm());
            let (ac, ap) = (c.y.atan2(c.x), p.y.atan2(p.x));
            let mut da = ac - ap;
            if da > std::f64::consts::PI {
                da -= 2.0 * std::f64::consts::PI;
            } else if da < -std::f64::consts::PI {
                da += 2.0 * std::f64::consts::PI;
            }
            let (r, a) = (2.0 * rc - rp, ac + da);
            s.x[i] = nalgebra::Vector3::new(r * a.cos(), r * a.sin(), 2.0 * c.z - p.z);
            s.r[i] = cur.r[i] * prev.r[i].transpose() * cur.r[i];
        }
    }
    s
}

/// The first pose's guess from rest: the lattice's auxetic turn spreads
/// over its height, so each free node is turned about the axis by the top's
/// twist times its height over the top's, and lifted in proportion.
fn helical_guess(st: &Structure, rest: &State, pose: &Isometry3<f64>) -> State {
    let mut s = rest.clone();
    let q = pose.rotation;
    let twist = 2.0 * q.k.atan2(q.w);
    let h0 = st.top_master.z;
    let stretch = pose.translation.vector.z / h0;
    for (i, k) in st.kind.iter().enumerate() {
        if let NodeKind::Free(_) = *k {
            let f = rest.x[i].z / h0;
            let turn =
                nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::z_axis(), twist * f);
            let x = turn * rest.x[i];
            s.x[i] = nalgebra::Vector3::new(x.x, x.y, x.z * stretch);
            s.r[i] = turn.matrix() * rest.r[i];
        }
    }
    s
}

/// The reference's base wrench (servo 0, base frame) at each pose of `chain`,
/// solved in order from the lattice's rest state: the chain should start near
/// rest and move in steps of a few tens of degrees of twist. An error names
/// the pose that found no stable equilibrium.
pub fn wrenches_along(
    spec: &HsaSpec,
    params: &Params,
    chain: &[Isometry3<f64>],
) -> Result<Vec<Vector6<f64>>, HsaError> {
    spec.validate()?;
    let dev = Deviations::of(spec.specimen);
    let lat = lattice::build_lattice(spec, &dev, 0.0, params);
    let st = Structure::of_lattice(&lat, &StructureOptions::default());
    let label = if spec.damage.is_empty() {
        "intact".to_string()
    } else {
        spec.damage.to_string()
    };
    match continuation(&st, chain, true) {
        Ok(w) => Ok(w),
        Err(_) => continuation(&st, chain, false).map_err(|(i, why)| HsaError::NoEquilibrium {
            damage: label,
            what: format!("the as-built lattice on the rest path, pose {i} of the twist: {why}"),
        }),
    }
}

/// The stepped solve with its search for a stable branch.
fn stepped(
    st: &Structure,
    s: &mut State,
    pose: &Isometry3<f64>,
    opts: &NewtonOptions,
) -> Result<(), String> {
    newton::solve_to(st, s, pose, 0.0, opts)
        .map(|_| ())
        .map_err(|f| format!("{} after {:.0}% of the way", f.reason, 100.0 * f.reached))
}

/// The chain solved fast (chord iterations on the material tangent, one
/// stability check at the end) or slow (every pose by the stepped solve
/// with its search for a stable branch). A failure names the pose.
fn continuation(
    st: &Structure,
    chain: &[Isometry3<f64>],
    fast: bool,
) -> Result<Vec<Vector6<f64>>, (usize, String)> {
    let opts = NewtonOptions {
        tol_n: TOL_N,
        ..NewtonOptions::default()
    };
    let rest = st.rest_state();
    let mut prev: Option<State> = None;
    let mut cur = rest.clone();
    let mut out = Vec::with_capacity(chain.len());
    for (i, pose) in chain.iter().enumerate() {
        let next = if fast {
            let mut next = match &prev {
                Some(p) => extrapolate(st, p, &cur),
                None => helical_guess(st, &rest, pose),
            };
            st.set_top(&mut next, pose);
            // the material tangent first (an intact lattice converges in
            // 3-5 chord iterations)
            let mut stats = SolveStats::default();
            let quick = NewtonOptions {
                max_iterations: MATERIAL_ITERATIONS,
                ..opts
            };
            let material = newton::chord(st, &mut next, &quick, TangentKind::Material, &mut stats);
            if material.is_err() {
                // the material tangent stalls (a cut lattice's members held
                // by their stress): Newton with the consistent tangent from
                // where it stalled, which is closer than the guess
                if newton::newton(st, &mut next, &opts, &mut stats).is_err() {
                    // the stepped solve from the last equilibrium
                    next = cur.clone();
                    stepped(st, &mut next, pose, &opts).map_err(|why| (i, why))?;
                }
            }
            next
        } else {
            let mut next = cur.clone();
            stepped(st, &mut next, pose, &opts).map_err(|why| (i, why))?;
            next
        };
        out.push(newton::assemble(st, &next, false, false).base_wrench);
        prev = Some(std::mem::replace(&mut cur, next));
    }
    if fast && !chain.is_empty() {
        let neg = newton::negative_pivots(st, &cur).map_err(|e| (chain.len() - 1, e))?;
        if neg > 0 {
            return Err((
                chain.len() - 1,
                format!("an unstable equilibrium ({neg} negative pivots)"),
            ));
        }
    }
    Ok(out)
}
