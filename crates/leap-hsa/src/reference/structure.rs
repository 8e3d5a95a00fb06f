//! The lattice as a corotational structure: nodes, elements, which nodes are
//! held, and the numbering of the free DOF.
//!
//! Built from the same [`crate::lattice::Lattice`] frame.rs condenses, at the
//! lattice's stress-free rest state (twist 0): the same members, sections,
//! damage and repairs. Two things differ, both because the model is
//! nonlinear. A hinged member keeps the node between its hinge and its link
//! as a real node (frame.rs condenses it per element, which is exact only
//! while the chain stays straight); and a link may be split into several
//! elements ([`StructureOptions::segments_per_link`]; cubic beams are exact
//! for end-loaded members, so this changes nothing at small displacement).
//! Free nodes are numbered by height, level by level, so the tangent's
//! profile stays about two levels wide.

use nalgebra::{Isometry3, Matrix3, Vector3};

use super::corotational::{BeamProps, CoElement};
use crate::frame;
use crate::lattice::{Lattice, NodeRole};

/// How the lattice is discretised.
#[derive(Clone, Copy, Debug)]
pub struct StructureOptions {
    /// Corotational elements per link (and per link part of a hinged member).
    pub segments_per_link: usize,
}

impl Default for StructureOptions {
    fn default() -> Self {
        StructureOptions {
            segments_per_link: 1,
        }
    }
}

/// What holds a node.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NodeKind {
    /// On the fixed base cap.
    Base,
    /// On the rigid top cap, which moves with the prescribed top pose.
    Top,
    /// Free; its 6 DOF start at this index.
    Free(usize),
    /// Touches no element (a cut can leave a ring node alone).
    Unused,
}

/// A structure of corotational beams between a fixed base and a rigid,
/// prescribed top.
#[derive(Clone, Debug)]
pub struct Structure {
    pub x0: Vec<Vector3<f64>>,
    pub elements: Vec<CoElement>,
    pub kind: Vec<NodeKind>,
    /// Number of free DOF.
    pub n_free: usize,
    /// The top cap's reference point at rest (the top pose moves it).
    pub top_master: Vector3<f64>,
    /// Profile of the free DOF (first column of each row), and of the free
    /// DOF followed by the 6 DOF of the top master.
    pub profile: Vec<usize>,
    pub profile_with_master: Vec<usize>,
    /// Dead loads on free nodes (force, moment), scaled by the state's load factor.
    pub loads: Vec<(usize, [f64; 6])>,
}

/// Positions and rotations (from rest) of every node.
#[derive(Clone, Debug)]
pub struct State {
    pub x: Vec<Vector3<f64>>,
    pub r: Vec<Matrix3<f64>>,
    /// The prescribed top pose (lattice frame), the rest pose moved.
    pub top: Isometry3<f64>,
    /// Factor on [`Structure::loads`].
    pub load_factor: f64,
}

impl Structure {
    /// A structure from nodes with their role, elements, and the top point;
    /// free nodes are numbered in the order of `order` (all free nodes once).
    pub fn new(
        x0: Vec<Vector3<f64>>,
        roles: &[NodeRole],
        elements: Vec<CoElement>,
        top_master: Vector3<f64>,
        order: &[usize],
    ) -> Structure {
        let mut used = vec![false; x0.len()];
        for e in &elements {
            used[e.a] = true;
            used[e.b] = true;
        }
        let mut kind: Vec<NodeKind> = roles
            .iter()
            .zip(&used)
            .map(|(r, &u)| match (r, u) {
                (_, false) => NodeKind::Unused,
                (NodeRole::Base, _) => NodeKind::Base,
                (NodeRole::Top, _) => NodeKind::Top,
                (NodeRole::Interior, _) => NodeKind::Unused,
            })
            .collect();
        let mut n_free = 0;
        for &i in order {
            if used[i] && roles[i] == NodeRole::Interior {
                kind[i] = NodeKind::Free(n_free);
                n_free += 6;
            }
        }
        let mut profile: Vec<usize> = (0..n_free).collect();
        let mut profile_with_master: Vec<usize> = (0..n_free + 6).collect();
        let dof_of = |k: NodeKind, with_master: bool| match k {
            NodeKind::Free(s) => Some(s),
            NodeKind::Top if with_master => Some(n_free),
            _ => None,
        };
        for e in &elements {
            for with_master in [false, true] {
                let (a, b) = (
                    dof_of(kind[e.a], with_master),
                    dof_of(kind[e.b], with_master),
                );
                let lo = match (a, b) {
                    (Some(x), Some(y)) => x.min(y),
                    (Some(x), None) | (None, Some(x)) => x,
                    _ => continue,
                };
                let p = if with_master {
                    &mut profile_with_master
                } else {
                    &mut profile
                };
                for s in [a, b].into_iter().flatten() {
                    for v in &mut p[s..s + 6] {
                        *v = (*v).min(lo);
                    }
                }
            }
        }
        Structure {
            x0,
            elements,
            kind,
            n_free,
            top_master,
            profile,
            profile_with_master,
            loads: Vec::new(),
        }
    }

    /// The structure of a lattice (at its own, stress-free geometry).
    pub fn of_lattice(lat: &Lattice, opts: &StructureOptions) -> Structure {
        let mut x0 = lat.nodes.clone();
        let mut roles = lat.roles.clone();
        let mut elements = Vec::new();
        let segs = opts.segments_per_link.max(1);
        let mut add_node = |x: Vector3<f64>, x0: &mut Vec<Vector3<f64>>| -> usize {
            x0.push(x);
            roles.push(NodeRole::Interior);
            x0.len() - 1
        };
        for m in &lat.members {
            let (xa, xb) = (lat.nodes[m.a], lat.nodes[m.b]);
            let lam = frame::local_axes(&xa, &xb);
            let e0 = lam.transpose();
            let l = (xb - xa).norm();
            let dir = (xb - xa) / l;
            let link = BeamProps::of(&m.section);
            // chain of (start node, end node, length, props) along a -> b
            let mut pieces: Vec<(f64, BeamProps)> = Vec::new();
            match m.hinge {
                None => {
                    for _ in 0..segs {
                        pieces.push((l / segs as f64, link));
                    }
                }
                Some((at_a, hinge)) => {
                    let lh = hinge.length.min(0.3 * l);
                    let h = BeamProps::of(&hinge.section);
                    let rest: Vec<(f64, BeamProps)> =
                        (0..segs).map(|_| ((l - lh) / segs as f64, link)).collect();
                    if at_a {
                        pieces.push((lh, h));
                        pieces.extend(rest);
                    } else {
                        pieces.extend(rest);
                        pieces.push((lh, h));
                    }
                }
            }
            let mut from = m.a;
            let mut s = 0.0;
            for (i, (len, props)) in pieces.iter().enumerate() {
                s += len;
                let to = if i + 1 == pieces.len() {
                    m.b
                } else {
                    add_node(xa + dir * s, &mut x0)
                };
                elements.push(CoElement {
                    a: from,
                    b: to,
                    l0: *len,
                    e0,
                    props: *props,
                });
                from = to;
            }
        }
        let mut order: Vec<usize> = (0..x0.len()).collect();
        order.sort_by(|&i, &j| x0[i].z.total_cmp(&x0[j].z).then(i.cmp(&j)));
        Structure::new(x0, &roles, elements, lat.top_master, &order)
    }

    /// The unloaded state (top at rest).
    pub fn rest_state(&self) -> State {
        State {
            x: self.x0.clone(),
            r: vec![Matrix3::identity(); self.x0.len()],
            top: Isometry3::translation(self.top_master.x, self.top_master.y, self.top_master.z),
            load_factor: 0.0,
        }
    }

    /// Move the top nodes rigidly with the top pose `top` (lattice frame).
    pub fn set_top(&self, s: &mut State, top: &Isometry3<f64>) {
        let rot = *top.rotation.to_rotation_matrix().matrix();
        let p = top.translation.vector;
        for (i, k) in self.kind.iter().enumerate() {
            if *k == NodeKind::Top {
                s.x[i] = p + rot * (self.x0[i] - self.top_master);
                s.r[i] = rot;
            }
        }
        s.top = *top;
    }
}
