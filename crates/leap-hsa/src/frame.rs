//! Linear 3-D frame finite elements of the lattice and their static
//! condensation to the 6x6 stiffness of the top cap.
//!
//! Members are Euler-Bernoulli beams with 6 DOF per node and rectangular
//! sections (local y along the cylinder radius, local z in the cylinder
//! surface). A hinged member is a short narrow hinge beam in series with the
//! link beam; the node between them is condensed at element level, so hinges
//! cost no global DOF. End caps are rigid: base nodes are fixed, top nodes are
//! tied to one master node on the axis by the rigid-link transformation
//! `u_i = u_m + w_m x (x_i - x_m)`, `w_i = w_m`. The interior DOF are then
//! eliminated (Schur complement) by symmetric Gaussian elimination that skips
//! zeros; nodes are numbered level by level so the fill stays inside a narrow
//! band. A pivot that is not positive means a mechanism: reported, never
//! papered over.
//!
//! The condensed matrix is the stiffness of the top master at its rest
//! position, in base-frame axes, DOF order [ux, uy, uz, wx, wy, wz].

use nalgebra::{Matrix3, Matrix6, SMatrix, Vector3, Vector6};

use crate::lattice::{Lattice, Link, Member, NodeRole, Section, POISSON};

pub type Matrix12 = SMatrix<f64, 12, 12>;
type Matrix18 = SMatrix<f64, 18, 18>;

/// Local 12x12 stiffness of a straight prismatic beam of length `l`.
pub fn beam_local(sec: &Section, l: f64) -> Matrix12 {
    let e = sec.modulus;
    let g = e / (2.0 * (1.0 + POISSON));
    let (d, w) = (sec.depth, sec.width);
    let area = d * w;
    // Deflection along local y (radial) bends about z: I_z = w d^3 / 12.
    let iz = w * d.powi(3) / 12.0;
    // Deflection along local z (in-surface) bends about y: I_y = d w^3 / 12.
    let iy = d * w.powi(3) / 12.0;
    let (a, c) = if d > w { (d, w) } else { (w, d) };
    let j = a * c.powi(3) * (1.0 / 3.0 - 0.21 * (c / a) * (1.0 - c.powi(4) / (12.0 * a.powi(4))));
    let mut k = Matrix12::zeros();
    let ea = e * area / l;
    let gj = g * j / l;
    k[(0, 0)] = ea;
    k[(0, 6)] = -ea;
    k[(6, 6)] = ea;
    k[(3, 3)] = gj;
    k[(3, 9)] = -gj;
    k[(9, 9)] = gj;
    // bending in local x-y plane (v, theta_z): indices 1, 5, 7, 11
    let (l2, l3) = (l * l, l * l * l);
    let bz = e * iz;
    k[(1, 1)] = 12.0 * bz / l3;
    k[(1, 5)] = 6.0 * bz / l2;
    k[(1, 7)] = -12.0 * bz / l3;
    k[(1, 11)] = 6.0 * bz / l2;
    k[(5, 5)] = 4.0 * bz / l;
    k[(5, 7)] = -6.0 * bz / l2;
    k[(5, 11)] = 2.0 * bz / l;
    k[(7, 7)] = 12.0 * bz / l3;
    k[(7, 11)] = -6.0 * bz / l2;
    k[(11, 11)] = 4.0 * bz / l;
    // bending in local x-z plane (w, theta_y): indices 2, 4, 8, 10
    let by = e * iy;
    k[(2, 2)] = 12.0 * by / l3;
    k[(2, 4)] = -6.0 * by / l2;
    k[(2, 8)] = -12.0 * by / l3;
    k[(2, 10)] = -6.0 * by / l2;
    k[(4, 4)] = 4.0 * by / l;
    k[(4, 8)] = 6.0 * by / l2;
    k[(4, 10)] = 2.0 * by / l;
    k[(8, 8)] = 12.0 * by / l3;
    k[(8, 10)] = 6.0 * by / l2;
    k[(10, 10)] = 4.0 * by / l;
    for r in 0..12 {
        for c in 0..r {
            k[(r, c)] = k[(c, r)];
        }
    }
    k
}

/// Rotation whose rows are the local axes: x along the member, y the radial
/// direction made orthogonal to x, z = x cross y.
pub(crate) fn local_axes(xa: &Vector3<f64>, xb: &Vector3<f64>) -> Matrix3<f64> {
    let ex = (xb - xa).normalize();
    let mid = 0.5 * (xa + xb);
    let mut radial = Vector3::new(mid.x, mid.y, 0.0);
    if radial.norm() < 1e-12 {
        radial = Vector3::x();
    }
    let ey = (radial - ex * ex.dot(&radial)).normalize();
    let ez = ex.cross(&ey);
    Matrix3::from_rows(&[ex.transpose(), ey.transpose(), ez.transpose()])
}

fn to_global(k_local: &Matrix12, lam: &Matrix3<f64>) -> Matrix12 {
    let mut t = Matrix12::zeros();
    for b in 0..4 {
        t.fixed_view_mut::<3, 3>(3 * b, 3 * b).copy_from(lam);
    }
    t.transpose() * k_local * t
}

/// A member whose hinge chain could not be condensed (its inner node's
/// stiffness is not positive definite: a zero or negative section).
#[derive(Clone, Debug, PartialEq)]
pub struct MemberError {
    pub link: Link,
}

/// Global 12x12 stiffness of a member between its nodes (hinge condensed in).
/// A hinge chain that cannot be condensed is an error, never a zero matrix:
/// a silently missing member would look like damage.
pub fn member_stiffness(
    m: &Member,
    xa: &Vector3<f64>,
    xb: &Vector3<f64>,
) -> Result<Matrix12, MemberError> {
    let lam = local_axes(xa, xb);
    let l = (xb - xa).norm();
    match m.hinge {
        None => Ok(to_global(&beam_local(&m.section, l), &lam)),
        Some((at_a, hinge)) => {
            // chain: node a -- hinge -- c -- beam -- node b (or mirrored).
            let lh = hinge.length.min(0.3 * l);
            let kh = to_global(&beam_local(&hinge.section, lh), &lam);
            let kb = to_global(&beam_local(&m.section, l - lh), &lam);
            // DOF blocks of the 18x18: [a (0..6), b (6..12), c (12..18)]
            let mut k = Matrix18::zeros();
            let (hinge_end, beam_end) = if at_a { (0, 6) } else { (6, 0) };
            let c = 12;
            // hinge element joins hinge_end and c; beam element joins c and beam_end,
            // with element-local node order following the member direction a -> b.
            let (h0, h1) = if at_a { (hinge_end, c) } else { (c, hinge_end) };
            let (b0, b1) = if at_a { (c, beam_end) } else { (beam_end, c) };
            add_block(&mut k, &kh, h0, h1);
            add_block(&mut k, &kb, b0, b1);
            let kee = k.fixed_view::<12, 12>(0, 0).into_owned();
            let kec = k.fixed_view::<12, 6>(0, 12).into_owned();
            let kcc = k.fixed_view::<6, 6>(12, 12).into_owned();
            let kcc_inv = kcc
                .cholesky()
                .map(|ch| ch.inverse())
                .ok_or(MemberError { link: m.link })?;
            let red = kee - kec * kcc_inv * kec.transpose();
            Ok(0.5 * (red + red.transpose()))
        }
    }
}

fn add_block(k: &mut Matrix18, ke: &Matrix12, n0: usize, n1: usize) {
    let map = [n0, n1];
    for (bi, &gi) in map.iter().enumerate() {
        for (bj, &gj) in map.iter().enumerate() {
            for r in 0..6 {
                for c in 0..6 {
                    k[(gi + r, gj + c)] += ke[(6 * bi + r, 6 * bj + c)];
                }
            }
        }
    }
}

/// Rigid-link transformation of a top node at offset `r` from the master.
pub(crate) fn rigid_link(r: &Vector3<f64>) -> Matrix6<f64> {
    let mut t = Matrix6::identity();
    // u_i = u_m - [r]x w_m
    let skew = Matrix3::new(0.0, -r.z, r.y, r.z, 0.0, -r.x, -r.y, r.x, 0.0);
    t.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-skew));
    t
}

/// Where a node's DOF go in the reduced system.
#[derive(Clone)]
enum Slot {
    Fixed,
    Interior(usize),
    Master(Box<Matrix6<f64>>),
}

/// The assembled reduced system: interior DOF first, the 6 master DOF last.
pub struct Assembled {
    pub n_interior: usize,
    /// Row-major (n_interior + 6)^2.
    pub k: Vec<f64>,
    slots: Vec<SlotIndex>,
}

#[derive(Clone, Copy)]
enum SlotIndex {
    Fixed,
    Interior(usize),
    Master,
}

impl Assembled {
    pub fn dim(&self) -> usize {
        self.n_interior + 6
    }
}

pub fn assemble(lat: &Lattice) -> Result<Assembled, MemberError> {
    // Nodes without members drop out (a cut can leave a ring node alone).
    let mut used = vec![false; lat.nodes.len()];
    for m in &lat.members {
        used[m.a] = true;
        used[m.b] = true;
    }
    let mut slots = Vec::with_capacity(lat.nodes.len());
    let mut idx = Vec::with_capacity(lat.nodes.len());
    let mut n_int = 0;
    for (i, role) in lat.roles.iter().enumerate() {
        match role {
            NodeRole::Base => {
                slots.push(Slot::Fixed);
                idx.push(SlotIndex::Fixed);
            }
            NodeRole::Top => {
                slots.push(Slot::Master(Box::new(rigid_link(
                    &(lat.nodes[i] - lat.top_master),
                ))));
                idx.push(SlotIndex::Master);
            }
            NodeRole::Interior => {
                if used[i] {
                    slots.push(Slot::Interior(n_int));
                    idx.push(SlotIndex::Interior(n_int));
                    n_int += 6;
                } else {
                    slots.push(Slot::Fixed);
                    idx.push(SlotIndex::Fixed);
                }
            }
        }
    }
    let n = n_int + 6;
    let mut k = vec![0.0; n * n];
    for m in &lat.members {
        let ke = member_stiffness(m, &lat.nodes[m.a], &lat.nodes[m.b])?;
        let ends = [m.a, m.b];
        for (bi, &ni) in ends.iter().enumerate() {
            for (bj, &nj) in ends.iter().enumerate() {
                let blk: Matrix6<f64> = ke.fixed_view::<6, 6>(6 * bi, 6 * bj).into_owned();
                scatter(&mut k, n, n_int, &slots[ni], &slots[nj], &blk);
            }
        }
    }
    Ok(Assembled {
        n_interior: n_int,
        k,
        slots: idx,
    })
}

fn scatter(k: &mut [f64], n: usize, n_int: usize, si: &Slot, sj: &Slot, blk: &Matrix6<f64>) {
    let (ri, ti) = match si {
        Slot::Fixed => return,
        Slot::Interior(r) => (*r, None),
        Slot::Master(t) => (n_int, Some(&**t)),
    };
    let (rj, tj) = match sj {
        Slot::Fixed => return,
        Slot::Interior(r) => (*r, None),
        Slot::Master(t) => (n_int, Some(&**t)),
    };
    let mut b = *blk;
    if let Some(t) = ti {
        b = t.transpose() * b;
    }
    if let Some(t) = tj {
        b *= t;
    }
    for r in 0..6 {
        let row = (ri + r) * n + rj;
        for c in 0..6 {
            k[row + c] += b[(r, c)];
        }
    }
}

/// Schur complement of the interior: the 6x6 top-master stiffness. Errors
/// with the offending pivot index when the interior is not positive definite.
pub fn condense(asm: &Assembled) -> Result<Matrix6<f64>, (usize, f64)> {
    let n = asm.dim();
    let ni = asm.n_interior;
    let mut a = asm.k.clone();
    let scale = (0..n)
        .map(|i| a[i * n + i].abs())
        .fold(0.0, f64::max)
        .max(1e-300);
    let mut nz: Vec<usize> = Vec::with_capacity(n);
    for p in 0..ni {
        let piv = a[p * n + p];
        if piv.is_nan() || piv <= 1e-12 * scale || !piv.is_finite() {
            return Err((p, piv));
        }
        nz.clear();
        for j in (p + 1)..n {
            if a[p * n + j] != 0.0 {
                nz.push(j);
            }
        }
        let inv = 1.0 / piv;
        for &i in &nz {
            let l = a[p * n + i] * inv; // symmetric: a[i][p] == a[p][i]
            let (head, tail) = a.split_at_mut(i * n);
            let prow = &head[p * n..p * n + n];
            let irow = &mut tail[..n];
            for &j in &nz {
                if j >= i {
                    irow[j] -= l * prow[j];
                }
            }
        }
    }
    let mut kc = Matrix6::zeros();
    for r in 0..6 {
        for c in r..6 {
            let v = a[(ni + r) * n + ni + c];
            kc[(r, c)] = v;
            kc[(c, r)] = v;
        }
    }
    Ok(kc)
}

/// Full solve for a prescribed top-master displacement `delta`: returns the
/// wrench the lattice exerts on the base (sum of element forces at the base
/// nodes, torque about the base origin). Independent of `condense`; used to
/// check the condensation and equilibrium in tests.
pub fn base_reaction(lat: &Lattice, delta: &Vector6<f64>) -> Option<Vector6<f64>> {
    let asm = assemble(lat).ok()?;
    let n = asm.dim();
    let ni = asm.n_interior;
    let kii = nalgebra::DMatrix::from_fn(ni, ni, |r, c| asm.k[r * n + c]);
    let kim = nalgebra::DMatrix::from_fn(ni, 6, |r, c| asm.k[r * n + ni + c]);
    let rhs = -(kim * nalgebra::DVector::from_column_slice(delta.as_slice()));
    let ui = kii.cholesky()?.solve(&rhs);
    // node displacements
    let node_u = |i: usize| -> Vector6<f64> {
        match asm.slots[i] {
            SlotIndex::Fixed => Vector6::zeros(),
            SlotIndex::Interior(r) => Vector6::from_iterator((0..6).map(|c| ui[r + c])),
            SlotIndex::Master => rigid_link(&(lat.nodes[i] - lat.top_master)) * delta,
        }
    };
    let mut w = Vector6::zeros();
    for m in &lat.members {
        let ke = member_stiffness(m, &lat.nodes[m.a], &lat.nodes[m.b]).ok()?;
        let mut ue = nalgebra::SVector::<f64, 12>::zeros();
        ue.fixed_rows_mut::<6>(0).copy_from(&node_u(m.a));
        ue.fixed_rows_mut::<6>(6).copy_from(&node_u(m.b));
        let fe = ke * ue; // forces the element needs at its nodes
        for (bi, &node) in [m.a, m.b].iter().enumerate() {
            if lat.roles[node] == NodeRole::Base {
                // The element pushes on the base node with the force it
                // needs there: what the member does to the base cap.
                let f = Vector3::new(fe[6 * bi], fe[6 * bi + 1], fe[6 * bi + 2]);
                let t = Vector3::new(fe[6 * bi + 3], fe[6 * bi + 4], fe[6 * bi + 5]);
                let x = lat.nodes[node];
                let tt = t + x.cross(&f);
                // support supplies fe on the structure; the structure loads the base with -fe
                for c in 0..3 {
                    w[c] -= f[c];
                    w[3 + c] -= tt[c];
                }
            }
        }
    }
    Some(w)
}
