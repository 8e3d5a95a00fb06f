//! The lattice deep on its buckled branch: the wrench at a shortening of
//! the first of [`BUCKLED_SHORTENINGS_M`], the reference's own equilibrium
//! there, and at [`DEEP_SHORTENING_M`], followed on from it.
//!
//! Past its buckling load a clamped lattice does not hold its load and its
//! twist torque: the mode's amplitude grows with the shortening and carries
//! the struts out of the twist path, so from the cap on the reference's
//! torque falls by 11-36% over the next 5-6 mm and its load by 4-10%
//! (docs/twin.md section 14), and a cut lattice's nonlinear plateau lies
//! below its eigenvalue load. The production model's cap needs one point of
//! that branch per twist to follow it; this is it.
//!
//! Reaching the branch cheaply: the stepped solve from rest crosses the
//! bifurcation and leaves the unstable equilibrium by nudging (seconds per
//! lattice). Here the buckling eigenproblem's own mode gives the first guess
//! instead, `x = -c u_pull + A phi`: the lattice compressed by `c` (the
//! critical shortening or the whole one) plus the mode with the amplitude
//! its second-order shortening asks for, `s - s_cr = A^2 / (2 p1 s_cr)` for
//! `phi^T K0 phi = 1` (the work of the critical load `p1 s_cr` through that
//! shortening equals the mode's strain energy), both signs, a few amplitude
//! factors; one plain Newton solve, kept only if the free tangent there has no
//! negative pivot (a stable equilibrium). Where no guess converges, the same
//! ladder at shallower shortenings.
//!
//! Deeper, the load and the torque go on falling at a rate of their own
//! (intact, untwisted: the torque by 0.16 mN m per mm from 8 to 20 mm against
//! 0.12 from the cap to 6 mm; at -40 deg of twist it turns sign at 16 mm;
//! a vertical cut's load grows again to 12 mm and then falls), and the
//! default motion's buckling moves go 14-20 mm deep (docs/twin.md section
//! 18). So from the first buckled point the branch is followed on, in fixed
//! steps, to a second one.

use nalgebra::{Vector3, Vector6};

use super::buckling::Eigenproblem;
use super::corotational::exp_spin;
use super::newton::{self, NewtonOptions};
use super::structure::{NodeKind, State, Structure};

/// The shortenings tried for the buckled point, in order [m]: first where
/// the recordings' buckled poses lie (6-7 mm; section 13's per-pose
/// reading), then shallower ones where the mode's guess is closer.
pub const BUCKLED_SHORTENINGS_M: [f64; 2] = [6.0e-3, 4.5e-3];
/// The second buckled point [m]: within the default motion's buckling moves
/// (14-20 mm), far enough from the first that the line between them carries
/// the deeper rate.
pub const DEEP_SHORTENING_M: f64 = 16.0e-3;
/// Steps of the top from the first buckled point to the second [m]: short
/// enough that one plain Newton solve from the last equilibrium, with only
/// the top moved, converges within [`MAX_ITERATIONS`] (each halved once
/// where it does not).
const DEEP_STEP_M: f64 = 2.5e-3;
/// Balance of the buckled equilibrium [N] (moments over 1 mm): 0.07% of a
/// buckled lattice's 1.4 N and 0.03% of its 3 mN m torque, and one Newton
/// iteration fewer than the pull's 1e-4 on the lattices tried.
const TOL_N: f64 = 1e-3;
/// Newton iterations per guess: the guesses that converge take 6-16 at the
/// loose tolerance, and a guess that is off diverges within a few; this
/// bounds what a lattice with no good guess costs.
const MAX_ITERATIONS: usize = 12;
/// Guesses, in the order they first converged on the lattices tried:
/// (linear part compressed by the critical shortening rather than the whole
/// one, amplitude factor).
const GUESSES: [(bool, f64); 3] = [(false, 1.0), (false, 0.5), (true, 1.0)];

/// Two points of the buckled branch: shortening [m] and base wrench
/// (structure frame, about the base origin).
#[derive(Clone, Copy, Debug)]
pub struct BuckledBranch {
    /// The first of [`BUCKLED_SHORTENINGS_M`] a guess from the mode reached.
    pub first: (f64, Vector6<f64>),
    /// [`DEEP_SHORTENING_M`], followed on from the first; `None` where a
    /// step found no stable equilibrium.
    pub deep: Option<(f64, Vector6<f64>)>,
}

/// The stable buckled equilibria of [`BuckledBranch`], the top's other five
/// DOF held; `phi` the weakest mode (free DOF), `s_cr` its critical
/// shortening. No stepped solve from rest: its cost has no bound (seconds
/// to tens of seconds on some lattices), and the build runs once per HSA.
pub(crate) fn buckled_wrench(
    st: &Structure,
    problem: &Eigenproblem,
    phi: &[f64],
    s_cr: f64,
) -> Result<BuckledBranch, String> {
    let opts = NewtonOptions {
        tol_n: TOL_N,
        max_iterations: MAX_ITERATIONS,
        ..NewtonOptions::default()
    };
    let kphi = problem.k0.mul_vec(phi);
    let norm = phi
        .iter()
        .zip(&kphi)
        .map(|(a, b)| a * b)
        .sum::<f64>()
        .sqrt();
    if !(norm.is_finite() && norm > 0.0) {
        return Err("the buckling mode has no stiffness norm".into());
    }
    let phi: Vec<f64> = phi.iter().map(|v| v / norm).collect();
    for shortening in BUCKLED_SHORTENINGS_M {
        if let Some(mut s) = from_mode(st, problem, &phi, s_cr, shortening, &opts) {
            let w = newton::assemble(st, &s, false, false).base_wrench;
            if w.iter().all(|v| v.is_finite()) {
                let deep = follow_to(st, problem, &mut s, shortening, DEEP_SHORTENING_M, &opts)
                    .then(|| newton::assemble(st, &s, false, false).base_wrench)
                    .filter(|w| w.iter().all(|v| v.is_finite()))
                    .map(|w| (DEEP_SHORTENING_M, w));
                return Ok(BuckledBranch {
                    first: (shortening, w),
                    deep,
                });
            }
        }
    }
    Err(format!(
        "no guess from the buckling mode converged to a stable equilibrium at {:?} mm",
        BUCKLED_SHORTENINGS_M.map(|v| v * 1e3)
    ))
}

/// Move the stable equilibrium `s` at shortening `from_m` on to `to_m` in
/// steps of [`DEEP_STEP_M`] (a step that fails is tried once as two halves);
/// true if it arrived on a stable equilibrium. Each step starts from a
/// predictor (the lattice's linear compression field for the first, the
/// secant through the last two equilibria after that: the mode grows
/// smoothly along the branch), since moving the top alone strains the top
/// row of struts too much for a plain Newton solve. Bounded: at most twice
/// the steps' Newton solves.
fn follow_to(
    st: &Structure,
    problem: &Eigenproblem,
    s: &mut State,
    from_m: f64,
    to_m: f64,
    opts: &NewtonOptions,
) -> bool {
    let steps = ((to_m - from_m) / DEEP_STEP_M).ceil().max(1.0) as usize;
    let mut stats = newton::SolveStats::default();
    // (state, depth) of the equilibrium before the current one
    let mut prev: Option<(State, f64)> = None;
    let mut at = from_m;
    let mut step_to = |s: &mut State, at: f64, prev: &mut Option<(State, f64)>, depth: f64| {
        let saved = s.clone();
        let h = depth - at;
        match prev.as_ref() {
            Some((p, p_depth)) => {
                let ratio = h / (at - p_depth);
                for (i, k) in st.kind.iter().enumerate() {
                    if let NodeKind::Free(_) = *k {
                        let dx = saved.x[i] - p.x[i];
                        s.x[i] += ratio * dx;
                        let rel = nalgebra::Rotation3::from_matrix_unchecked(
                            saved.r[i] * p.r[i].transpose(),
                        )
                        .scaled_axis();
                        s.r[i] = exp_spin(&(ratio * rel)) * s.r[i];
                    }
                }
            }
            None => {
                for (i, k) in st.kind.iter().enumerate() {
                    if let NodeKind::Free(r) = *k {
                        let u = &problem.axial_unit[r..r + 6];
                        s.x[i] -= h * Vector3::new(u[0], u[1], u[2]);
                        s.r[i] = exp_spin(&(-h * Vector3::new(u[3], u[4], u[5]))) * s.r[i];
                    }
                }
            }
        }
        st.set_top(s, &compressed_top(st, depth));
        if newton::newton(st, s, opts, &mut stats).is_ok() {
            *prev = Some((saved, at));
            true
        } else {
            *s = saved;
            false
        }
    };
    for k in 1..=steps {
        let next = from_m + (to_m - from_m) * k as f64 / steps as f64;
        let half = 0.5 * (at + next);
        let reached = step_to(s, at, &mut prev, next)
            || (step_to(s, at, &mut prev, half) && step_to(s, half, &mut prev, next));
        if !reached {
            return false;
        }
        at = next;
    }
    newton::negative_pivots(st, s) == Ok(0)
}

fn compressed_top(st: &Structure, shortening_m: f64) -> nalgebra::Isometry3<f64> {
    let mut top = st.rest_state().top;
    top.translation.vector.z -= shortening_m;
    top
}

/// The first guess of the ladder that converges to a stable equilibrium at
/// `shortening_m`, if any.
fn from_mode(
    st: &Structure,
    problem: &Eigenproblem,
    phi: &[f64],
    s_cr: f64,
    shortening_m: f64,
    opts: &NewtonOptions,
) -> Option<State> {
    let amplitude = (2.0 * (shortening_m - s_cr).max(0.0) * problem.p1 * s_cr).sqrt();
    let top = compressed_top(st, shortening_m);
    for (critical, factor) in GUESSES {
        let c = if critical { s_cr } else { shortening_m };
        for sign in [1.0, -1.0] {
            let a = sign * factor * amplitude;
            let mut s = st.rest_state();
            for (i, k) in st.kind.iter().enumerate() {
                if let NodeKind::Free(r) = *k {
                    let (u, f) = (&problem.axial_unit[r..r + 6], &phi[r..r + 6]);
                    s.x[i] +=
                        a * Vector3::new(f[0], f[1], f[2]) - c * Vector3::new(u[0], u[1], u[2]);
                    let spin =
                        a * Vector3::new(f[3], f[4], f[5]) - c * Vector3::new(u[3], u[4], u[5]);
                    s.r[i] = exp_spin(&spin) * s.r[i];
                }
            }
            st.set_top(&mut s, &top);
            let mut stats = newton::SolveStats::default();
            if newton::newton(st, &mut s, opts, &mut stats).is_ok()
                && newton::negative_pivots(st, &s) == Ok(0)
            {
                return Some(s);
            }
        }
    }
    None
}
