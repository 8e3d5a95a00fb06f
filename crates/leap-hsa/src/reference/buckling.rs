//! Buckling load of the lattice from the linearised eigenproblem
//! `(K0 + lambda K_sigma) phi = 0` at the rest state.
//!
//! `K_sigma` is the stress part of the corotational tangent (shallow-arch
//! term and `sum f_i d''_i`) for the member forces of a linear solution with
//! the top pushed down by a unit axial displacement, its other five DOF held
//! (both caps clamped: the recordings prescribe the top's whole pose). The
//! smallest positive `lambda` times the axial force of that unit solution is
//! the critical load. Every member's own stress enters, so a cut or a burn
//! changes the mode and the load through the structure, not through a
//! formula. The problem is small (a few hundred DOF), so it is reduced to a
//! standard symmetric one with the Cholesky factor of `K0` and solved densely.

use nalgebra::{DMatrix, Vector6};

use super::corotational::{EndState, Vector12};
use super::newton;
use super::structure::{NodeKind, Structure};
use super::ReferenceSolver;
use crate::frame;
use crate::spec::HsaError;

/// The weakest mode of a lattice under axial compression.
#[derive(Clone, Copy, Debug)]
pub struct Buckling {
    /// Compressive axial load at which the weakest mode appears [N].
    pub critical_load_n: f64,
    /// Axial compression of the top at that load [m].
    pub critical_shortening_m: f64,
    /// Largest translation of the mode at each height, as the fraction of
    /// the height where it peaks (0 base, 1 top).
    pub mode_peak_height: f64,
}

impl ReferenceSolver {
    /// Buckling of the lattice at rest under axial compression, top clamped.
    pub fn buckling(&self) -> Result<Buckling, HsaError> {
        buckling_of(self.structure(), |what| self.error(what))
    }
}

fn buckling_of(st: &Structure, err: impl Fn(String) -> HsaError) -> Result<Buckling, HsaError> {
    let rest = st.rest_state();
    let n = st.n_free;
    let full = newton::assemble(st, &rest, true, true)
        .tangent
        .expect("asked for");
    let k0 = DMatrix::from_fn(n, n, |r, c| full.get(r, c));
    let chol = k0
        .clone()
        .cholesky()
        .ok_or_else(|| err("the rest tangent is not positive definite".into()))?;
    // unit axial compression of the top, its other DOF held
    let delta = Vector6::new(0.0, 0.0, -1.0, 0.0, 0.0, 0.0);
    let kim = DMatrix::from_fn(n, 6, |r, c| full.get(r, n + c));
    let rhs = -(&kim * nalgebra::DVector::from_column_slice(delta.as_slice()));
    let ui = chol.solve(&rhs);
    // axial force of the unit solution: the condensed stiffness times delta
    let kmm = DMatrix::from_fn(6, 6, |r, c| full.get(n + r, n + c));
    let dv = nalgebra::DVector::from_column_slice(delta.as_slice());
    let load_on_top = &kmm * &dv + kim.transpose() * &ui;
    let p1 = -load_on_top[2];
    if p1.is_nan() || p1 <= 0.0 {
        return Err(err(format!(
            "a unit axial compression gives a non-compressive load {p1:e} N/m"
        )));
    }
    let node_u = |i: usize| -> Vector6<f64> {
        match st.kind[i] {
            NodeKind::Free(r) => Vector6::from_iterator((0..6).map(|c| ui[r + c])),
            NodeKind::Top => frame::rigid_link(&(st.x0[i] - st.top_master)) * delta,
            _ => Vector6::zeros(),
        }
    };
    let mut ks = DMatrix::<f64>::zeros(n, n);
    for el in &st.elements {
        let es = EndState {
            xa: rest.x[el.a],
            xb: rest.x[el.b],
            ra: rest.r[el.a],
            rb: rest.r[el.b],
        };
        let mut ue = Vector12::zeros();
        ue.fixed_rows_mut::<6>(0).copy_from(&node_u(el.a));
        ue.fixed_rows_mut::<6>(6).copy_from(&node_u(el.b));
        let d = el.b_matrix(&es) * ue;
        let (_, kl) = el.local_law(&nalgebra::SVector::<f64, 7>::zeros());
        let fl = kl * d;
        let kg = el.geometric_stiffness(&es, &fl);
        for (bi, na) in [el.a, el.b].into_iter().enumerate() {
            let NodeKind::Free(ra) = st.kind[na] else {
                continue;
            };
            for (bj, nb) in [el.a, el.b].into_iter().enumerate() {
                let NodeKind::Free(rb) = st.kind[nb] else {
                    continue;
                };
                for r in 0..6 {
                    for c in 0..6 {
                        ks[(ra + r, rb + c)] += kg[(6 * bi + r, 6 * bj + c)];
                    }
                }
            }
        }
    }
    // (K0 + lambda Ks) phi = 0  <=>  L^-1 (-Ks) L^-T y = (1/lambda) y
    let l = chol.l();
    let linv = l
        .clone()
        .solve_lower_triangular(&DMatrix::identity(n, n))
        .ok_or_else(|| err("the Cholesky factor of the rest tangent is singular".into()))?;
    let c = &linv * (-&ks) * linv.transpose();
    let c = 0.5 * (&c + c.transpose());
    let eig = c.symmetric_eigen();
    let (imax, mu) =
        eig.eigenvalues
            .iter()
            .enumerate()
            .fold((0, f64::NEG_INFINITY), |(bi, bv), (i, &v)| {
                if v > bv {
                    (i, v)
                } else {
                    (bi, bv)
                }
            });
    if mu.is_nan() || mu <= 0.0 {
        return Err(err(
            "no compressive buckling mode (no positive eigenvalue)".into()
        ));
    }
    let lambda = 1.0 / mu;
    let y = eig.eigenvectors.column(imax).into_owned();
    let phi = linv.transpose() * y;
    // where the mode's translations peak
    let (mut best, mut z_best) = (0.0, 0.0);
    for (i, k) in st.kind.iter().enumerate() {
        if let NodeKind::Free(r) = *k {
            let t = (phi[r].powi(2) + phi[r + 1].powi(2) + phi[r + 2].powi(2)).sqrt();
            if t > best {
                best = t;
                z_best = st.x0[i].z;
            }
        }
    }
    Ok(Buckling {
        critical_load_n: lambda * p1,
        critical_shortening_m: lambda,
        mode_peak_height: z_best / st.top_master.z,
    })
}

/// Buckling of any clamped-clamped structure (tests: Euler columns).
pub fn buckling_of_structure(st: &Structure) -> Result<Buckling, HsaError> {
    buckling_of(st, |what| HsaError::NoEquilibrium {
        damage: "test structure".into(),
        what,
    })
}
