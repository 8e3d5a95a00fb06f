//! The live tf tree: the latest transform of every `/tf` and `/tf_static` edge,
//! and the pose of one frame in another through any chain of them.
//!
//! Why a tree and not a frame pair: real systems publish the actuator's top
//! through intermediate frames (a motion-capture rigid body under a world frame,
//! a mounting plate under the base, some edges static), so the pose the model
//! needs, top in base, is a product of several edges, some of them inverted.
//! As in tf2 each frame has one parent, the last one published; a lookup walks
//! both frames up to their lowest common ancestor. Unlike tf2 there is no time
//! interpolation: the node publishes when an edge on the chain changes and
//! composes the latest transform of every edge (static edges do not change;
//! edges published together in one `/tf` message compose exactly).

use leap_method::Pose;
use std::collections::HashMap;

/// Why a lookup found no pose; names the frames so a user can compare with `ros2 run tf2_tools`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TfLookupError {
    #[error("frame '{0}' has not been seen on /tf or /tf_static")]
    UnknownFrame(String),
    #[error("frames '{parent}' (root '{parent_root}') and '{child}' (root '{child_root}') are not connected by /tf and /tf_static")]
    Disconnected {
        parent: String,
        child: String,
        parent_root: String,
        child_root: String,
    },
    #[error("the tf tree has a cycle through frame '{0}'")]
    Cycle(String),
}

#[derive(Debug, Clone)]
struct Edge {
    parent: String,
    t_parent_child: Pose,
    stamp_ns: i64,
    is_static: bool,
}

/// A resolved chain: the pose, and the child frames of the edges it used (the
/// frames whose update changes it) with the newest stamp among them.
#[derive(Debug, Clone)]
pub struct Chain {
    pub t_parent_child: Pose,
    pub edges: Vec<String>,
    pub newest_stamp_ns: i64,
    /// Every edge came from /tf_static.
    pub all_static: bool,
}

/// Latest transform per child frame.
#[derive(Debug, Default)]
pub struct TfTree {
    edges: HashMap<String, Edge>,
}

/// Frame names are compared without a leading '/', as tf2 does.
pub fn strip_frame(frame: &str) -> &str {
    frame.strip_prefix('/').unwrap_or(frame)
}

impl TfTree {
    pub fn new() -> TfTree {
        TfTree::default()
    }

    /// Records `T_parent_child` at `stamp_ns` (from /tf_static when `is_static`).
    pub fn set(
        &mut self,
        parent: &str,
        child: &str,
        t_parent_child: Pose,
        stamp_ns: i64,
        is_static: bool,
    ) {
        let (parent, child) = (strip_frame(parent), strip_frame(child));
        match self.edges.get_mut(child) {
            Some(e) if e.parent == parent => {
                e.t_parent_child = t_parent_child;
                e.stamp_ns = stamp_ns;
                e.is_static = is_static;
            }
            _ => {
                self.edges.insert(
                    child.to_string(),
                    Edge {
                        parent: parent.to_string(),
                        t_parent_child,
                        stamp_ns,
                        is_static,
                    },
                );
            }
        }
    }

    fn knows(&self, frame: &str) -> bool {
        self.edges.contains_key(frame) || self.edges.values().any(|e| e.parent == frame)
    }

    /// `frame` and its ancestors, each with `T_ancestor_frame`.
    fn up<'a>(&'a self, frame: &'a str) -> Result<Vec<(&'a str, Pose)>, TfLookupError> {
        let mut out: Vec<(&'a str, Pose)> = Vec::new();
        let mut cur: &'a str = self
            .edges
            .get_key_value(frame)
            .map(|(k, _)| k.as_str())
            .unwrap_or(frame);
        let mut t = Pose::identity();
        out.push((cur, t));
        while let Some(e) = self.edges.get(cur) {
            t = e.t_parent_child * t;
            cur = e.parent.as_str();
            if out.iter().any(|(f, _)| *f == cur) {
                return Err(TfLookupError::Cycle(cur.to_string()));
            }
            out.push((cur, t));
        }
        Ok(out)
    }

    /// `T_parent_child` through the tree.
    pub fn lookup(&self, parent: &str, child: &str) -> Result<Chain, TfLookupError> {
        let (parent, child) = (strip_frame(parent), strip_frame(child));
        for f in [parent, child] {
            if !self.knows(f) {
                return Err(TfLookupError::UnknownFrame(f.to_string()));
            }
        }
        let up_p = self.up(parent)?;
        let up_c = self.up(child)?;
        let Some((kc, kp)) = up_c
            .iter()
            .enumerate()
            .find_map(|(kc, (f, _))| up_p.iter().position(|(g, _)| g == f).map(|kp| (kc, kp)))
        else {
            return Err(TfLookupError::Disconnected {
                parent: parent.into(),
                child: child.into(),
                parent_root: up_p.last().map_or("", |x| x.0).into(),
                child_root: up_c.last().map_or("", |x| x.0).into(),
            });
        };
        let t_lca_parent = up_p[kp].1;
        let t_lca_child = up_c[kc].1;
        let edges: Vec<String> = up_p[..kp]
            .iter()
            .chain(&up_c[..kc])
            .map(|(f, _)| f.to_string())
            .collect();
        let newest_stamp_ns = edges
            .iter()
            .filter_map(|f| self.edges.get(f).map(|e| e.stamp_ns))
            .max()
            .unwrap_or(0);
        let all_static = edges
            .iter()
            .all(|f| self.edges.get(f).is_some_and(|e| e.is_static));
        Ok(Chain {
            t_parent_child: t_lca_parent.inverse() * t_lca_child,
            edges,
            newest_stamp_ns,
            all_static,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Isometry3, Vector3};

    fn iso(t: [f64; 3], r: [f64; 3]) -> Pose {
        Isometry3::new(Vector3::from(t), Vector3::from(r))
    }

    fn close(a: &Pose, b: &Pose) -> bool {
        (a.to_homogeneous() - b.to_homogeneous()).norm() < 1e-12
    }

    #[test]
    fn direct_inverted_and_chained_lookups() {
        let t_base_mid = iso([0.0, 0.0, 0.05], [0.0, 0.0, 0.3]);
        let t_mid_top = iso([0.01, 0.0, 0.06], [0.1, -0.2, 0.0]);
        let mut tf = TfTree::new();
        tf.set("/hsa_base", "mid", t_base_mid, 5, false);
        tf.set("mid", "hsa_top", t_mid_top, 7, false);
        let c = tf.lookup("hsa_base", "hsa_top").unwrap();
        assert!(close(&c.t_parent_child, &(t_base_mid * t_mid_top)));
        assert_eq!(c.edges.len(), 2);
        assert_eq!(c.newest_stamp_ns, 7);
        let inv = tf.lookup("hsa_top", "/hsa_base").unwrap();
        assert!(close(
            &inv.t_parent_child,
            &(t_base_mid * t_mid_top).inverse()
        ));
        let direct = tf.lookup("mid", "hsa_top").unwrap();
        assert!(close(&direct.t_parent_child, &t_mid_top));
        assert_eq!(direct.edges, vec!["hsa_top".to_string()]);
    }

    #[test]
    fn siblings_under_a_common_root() {
        // world -> base (static mount) and world -> top (motion capture).
        let t_w_base = iso([1.0, 0.0, 0.0], [0.0, 0.0, 1.0]);
        let t_w_top = iso([1.0, 0.02, 0.1], [0.0, 0.1, 1.0]);
        let mut tf = TfTree::new();
        tf.set("world", "base", t_w_base, 0, false);
        tf.set("world", "top", t_w_top, 10, false);
        let c = tf.lookup("base", "top").unwrap();
        assert!(close(&c.t_parent_child, &(t_w_base.inverse() * t_w_top)));
        let mut e = c.edges.clone();
        e.sort();
        assert_eq!(e, vec!["base".to_string(), "top".to_string()]);
    }

    #[test]
    fn errors_name_the_frames() {
        let mut tf = TfTree::new();
        tf.set("a", "b", Pose::identity(), 0, false);
        tf.set("c", "d", Pose::identity(), 0, false);
        let e = tf.lookup("a", "x").unwrap_err().to_string();
        assert!(e.contains("'x'"), "{e}");
        let e = tf.lookup("b", "d").unwrap_err().to_string();
        assert!(e.contains("'a'") && e.contains("'c'"), "{e}");
        tf.set("b", "a", Pose::identity(), 0, false);
        assert!(matches!(tf.lookup("a", "b"), Err(TfLookupError::Cycle(_))));
    }

    #[test]
    fn reparenting_replaces_the_edge() {
        let mut tf = TfTree::new();
        tf.set("a", "top", iso([1.0, 0.0, 0.0], [0.0; 3]), 0, false);
        tf.set("b", "top", iso([0.0, 2.0, 0.0], [0.0; 3]), 1, true);
        assert!(tf.lookup("a", "top").is_err());
        let c = tf.lookup("b", "top").unwrap();
        assert!((c.t_parent_child.translation.y - 2.0).abs() < 1e-12);
        assert!(c.all_static);
        tf.set("top", "tip", Pose::identity(), 3, false);
        let c = tf.lookup("b", "tip").unwrap();
        assert!(!c.all_static);
        assert_eq!(c.newest_stamp_ns, 3);
    }
}
