//! How the lattice's condensed stiffness changes when it is pulled: the
//! tangent at the equilibrium of a finite pull along the rest path, against
//! the tangent at rest.
//!
//! The production model's tension law needs `dK/dP`. Its first-order value
//! at rest (the derivative of the Schur complement along the unit pull) holds
//! for an intact lattice over the whole range a hand pulls (its tangent
//! changes linearly with the pull), but not for a cut one: there the members
//! the cut left free turn into line within the first millimetre and the
//! rate falls afterwards, so the rate at rest overshoots the reference by a
//! factor of two or more at a 4 mm pull (docs/twin.md section 13). The secant
//! of the tangent between rest and a pull of [`PULL_M`], the middle of what
//! the recordings reach (3.6-4.6 mm), is exact at both ends for either kind.

use nalgebra::{Matrix6, Vector3};

use super::corotational::exp_spin;
use super::newton::{self, NewtonOptions};
use super::profile::ProfileMatrix;
use super::structure::{NodeKind, State, Structure};

/// The pull at which the tangent is taken [m].
pub const PULL_M: f64 = 3.0e-3;
/// Balance of the pulled equilibrium [N] (moments over 1 mm): the tangent
/// there needs no tighter one.
const TOL_N: f64 = 1e-4;

/// Condensed 6x6 tangent of the top master (base axes, DOF order [ux, uy,
/// uz, wx, wy, wz]) from the tangent `full` with the master's DOF last and
/// the factor of its free block.
pub fn condense(full: &ProfileMatrix, free_factor: &ProfileMatrix, n_free: usize) -> Matrix6<f64> {
    let n = n_free;
    let mut k = Matrix6::from_fn(|r, c| full.get(n + r, n + c));
    for c in 0..6 {
        let mut x: Vec<f64> = (0..n).map(|i| full.get(i, n + c)).collect();
        free_factor.solve(&mut x);
        for r in 0..6 {
            let kmi_x: f64 = (0..n).map(|i| full.get(n + r, i) * x[i]).sum();
            k[(r, c)] -= kmi_x;
        }
    }
    0.5 * (k + k.transpose())
}

/// The free DOF's block of a tangent assembled with the master (the
/// costly part is the assembly; the master's rows only follow the free ones,
/// so one assembly serves both).
pub(crate) fn free_block(st: &Structure, full: &ProfileMatrix) -> ProfileMatrix {
    let mut kii = ProfileMatrix::new(st.profile.clone());
    for (i, &first) in st.profile.iter().enumerate() {
        for j in first..=i {
            kii.add(i, j, full.get(i, j));
        }
    }
    kii
}

/// Condensed tangent at state `s` (one assembly with the master; its free
/// block factorised).
pub fn condensed_tangent(st: &Structure, s: &State) -> Result<Matrix6<f64>, String> {
    let full = newton::assemble(st, s, true, true)
        .tangent
        .expect("asked for");
    let mut kii = free_block(st, &full);
    kii.factor()
        .map_err(|z| format!("singular tangent (pivot {} = {:e})", z.row, z.value))?;
    Ok(condense(&full, &kii, st.n_free))
}

/// `(K(PULL_M) - K(0)) / PULL_M` [N/m per m]: the tangent's secant rate along
/// a pure pull of the top (its other five DOF held), Newton from the linear
/// solution `axial_unit` (free DOF of a unit pull).
pub fn secant_rate(
    st: &Structure,
    axial_unit: &[f64],
    k_rest: &Matrix6<f64>,
) -> Result<Matrix6<f64>, String> {
    let rest = st.rest_state();
    let mut s = rest.clone();
    for (i, k) in st.kind.iter().enumerate() {
        if let NodeKind::Free(r) = *k {
            let u = &axial_unit[r..r + 6];
            s.x[i] += PULL_M * Vector3::new(u[0], u[1], u[2]);
            s.r[i] = exp_spin(&(PULL_M * Vector3::new(u[3], u[4], u[5]))) * s.r[i];
        }
    }
    let mut top = rest.top;
    top.translation.vector.z += PULL_M;
    st.set_top(&mut s, &top);
    // a pulled lattice is stable: plain Newton from the linear guess, no
    // search for unstable modes (the chord iteration with the rest factor
    // diverges: the soft modes stiffen several times over under the pull);
    // from rest in steps if the guess is too far off (a cut lattice's free
    // members turn a long way)
    let opts = NewtonOptions {
        tol_n: TOL_N,
        ..NewtonOptions::default()
    };
    let mut stats = newton::SolveStats::default();
    if newton::newton(st, &mut s, &opts, &mut stats).is_err() {
        s = rest.clone();
        let stepped = NewtonOptions {
            first_step: 0.25,
            ..opts
        };
        newton::solve_to(st, &mut s, &top, 0.0, &stepped).map_err(|f| {
            format!(
                "the {:.0} mm pull found no equilibrium ({:.0}% of the way): {}",
                PULL_M * 1e3,
                f.reached * 100.0,
                f.reason
            )
        })?;
    }
    let rate = (condensed_tangent(st, &s)? - k_rest) / PULL_M;
    // a NaN here would reach every pulled pose's wrench silently
    if rate.iter().all(|v| v.is_finite()) {
        Ok(rate)
    } else {
        Err(format!(
            "the tangent at the {:.0} mm pull is not finite",
            PULL_M * 1e3
        ))
    }
}
