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
//! moment. The map from them to `d` (`B`, 7x12) is closed-form: the chord's
//! length and direction, the frame's spin `w_E = G dq` (its components
//! across the chord from the chord's turn, along it from the mean end
//! vector's), and each end's local rotation through the inverse of SO(3)'s
//! left Jacobian. The geometric part of the tangent, `sum_i f_i d''_i`, is
//! the Jacobian of the closed-form gradient `B^T f` with `f` held, by central
//! differences (step 1e-5: about 1e-10 relative; nine directions, since `d`
//! does not see a common translation). The reference solves of every model
//! build spend their time here, so an earlier version's finite differences
//! of `d` itself (181 evaluations per tangent, against 19 now) made the
//! builds several times slower. At equilibrium this symmetric tangent is the
//! consistent one (the skew part of a spin tangent is the moment residual,
//! zero there).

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

/// Rotation vector of a rotation matrix (angle below pi) and its angle, from
/// its skew part and trace with `atan2`: exact to round-off at small angles,
/// where the `acos` of the trace loses half the digits.
fn log_rot_with_angle(m: &Matrix3<f64>) -> (Vector3<f64>, f64) {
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
        (v, angle)
    } else {
        (v * (angle / s), angle)
    }
}

/// The coefficient `a` of `J^-1(t) = I - [t]x / 2 + a [t]x^2`, the inverse
/// of SO(3)'s left Jacobian: `1/t^2 - (1 + cos t) / (2 t sin t)`, summed from
/// its series below 0.1 rad where the closed form cancels (the series'
/// next term is 2e-16 relative there, the closed form's rounding 1e-13).
fn inverse_jacobian_coefficient(angle: f64) -> f64 {
    let t2 = angle * angle;
    if angle.abs() < 0.1 {
        1.0 / 12.0 + t2 * (1.0 / 720.0 + t2 * (1.0 / 30240.0 + t2 / 1209600.0))
    } else {
        1.0 / t2 - (1.0 + angle.cos()) / (2.0 * angle * angle.sin())
    }
}

/// `J^-1(t)` (see [`inverse_jacobian_coefficient`]).
fn inverse_jacobian(t: &Vector3<f64>, angle: f64) -> Matrix3<f64> {
    let k = t.cross_matrix();
    Matrix3::identity() - 0.5 * k + inverse_jacobian_coefficient(angle) * k * k
}

/// The corotational frame and the local rotations of one end state, with
/// what the closed-form derivatives need.
struct Kinematics {
    /// Chord length [m].
    l: f64,
    /// The frame's axes as columns: chord, mean end vector across it, their
    /// normal.
    e: Matrix3<f64>,
    /// The ends' rotated radial vectors `R y0`.
    qa: Vector3<f64>,
    qb: Vector3<f64>,
    /// `q . e1` and `|q - (q . e1) e1|` of the mean end vector `q`.
    q_along: f64,
    q_across: f64,
    /// Local rotations of the ends and their angles.
    ta: Vector3<f64>,
    tb: Vector3<f64>,
    angle_a: f64,
    angle_b: f64,
}

impl Kinematics {
    fn e1(&self) -> Vector3<f64> {
        self.e.column(0).into_owned()
    }

    fn e3(&self) -> Vector3<f64> {
        self.e.column(2).into_owned()
    }

    /// The frame's spin per unit generalised velocity, `w_E = G dq` (3x12).
    fn frame_spin(&self) -> SMatrix<f64, 3, 12> {
        let e1 = self.e1();
        let e3 = self.e3();
        let gc = e1.cross_matrix() / self.l
            - e1 * e3.transpose() * (self.q_along / (self.q_across * self.l));
        let mut g = SMatrix::<f64, 3, 12>::zeros();
        g.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-gc));
        g.fixed_view_mut::<3, 3>(0, 6).copy_from(&gc);
        let half = 0.5 / self.q_across;
        g.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&(e1 * self.qa.cross(&e3).transpose() * half));
        g.fixed_view_mut::<3, 3>(0, 9)
            .copy_from(&(e1 * self.qb.cross(&e3).transpose() * half));
        g
    }

    /// `B^T f` in the nine independent directions: the chord's change `c`
    /// (the gradient in `xb`, minus that in `xa`), then the spins of a and b.
    fn gradient9(&self, fl: &Vector7) -> SVector<f64, 9> {
        let e1 = self.e1();
        let e3 = self.e3();
        let ma = Vector3::new(fl[1], fl[2], fl[3]);
        let mb = Vector3::new(fl[4], fl[5], fl[6]);
        // J^-T m = m + t x m / 2 + a t x (t x m), as global moments
        let jt = |t: &Vector3<f64>, angle: f64, m: &Vector3<f64>| {
            let tm = t.cross(m);
            m + 0.5 * tm + inverse_jacobian_coefficient(angle) * t.cross(&tm)
        };
        let ga = self.e * jt(&self.ta, self.angle_a, &ma);
        let gb = self.e * jt(&self.tb, self.angle_b, &mb);
        let sum = ga + gb;
        let along = sum.dot(&e1) / self.q_across;
        let gc = e1 * fl[0] - sum.cross(&e1) / self.l + e3 * (along * self.q_along / self.l);
        let wa = ga - self.qa.cross(&e3) * (0.5 * along);
        let wb = gb - self.qb.cross(&e3) * (0.5 * along);
        SVector::<f64, 9>::from_iterator(gc.iter().chain(wa.iter()).chain(wb.iter()).copied())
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
        self.deformation_of(&self.kinematics(s))
    }

    fn deformation_of(&self, k: &Kinematics) -> Vector7 {
        let (ta, tb) = (k.ta, k.tb);
        Vector7::from_column_slice(&[k.l - self.l0, ta.x, ta.y, ta.z, tb.x, tb.y, tb.z])
    }

    fn kinematics(&self, s: &EndState) -> Kinematics {
        let d = s.xb - s.xa;
        let l = d.norm();
        let e1 = d / l;
        let y0 = self.e0.column(1).into_owned();
        let qa = s.ra * y0;
        let qb = s.rb * y0;
        let q = 0.5 * (qa + qb);
        let q_along = q.dot(&e1);
        let p = q - e1 * q_along;
        let q_across = p.norm();
        let e2 = p / q_across;
        let e3 = e1.cross(&e2);
        let e = Matrix3::from_columns(&[e1, e2, e3]);
        let (ta, angle_a) = log_rot_with_angle(&(e.transpose() * s.ra * self.e0));
        let (tb, angle_b) = log_rot_with_angle(&(e.transpose() * s.rb * self.e0));
        Kinematics {
            l,
            e,
            qa,
            qb,
            q_along,
            q_across,
            ta,
            tb,
            angle_a,
            angle_b,
        }
    }

    /// `B = d(d)/d(q)` at `s`, closed-form (module doc).
    pub fn b_matrix(&self, s: &EndState) -> Matrix7x12 {
        self.b_of(&self.kinematics(s))
    }

    fn b_of(&self, k: &Kinematics) -> Matrix7x12 {
        let e1 = k.e1();
        let mut b = Matrix7x12::zeros();
        b.fixed_view_mut::<1, 3>(0, 0).copy_from(&(-e1.transpose()));
        b.fixed_view_mut::<1, 3>(0, 6).copy_from(&e1.transpose());
        let g = k.frame_spin();
        for (row, spin_col, t, angle) in
            [(1usize, 3usize, &k.ta, k.angle_a), (4, 9, &k.tb, k.angle_b)]
        {
            let mut rel = -g;
            for i in 0..3 {
                rel[(i, spin_col + i)] += 1.0;
            }
            let rows = inverse_jacobian(t, angle) * k.e.transpose() * rel;
            b.fixed_view_mut::<3, 12>(row, 0).copy_from(&rows);
        }
        b
    }

    /// Steps of the numerical derivatives per DOF: translations scaled by
    /// the element length, spins in radians.
    #[cfg(test)]
    fn steps(&self, h: f64) -> [f64; 12] {
        let mut s = [h; 12];
        for blk in [0usize, 6] {
            for c in 0..3 {
                s[blk + c] = h * self.l0;
            }
        }
        s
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
        let k = self.kinematics(s);
        let b = self.b_of(&k);
        let (fl, kl) = self.local_law(&self.deformation_of(&k));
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
    /// whose 18 gradient evaluations make the full tangent several times dearer.
    /// Iterations with it converge more slowly where the stresses matter,
    /// but to the same equilibrium (the residual is exact).
    pub fn force_and_material_tangent(&self, s: &EndState) -> (Vector12, Matrix12) {
        let k = self.kinematics(s);
        let b = self.b_of(&k);
        let (fl, kl) = self.local_law(&self.deformation_of(&k));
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

    /// Hessian of `fl . d(q)` at `s` (symmetric part): central differences
    /// of the closed-form gradient `B^T fl` in the nine directions `d`
    /// sees. Differencing the gradient of the spin-perturbed state leaves
    /// out a skew term `[g]x / 2` in each end's spin block (the exponential
    /// map's second order), which the symmetric part does not see.
    fn hessian_of_work(&self, s: &EndState, fl: &Vector7) -> Matrix12 {
        const STEP: f64 = 1e-5;
        // direction j of the nine: chord change (moving b), spin of a, of b
        let mut h9 = SMatrix::<f64, 9, 9>::zeros();
        for j in 0..9 {
            let h = if j < 3 { STEP * self.l0 } else { STEP };
            let mut du = Vector12::zeros();
            du[if j < 3 {
                6 + j
            } else if j < 6 {
                j
            } else {
                3 + j
            }] = h;
            let gp = self.kinematics(&s.perturbed(&du)).gradient9(fl);
            let gm = self.kinematics(&s.perturbed(&(-du))).gradient9(fl);
            h9.set_column(j, &((gp - gm) / (2.0 * h)));
        }
        let h9 = 0.5 * (h9 + h9.transpose());
        // back to the twelve: xa enters as -c, xb as +c
        let map = |i: usize| -> (usize, f64) {
            match i {
                0..=2 => (i, -1.0),
                3..=5 => (i, 1.0),
                6..=8 => (i - 6, 1.0),
                _ => (i - 3, 1.0),
            }
        };
        let mut out = Matrix12::zeros();
        for r in 0..12 {
            let (r9, sr) = map(r);
            for c in 0..12 {
                let (c9, sc) = map(c);
                out[(r, c)] = sr * sc * h9[(r9, c9)];
            }
        }
        out
    }

    /// The previous finite-difference derivatives, kept as the tests'
    /// independent reference for the closed forms.
    #[cfg(test)]
    fn b_matrix_by_differences(&self, s: &EndState) -> Matrix7x12 {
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

    #[cfg(test)]
    fn hessian_of_work_by_second_differences(&self, s: &EndState, fl: &Vector7) -> Matrix12 {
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

    /// A state well away from rest: the chord stretched and turned, both
    /// ends spun by tenths of a radian, the local rotations several degrees.
    fn deformed(el: &CoElement) -> EndState {
        let tilt = EndState {
            ra: exp_spin(&Vector3::new(0.3, -0.8, 1.1)),
            rb: exp_spin(&Vector3::new(0.3, -0.8, 1.1)),
            ..rest(el)
        };
        tilt.perturbed(&Vector12::from_column_slice(&[
            1e-4, 2e-4, -1e-4, 0.05, -0.1, 0.2, 3e-4, -6e-4, 4e-4, -0.2, 0.1, 0.05,
        ]))
    }

    #[test]
    fn the_closed_form_b_matrix_is_the_derivative_of_the_deformation() {
        let el = element();
        for s in [rest(&el), deformed(&el)] {
            let b = el.b_matrix(&s);
            let bfd = el.b_matrix_by_differences(&s);
            let err = (b - bfd).norm() / bfd.norm();
            assert!(err < 1e-8, "relative difference {err:e}\n{b}\n{bfd}");
        }
    }

    #[test]
    fn the_stress_hessian_matches_second_differences_of_the_work() {
        let el = element();
        let fl = Vector7::from_column_slice(&[3.0, 0.02, -0.05, 0.04, -0.01, 0.03, -0.06]);
        for s in [rest(&el), deformed(&el)] {
            let h = el.hessian_of_work(&s, &fl);
            let hfd = el.hessian_of_work_by_second_differences(&s, &fl);
            let hfd = 0.5 * (hfd + hfd.transpose());
            let err = (h - hfd).norm() / hfd.norm();
            assert!(err < 1e-6, "relative difference {err:e}");
        }
    }

    #[test]
    fn the_inverse_jacobian_coefficient_is_continuous_where_its_series_ends() {
        // closed form and series at either side of 0.1 rad, and the
        // identity J^-1(t) J(t) = I with J from its own closed form
        let below = inverse_jacobian_coefficient(0.1 - 1e-12);
        let above = inverse_jacobian_coefficient(0.1 + 1e-12);
        assert!((below - above).abs() < 1e-12, "{below} {above}");
        for t in [
            Vector3::<f64>::new(0.01, -0.02, 0.03),
            Vector3::new(0.3, 0.5, -0.4),
        ] {
            let a: f64 = t.norm();
            let k = t.cross_matrix();
            let j = Matrix3::identity()
                + (1.0 - a.cos()) / (a * a) * k
                + (a - a.sin()) / (a * a * a) * k * k;
            let err = (inverse_jacobian(&t, a) * j - Matrix3::identity()).norm();
            assert!(err < 1e-9, "{err:e}");
        }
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
