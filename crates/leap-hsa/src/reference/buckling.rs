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
//! formula. The weakest mode is found by Lanczos iteration on the sparse
//! (profile) tangents, cheap enough for the production model to take its
//! buckling load from here at every lattice it builds.

use nalgebra::{DMatrix, Matrix6, Vector6};

use super::corotational::{EndState, Vector12};
use super::newton;
use super::post_buckling;
use super::profile::ProfileMatrix;
use super::pull;
use super::structure::{NodeKind, Structure, StructureOptions};
use super::ReferenceSolver;
use crate::frame;
use crate::lattice::Lattice;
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
    /// The condensed stiffness's growth with the axial tension, `dK/dP`
    /// [K's units per N]: the secant of the tangent between rest and a pull
    /// of [`pull::PULL_M`] (the reference's own nonlinear equilibrium there),
    /// per newton of the pull's linear axial load.
    pub pull_stiffening_per_n: Matrix6<f64>,
    /// A stable buckled equilibrium: its shortening [m] (the first of
    /// [`post_buckling::BUCKLED_SHORTENINGS_M`] reached) and base wrench
    /// (structure frame, about the base origin); `None` where no guess from
    /// the mode reached one ([`post_buckling::buckled_wrench`]).
    pub buckled: Option<(f64, Vector6<f64>)>,
    /// The same branch followed on to
    /// [`post_buckling::DEEP_SHORTENING_M`]: shortening [m] and base wrench;
    /// `None` where there is no first point or a step found no stable
    /// equilibrium.
    pub deep_buckled: Option<(f64, Vector6<f64>)>,
}

impl ReferenceSolver {
    /// Buckling of the lattice at rest under axial compression, top clamped.
    pub fn buckling(&self) -> Result<Buckling, HsaError> {
        buckling_of(self.structure(), |what| self.error(what))
    }
}

/// Lanczos steps at most; the weakest mode converges in a few dozen (the
/// next modes lie at twice the load or more), the cap only bounds the work.
const LANCZOS_MAX_STEPS: usize = 200;
/// Converged when the Ritz residual is below this fraction of the eigenvalue.
const LANCZOS_TOL: f64 = 1e-10;

/// `(K0 + lambda K_sigma) phi = 0` at the rest state, in profile storage.
pub(crate) struct Eigenproblem {
    /// Rest tangent of the free DOF (as assembled).
    pub k0: ProfileMatrix,
    /// The same, factorised (LDL^T, positive definite).
    k0_factor: ProfileMatrix,
    /// Stress stiffness of the unit axial compression's member forces.
    pub ks: ProfileMatrix,
    /// Compressive axial load of the unit compression [N per m].
    pub p1: f64,
    /// Free DOF of the linear solution for a unit pull of the top (its
    /// other DOF held): the first guess of [`pull::secant_rate`].
    pub axial_unit: Vec<f64>,
    /// Condensed stiffness of the top master at rest.
    pub k_rest: Matrix6<f64>,
}

impl Eigenproblem {
    pub(crate) fn at_rest(
        st: &Structure,
        err: &impl Fn(String) -> HsaError,
    ) -> Result<Self, HsaError> {
        let rest = st.rest_state();
        let n = st.n_free;
        let full = newton::assemble(st, &rest, true, true)
            .tangent
            .expect("asked for");
        let k0 = pull::free_block(st, &full);
        let mut k0_factor = k0.clone();
        match k0_factor.factor() {
            Ok(0) => {}
            Ok(neg) => {
                return Err(err(format!(
                    "the rest tangent is not positive definite ({neg} negative pivots)"
                )))
            }
            Err(z) => {
                return Err(err(format!(
                    "the rest tangent is singular (pivot {} = {:e})",
                    z.row, z.value
                )))
            }
        }
        // unit axial compression of the top, its other DOF held
        let delta = Vector6::new(0.0, 0.0, -1.0, 0.0, 0.0, 0.0);
        let mut ui: Vec<f64> = (0..n)
            .map(|r| -(0..6).map(|c| full.get(r, n + c) * delta[c]).sum::<f64>())
            .collect();
        k0_factor.solve(&mut ui);
        // axial force of the unit solution: the condensed stiffness times delta
        let load_z = (0..6)
            .map(|c| full.get(n + 2, n + c) * delta[c])
            .sum::<f64>()
            + (0..n).map(|r| full.get(r, n + 2) * ui[r]).sum::<f64>();
        let p1 = -load_z;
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
        let mut ks = ProfileMatrix::new(st.profile.clone());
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
                            // lower triangle only: (i, j) and (j, i) are one entry
                            if ra + r >= rb + c {
                                ks.add(ra + r, rb + c, kg[(6 * bi + r, 6 * bj + c)]);
                            }
                        }
                    }
                }
            }
        }
        let k_rest = pull::condense(&full, &k0_factor, n);
        Ok(Eigenproblem {
            k0,
            k0_factor,
            ks,
            p1,
            axial_unit: ui.iter().map(|v| -v).collect(),
            k_rest,
        })
    }

    /// Largest `mu` of `-K_sigma phi = mu K0 phi` (so `lambda = 1 / mu` is
    /// the smallest positive load factor) and its mode, by Lanczos in the
    /// `K0` inner product with full reorthogonalisation: only products with
    /// the two tangents and solves with the sparse factor of `K0`, where the
    /// dense eigenproblem of a few hundred DOF cost about 0.2 s per lattice.
    pub(crate) fn weakest_mode(&self) -> Result<(f64, Vec<f64>), String> {
        let n = self.k0.dim();
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
        let axpy = |y: &mut [f64], a: f64, x: &[f64]| {
            y.iter_mut().zip(x).for_each(|(yi, xi)| *yi += a * xi);
        };
        // a start with no symmetry of the lattice (a symmetric start could
        // be orthogonal to the weakest mode); deterministic
        let v: Vec<f64> = (0..n)
            .map(|i| {
                let h = (i as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
                (h >> 11) as f64 / (1u64 << 53) as f64 - 0.5
            })
            .collect();
        let bv = self.k0.mul_vec(&v);
        let norm = dot(&v, &bv).sqrt();
        let mut q: Vec<Vec<f64>> = vec![v.iter().map(|x| x / norm).collect()];
        let mut bq: Vec<Vec<f64>> = vec![bv.iter().map(|x| x / norm).collect()];
        let (mut alpha, mut beta) = (Vec::<f64>::new(), Vec::<f64>::new());
        let steps = LANCZOS_MAX_STEPS.min(n);
        for j in 0..steps {
            let mq: Vec<f64> = self.ks.mul_vec(&q[j]).into_iter().map(|x| -x).collect();
            let a = dot(&q[j], &mq);
            let mut w = mq;
            self.k0_factor.solve(&mut w);
            axpy(&mut w, -a, &q[j]);
            if j > 0 {
                axpy(&mut w, -beta[j - 1], &q[j - 1]);
            }
            for _ in 0..2 {
                for i in 0..=j {
                    let c = dot(&bq[i], &w);
                    axpy(&mut w, -c, &q[i]);
                }
            }
            let bw = self.k0.mul_vec(&w);
            let b = dot(&w, &bw).max(0.0).sqrt();
            alpha.push(a);
            let m = j + 1;
            let t = DMatrix::from_fn(m, m, |r, c| {
                if r == c {
                    alpha[r]
                } else if r == c + 1 {
                    beta[c]
                } else if c == r + 1 {
                    beta[r]
                } else {
                    0.0
                }
            });
            let eig = t.symmetric_eigen();
            let (imax, theta) = eig.eigenvalues.iter().enumerate().fold(
                (0, f64::NEG_INFINITY),
                |(bi, bv), (i, &v)| {
                    if v > bv {
                        (i, v)
                    } else {
                        (bi, bv)
                    }
                },
            );
            let s = eig.eigenvectors.column(imax);
            let residual = b * s[m - 1].abs();
            let done = residual <= LANCZOS_TOL * theta.abs() || b <= 1e-300 || m == steps;
            if done {
                if residual > 1e-6 * theta.abs() {
                    return Err(format!(
                        "the buckling eigenproblem did not converge in {m} Lanczos steps \
                         (residual {residual:e} of {theta:e})"
                    ));
                }
                let mut phi = vec![0.0; n];
                for i in 0..m {
                    axpy(&mut phi, s[i], &q[i]);
                }
                return Ok((theta, phi));
            }
            beta.push(b);
            q.push(w.iter().map(|x| x / b).collect());
            bq.push(bw.iter().map(|x| x / b).collect());
        }
        Err("the buckling eigenproblem has no DOF".into())
    }
}

fn buckling_of(st: &Structure, err: impl Fn(String) -> HsaError) -> Result<Buckling, HsaError> {
    let problem = Eigenproblem::at_rest(st, &err)?;
    let (mu, phi) = problem.weakest_mode().map_err(&err)?;
    finish(st, &problem, mu, &phi, &err)
}

/// The load and the shape of the mode from `mu` and its eigenvector.
pub(crate) fn finish(
    st: &Structure,
    problem: &Eigenproblem,
    mu: f64,
    phi: &[f64],
    err: &impl Fn(String) -> HsaError,
) -> Result<Buckling, HsaError> {
    if mu.is_nan() || mu <= 0.0 {
        return Err(err(
            "no compressive buckling mode (no positive eigenvalue)".into()
        ));
    }
    let lambda = 1.0 / mu;
    let pull_stiffening_per_n =
        pull::secant_rate(st, &problem.axial_unit, &problem.k_rest).map_err(err)? / problem.p1;
    let branch = post_buckling::buckled_wrench(st, problem, phi, lambda).ok();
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
        critical_load_n: lambda * problem.p1,
        critical_shortening_m: lambda,
        mode_peak_height: z_best / st.top_master.z,
        pull_stiffening_per_n,
        buckled: branch.map(|b| b.first),
        deep_buckled: branch.and_then(|b| b.deep),
    })
}

/// The same eigenproblem solved densely (a test's independent check of the
/// Lanczos solve): Cholesky of `K0`, the standard symmetric problem, all
/// eigenvalues.
#[cfg(test)]
pub(crate) fn buckling_dense_of(st: &Structure) -> Result<Buckling, HsaError> {
    let err = |what: String| HsaError::NoEquilibrium {
        damage: "test structure".into(),
        what,
    };
    let p = Eigenproblem::at_rest(st, &err)?;
    let n = p.k0.dim();
    let k0 = DMatrix::from_fn(n, n, |r, c| p.k0.get(r, c));
    let ks = DMatrix::from_fn(n, n, |r, c| p.ks.get(r, c));
    let chol = k0
        .cholesky()
        .ok_or_else(|| err("not positive definite".into()))?;
    let linv = chol
        .l()
        .solve_lower_triangular(&DMatrix::identity(n, n))
        .ok_or_else(|| err("singular factor".into()))?;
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
    let phi = linv.transpose() * eig.eigenvectors.column(imax);
    finish(st, &p, mu, phi.as_slice(), &err)
}

/// Buckling of a lattice at rest, top clamped (the production model's
/// buckling load at each twist it rebuilds the lattice at).
pub fn buckling_of_lattice(lat: &Lattice, damage: &str) -> Result<Buckling, HsaError> {
    let st = Structure::of_lattice(lat, &StructureOptions::default());
    buckling_of(&st, |what| HsaError::NoEquilibrium {
        damage: damage.to_string(),
        what: format!("buckling of the lattice at rest: {what}"),
    })
}

/// Buckling of any clamped-clamped structure (tests: Euler columns).
pub fn buckling_of_structure(st: &Structure) -> Result<Buckling, HsaError> {
    buckling_of(st, |what| HsaError::NoEquilibrium {
        damage: "test structure".into(),
        what,
    })
}
