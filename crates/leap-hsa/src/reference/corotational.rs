//! Corotational 3-D beam element (Battini-Pacoste frame, Crisfield's
//! shallow-arch local strain).
//!
//! The element's rigid motion is carried by a frame that follows the chord
//! (`e1`) and the mean of the two end triads (`e2`, `e3`); what is left, the
//! local deformation `d = [l - l0, theta_a, theta_b]`, stays small even when
//! the lattice twists a full turn, so a linear local law on it is accurate.
//! The local law is frame.rs's Euler-Bernoulli beam (the same section code:
//! its constants are read off [`crate::frame::beam_local`]), plus the
//! shallow-arch axial strain `eps = (l - l0)/l0 + sum (2 ta^2 - ta tb + 2 tb^2)/30`
//! over both bending planes. That term couples the axial force to bending and
//! gives the consistent geometric stiffness (the 6/5 of a column), so one
//! element per link buckles at the right load.
//!
//! Global DOF per node are the translation and a *spatial spin*
//! (`R <- exp(w) R`); their work conjugates are the force and the global
//! moment. The map from them to `d` (`B`, 7x12) is differentiated
//! numerically (central differences of the exact kinematics, step 1e-6: error
//! about 1e-10 relative), and the geometric part of the tangent,
//! `sum_i f_i d''_i`, is the numerical Hessian of the scalar `f . d` with `f`
//! held (step 1e-4: about 1e-8 relative). At equilibrium this symmetric
//! tangent is the consistent one (the skew part of a spin tangent is the
//! moment residual, zero there).

use nalgebra::{Matrix3, Rotation3, SMatrix, SVector, Vector3};

use crate::frame;
use crate::lattice::Section;

pub type Vector7 = SVector<f64, 7>;
pub type Vector12 = SVector<f64, 12>;
pub type Matrix7 = SMatrix<f64, 7, 7>;
pub type Matrix7x12 = SMatrix<f64, 7, 12>;
pub type Matrix12 = SMatrix<f64, 12, 12>;

/// Axial, torsional and the two bending rigidities of a section.
#[derive(Clone, Copy, Debug)]
pub struct BeamProps {
    /// E A [N].
    pub ea: f64,
    /// G J [N m^2].
    pub gj: f64,
    /// E I_y: bending about local y (deflection along local z) [N m^2].
    pub ei_y: f64,
    /// E I_z: bending about local z (deflection along local y) [N m^2].
    pub ei_z: f64,
}

impl BeamProps {
    /// The rigidities frame.rs uses for `sec`, read off its element matrix so
    /// that both models share one section law.
    pub fn of(sec: &Section) -> BeamProps {
        let l = 1.0;
        let k = frame::beam_local(sec, l);
        BeamProps {
            ea: k[(0, 0)] * l,
            gj: k[(3, 3)] * l,
            ei_y: k[(4, 4)] * l / 4.0,
            ei_z: k[(5, 5)] * l / 4.0,
        }
    }
}

/// One corotational beam between nodes `a` and `b`.
#[derive(Clone, Copy, Debug)]
pub struct CoElement {
    pub a: usize,
    pub b: usize,
    /// Rest length [m].
    pub l0: f64,
    /// Local axes at rest as columns (x along the member, y radial).
    pub e0: Matrix3<f64>,
    pub props: BeamProps,
}

/// Positions and rotations (from rest) of an element's two nodes.
#[derive(Clone, Copy, Debug)]
pub struct EndState {
    pub xa: Vector3<f64>,
    pub xb: Vector3<f64>,
    pub ra: Matrix3<f64>,
    pub rb: Matrix3<f64>,
}

/// Rotation matrix of a spin vector.
pub fn exp_spin(w: &Vector3<f64>) -> Matrix3<f64> {
    *Rotation3::new(*w).matrix()
}

/// Rotation vector of a rotation matrix (angle below pi), from its skew part
/// and trace with `atan2`: exact to round-off at small angles, where the
/// `acos` of the trace loses half the digits the numerical `B` needs.
fn log_rot(m: &Matrix3<f64>) -> Vector3<f64> {
    let v = 0.5
        * Vector3::new(
            m[(2, 1)] - m[(1, 2)],
            m[(0, 2)] - m[(2, 0)],
            m[(1, 0)] - m[(0, 1)],
        );
    let s = v.norm();
    let c = 0.5 * (m.trace() - 1.0);
    let angle = s.atan2(c);
    if s < 1e-300 {
        v
    } else {
        v * (angle / s)
    }
}

impl EndState {
    /// This state moved by `du` (12: translation, spin of a; then of b).
    fn perturbed(&self, du: &Vector12) -> EndState {
        let v = |i: usize| Vector3::new(du[i], du[i + 1], du[i + 2]);
        EndState {
            xa: self.xa + v(0),
            ra: exp_spin(&v(3)) * self.ra,
            xb: self.xb + v(6),
            rb: exp_spin(&v(9)) * self.rb,
        }
    }
}

impl CoElement {
    /// Local deformation `[l - l0, theta_a (3), theta_b (3)]`, local axes.
    pub fn local_deformation(&self, s: &EndState) -> Vector7 {
        let d = s.xb - s.xa;
        let l = d.norm();
        let e1 = d / l;
        let y0 = self.e0.column(1).into_owned();
        let q = 0.5 * (s.ra * y0 + s.rb * y0);
        let e3 = e1.cross(&q).normalize();
        let e2 = e3.cross(&e1);
        let e = Matrix3::from_columns(&[e1, e2, e3]);
        let ta = log_rot(&(e.transpose() * s.ra * self.e0));
        let tb = log_rot(&(e.transpose() * s.rb * self.e0));
        Vector7::from_column_slice(&[l - self.l0, ta.x, ta.y, ta.z, tb.x, tb.y, tb.z])
    }

    /// Steps of the numerical derivatives per DOF: translations scaled by
    /// the element length, spins in radians.
    fn steps(&self, h: f64) -> [f64; 12] {
        let mut s = [h; 12];
        for blk in [0usize, 6] {
            for c in 0..3 {
                s[blk + c] = h * self.l0;
            }
        }
        s
    }

    /// `B = d(d)/d(q)` at `s`, by central differences.
    pub fn b_matrix(&self, s: &EndState) -> Matrix7x12 {
        let steps = self.steps(1e-6);
        let mut b = Matrix7x12::zeros();
        for (j, &h) in steps.iter().enumerate() {
            let mut du = Vector12::zeros();
            du[j] = h;
            let p = self.local_deformation(&s.perturbed(&du));
            let m = self.local_deformation(&s.perturbed(&(-du)));
            b.set_column(j, &((p - m) / (2.0 * h)));
        }
        b
    }

    /// Local forces and local tangent of the local deformation `d`
    /// (energy of the linear beam plus the shallow-arch axial strain).
    pub fn local_law(&self, d: &Vector7) -> (Vector7, Matrix7) {
        let p = &self.props;
        let l0 = self.l0;
        // theta_y of a and b: indices 2, 5; theta_z: 3, 6
        let eps = d[0] / l0
            + (2.0 * d[2] * d[2] - d[2] * d[5] + 2.0 * d[5] * d[5]) / 30.0
            + (2.0 * d[3] * d[3] - d[3] * d[6] + 2.0 * d[6] * d[6]) / 30.0;
        let mut grad = Vector7::zeros();
        grad[0] = 1.0 / l0;
        grad[2] = (4.0 * d[2] - d[5]) / 30.0;
        grad[5] = (-d[2] + 4.0 * d[5]) / 30.0;
        grad[3] = (4.0 * d[3] - d[6]) / 30.0;
        grad[6] = (-d[3] + 4.0 * d[6]) / 30.0;
        let k_rot = self.rotational_stiffness();
        let n = p.ea * eps;
        let f = grad * (n * l0) + k_rot * d;
        let k = grad * grad.transpose() * (p.ea * l0) + arch_hessian() * (n * l0) + k_rot;
        (f, k)
    }

    /// Torsion and bending of the local rotations (linear beam).
    fn rotational_stiffness(&self) -> Matrix7 {
        let p = &self.props;
        let l0 = self.l0;
        let mut k = Matrix7::zeros();
        let gj = p.gj / l0;
        k[(1, 1)] = gj;
        k[(4, 4)] = gj;
        k[(1, 4)] = -gj;
        k[(4, 1)] = -gj;
        for (i, j, ei) in [(2usize, 5usize, p.ei_y), (3, 6, p.ei_z)] {
            let c = ei / l0;
            k[(i, i)] = 4.0 * c;
            k[(j, j)] = 4.0 * c;
            k[(i, j)] = 2.0 * c;
            k[(j, i)] = 2.0 * c;
        }
        k
    }

    /// Global force (12) of the element at `s` and, if asked, its tangent.
    pub fn force_and_tangent(&self, s: &EndState, tangent: bool) -> (Vector12, Option<Matrix12>) {
        let d = self.local_deformation(s);
        let b = self.b_matrix(s);
        let (fl, kl) = self.local_law(&d);
        let fg = b.transpose() * fl;
        if !tangent {
            return (fg, None);
        }
        let mut kt = b.transpose() * kl * b;
        if fl.iter().any(|v| *v != 0.0) {
            kt += self.hessian_of_work(s, &fl);
        }
        (fg, Some(0.5 * (kt + kt.transpose())))
    }

    /// Global force (12) and an approximate tangent: the material part
    /// `B^T k_local B` (with the shallow-arch term of the local law) and the
    /// axial force's string stiffness, without the rest of the stress part,
    /// whose second differences make the full tangent six times dearer.
    /// Iterations with it converge more slowly where the stresses matter,
    /// but to the same equilibrium (the residual is exact).
    pub fn force_and_material_tangent(&self, s: &EndState) -> (Vector12, Matrix12) {
        let d = self.local_deformation(s);
        let b = self.b_matrix(s);
        let (fl, kl) = self.local_law(&d);
        let mut kt = b.transpose() * kl * b;
        // the string stiffness of the axial force, N / l (I - e e^T) between
        // the ends' translations: the largest stress term where a cut leaves
        // members held sideways by their tension alone
        let chord = s.xb - s.xa;
        let l = chord.norm();
        let e = chord / l;
        let ks = (Matrix3::identity() - e * e.transpose()) * (fl[0] / l);
        for (i, j, sign) in [
            (0usize, 0usize, 1.0),
            (6, 6, 1.0),
            (0, 6, -1.0),
            (6, 0, -1.0),
        ] {
            let mut blk = kt.fixed_view_mut::<3, 3>(i, j);
            blk += ks * sign;
        }
        (b.transpose() * fl, 0.5 * (kt + kt.transpose()))
    }

    /// The stress part of the tangent for local forces `fl` held fixed:
    /// the shallow-arch term `N l0 eps''` through `B`, plus `sum f_i d''_i`.
    /// At the rest state with `fl` from a linear pre-buckling solution this
    /// is the geometric stiffness of the buckling eigenproblem.
    pub fn geometric_stiffness(&self, s: &EndState, fl: &Vector7) -> Matrix12 {
        let b = self.b_matrix(s);
        // at the rest state fl[0] carries the axial force N (grad eps = 1/l0)
        let n = fl[0];
        let kg = b.transpose() * (arch_hessian() * (n * self.l0)) * b + self.hessian_of_work(s, fl);
        0.5 * (kg + kg.transpose())
    }

    /// Hessian of `fl . d(q)` at `s` by central second differences.
    fn hessian_of_work(&self, s: &EndState, fl: &Vector7) -> Matrix12 {
        let steps = self.steps(1e-4);
        let phi = |du: &Vector12| fl.dot(&self.local_deformation(&s.perturbed(du)));
        let f0 = phi(&Vector12::zeros());
        let mut plus = [0.0; 12];
        let mut minus = [0.0; 12];
        let mut h = Matrix12::zeros();
        for j in 0..12 {
            let mut du = Vector12::zeros();
            du[j] = steps[j];
            plus[j] = phi(&du);
            minus[j] = phi(&(-du));
            h[(j, j)] = (plus[j] - 2.0 * f0 + minus[j]) / (steps[j] * steps[j]);
        }
        for j in 0..12 {
            for k in (j + 1)..12 {
                let mut du = Vector12::zeros();
                du[j] = steps[j];
                du[k] = steps[k];
                let pp = phi(&du);
                let mm = phi(&(-du));
                // f(+,+) + f(-,-) - f(+j) - f(-j) - f(+k) - f(-k) + 2 f0 = 2 h_jk hj hk
                let v = (pp + mm - plus[j] - minus[j] - plus[k] - minus[k] + 2.0 * f0)
                    / (2.0 * steps[j] * steps[k]);
                h[(j, k)] = v;
                h[(k, j)] = v;
            }
        }
        h
    }
}

/// Second derivative of the shallow-arch strain in the local rotations.
fn arch_hessian() -> Matrix7 {
    let mut h = Matrix7::zeros();
    for (i, j) in [(2usize, 5usize), (3, 6)] {
        h[(i, i)] = 4.0 / 30.0;
        h[(j, j)] = 4.0 / 30.0;
        h[(i, j)] = -1.0 / 30.0;
        h[(j, i)] = -1.0 / 30.0;
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    fn element() -> CoElement {
        let sec = Section {
            depth: 2.0e-3,
            width: 1.5e-3,
            modulus: 3.0e7,
        };
        CoElement {
            a: 0,
            b: 1,
            l0: 8.0e-3,
            e0: Matrix3::identity(),
            props: BeamProps::of(&sec),
        }
    }

    fn rest(el: &CoElement) -> EndState {
        EndState {
            xa: Vector3::zeros(),
            xb: Vector3::new(el.l0, 0.0, 0.0),
            ra: Matrix3::identity(),
            rb: Matrix3::identity(),
        }
    }

    #[test]
    fn at_rest_the_tangent_is_the_linear_beam_of_frame_rs() {
        let el = element();
        let sec = Section {
            depth: 2.0e-3,
            width: 1.5e-3,
            modulus: 3.0e7,
        };
        let (_, k) = el.force_and_tangent(&rest(&el), true);
        // frame.rs: y radial = depth; with e0 = identity the local axes are global
        let kf = frame::beam_local(&sec, el.l0);
        let err = (k.unwrap() - kf).norm() / kf.norm();
        assert!(err < 1e-8, "relative difference {err:e}");
    }

    #[test]
    fn a_rigid_motion_strains_nothing() {
        let el = element();
        let s = rest(&el);
        let rot = exp_spin(&Vector3::new(0.7, -1.9, 2.4));
        let t = Vector3::new(0.01, -0.02, 0.03);
        let moved = EndState {
            xa: rot * s.xa + t,
            xb: rot * s.xb + t,
            ra: rot,
            rb: rot,
        };
        let d = el.local_deformation(&moved);
        assert!(d.norm() < 1e-12, "{d}");
    }

    #[test]
    fn the_tangent_is_the_derivative_of_the_force_away_from_rest() {
        let el = element();
        let s = rest(&el).perturbed(&Vector12::from_column_slice(&[
            1e-4, 2e-4, -1e-4, 0.05, -0.1, 0.2, 1e-4, -3e-4, 2e-4, -0.2, 0.1, 0.05,
        ]));
        let (_, k) = el.force_and_tangent(&s, true);
        let k = k.unwrap();
        let h = 1e-7;
        let mut kfd = Matrix12::zeros();
        for j in 0..12 {
            let mut du = Vector12::zeros();
            du[j] = if j % 6 < 3 { h * el.l0 } else { h };
            let (fp, _) = el.force_and_tangent(&s.perturbed(&du), false);
            let (fm, _) = el.force_and_tangent(&s.perturbed(&(-du)), false);
            kfd.set_column(j, &((fp - fm) / (2.0 * du[j])));
        }
        // compare the symmetric parts (the skew part is the moment residual)
        let kfd = 0.5 * (kfd + kfd.transpose());
        let err = (k - kfd).norm() / k.norm();
        assert!(err < 1e-4, "relative difference {err:e}");
    }
}
