//! The lattice deep on its buckled branch: the wrench at a shortening of
//! the first of [`BUCKLED_SHORTENINGS_M`], the reference's own equilibrium there.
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

use nalgebra::{Vector3, Vector6};

use super::buckling::Eigenproblem;
use super::corotational::exp_spin;
use super::newton::{self, NewtonOptions};
use super::structure::{NodeKind, State, Structure};

/// The shortenings tried for the buckled point, in order [m]: first where
/// the recordings' buckled poses lie (6-7 mm; section 13's per-pose
/// reading), then shallower ones where the mode's guess is closer.
pub const BUCKLED_SHORTENINGS_M: [f64; 2] = [6.0e-3, 4.5e-3];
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

/// The shortening [m] and the base wrench (structure frame, about the base
/// origin) of a stable buckled equilibrium at the first of
/// [`BUCKLED_SHORTENINGS_M`] a guess from the mode reaches, the top's other
/// five DOF held; `phi` the weakest mode (free DOF), `s_cr` its critical
/// shortening. No stepped solve from rest: its cost has no bound (seconds
/// to tens of seconds on some lattices), and the build runs once per HSA.
pub(crate) fn buckled_wrench(
    st: &Structure,
    problem: &Eigenproblem,
    phi: &[f64],
    s_cr: f64,
) -> Result<(f64, Vector6<f64>), String> {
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
        if let Some(s) = from_mode(st, problem, &phi, s_cr, shortening, &opts) {
            let w = newton::assemble(st, &s, false, false).base_wrench;
            if w.iter().all(|v| v.is_finite()) {
                return Ok((shortening, w));
            }
        }
    }
    Err(format!(
        "no guess from the buckling mode converged to a stable equilibrium at {:?} mm",
        BUCKLED_SHORTENINGS_M.map(|v| v * 1e3)
    ))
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
