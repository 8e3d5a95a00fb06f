//! The adaptation window: bounded buffers of stamped poses and reference
//! wrenches, and their pairing by nearest stamp.
//!
//! Pose and F/T streams arrive at different rates and with their own stamps; a
//! pose is paired with the reference wrench nearest in time when the two are at
//! most `tolerance` apart, otherwise it is left out (counted), never
//! interpolated across a gap. Buffers are capped so that memory is bounded at
//! any input rate; samples past the cap are counted, not stored.

use leap_method::{Pose, Wrench};

/// Samples collected for one actuator during one window.
#[derive(Debug)]
pub struct WindowBuffer {
    cap: usize,
    pub poses: Vec<(f64, Pose, Option<f64>)>,
    pub references: Vec<(f64, Wrench)>,
    pub dropped_over_cap: usize,
}

/// The pairs handed to `leap_method::adapt`, with what was left out.
#[derive(Debug, Default)]
pub struct Aligned {
    pub poses: Vec<Pose>,
    pub extra: Option<Vec<f64>>,
    pub wrenches: Vec<Wrench>,
    pub unpaired_poses: usize,
}

impl WindowBuffer {
    pub fn new(cap: usize) -> WindowBuffer {
        WindowBuffer {
            cap,
            poses: Vec::with_capacity(cap.min(4096)),
            references: Vec::with_capacity(cap.min(4096)),
            dropped_over_cap: 0,
        }
    }

    pub fn push_pose(&mut self, t: f64, pose: Pose, servo: Option<f64>) {
        if self.poses.len() < self.cap {
            self.poses.push((t, pose, servo));
        } else {
            self.dropped_over_cap += 1;
        }
    }

    pub fn push_reference(&mut self, t: f64, w: Wrench) {
        if self.references.len() < self.cap {
            self.references.push((t, w));
        } else {
            self.dropped_over_cap += 1;
        }
    }

    /// Pairs each pose with the nearest reference within `tolerance` seconds.
    pub fn align(mut self, tolerance: f64) -> Aligned {
        self.poses.sort_by(|a, b| a.0.total_cmp(&b.0));
        self.references.sort_by(|a, b| a.0.total_cmp(&b.0));
        let with_extra = self.poses.iter().all(|p| p.2.is_some()) && !self.poses.is_empty();
        let mut out = Aligned {
            extra: with_extra.then(Vec::new),
            ..Aligned::default()
        };
        let refs = &self.references;
        for &(t, pose, servo) in &self.poses {
            match nearest_within(refs, t, tolerance) {
                Some(j) => {
                    out.poses.push(pose);
                    out.wrenches.push(refs[j].1);
                    if let (Some(e), Some(s)) = (out.extra.as_mut(), servo) {
                        e.push(s);
                    }
                }
                None => out.unpaired_poses += 1,
            }
        }
        out
    }
}

/// Index of the reference (sorted by stamp) nearest to `t`, if within `tolerance` seconds.
pub fn nearest_within(refs: &[(f64, Wrench)], t: f64, tolerance: f64) -> Option<usize> {
    let i = refs.partition_point(|r| r.0 < t);
    [i.checked_sub(1), (i < refs.len()).then_some(i)]
        .into_iter()
        .flatten()
        .min_by(|&a, &b| (refs[a].0 - t).abs().total_cmp(&(refs[b].0 - t).abs()))
        .filter(|&j| (refs[j].0 - t).abs() <= tolerance)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(x: f64) -> Pose {
        Pose::translation(x, 0.0, 0.0)
    }

    #[test]
    fn pairs_nearest_within_tolerance_and_counts_the_rest() {
        let mut b = WindowBuffer::new(100);
        // Poses at 0.00, 0.01, 0.02, 0.05 s; references at 0.001, 0.0185, 0.1 s.
        for (t, x) in [(0.02, 2.0), (0.0, 0.0), (0.01, 1.0), (0.05, 5.0)] {
            b.push_pose(t, pose(x), None);
        }
        b.push_reference(0.1, [9.0; 6]);
        b.push_reference(0.001, [1.0; 6]);
        b.push_reference(0.0185, [2.0; 6]);
        let a = b.align(0.004);
        // 0.00 -> 0.001 (1 ms), 0.01 -> none (8.5 ms), 0.02 -> 0.0185 (1.5 ms), 0.05 -> none.
        assert_eq!(a.poses.len(), 2);
        assert_eq!(a.poses[0].translation.x, 0.0);
        assert_eq!(a.wrenches[0], [1.0; 6]);
        assert_eq!(a.poses[1].translation.x, 2.0);
        assert_eq!(a.wrenches[1], [2.0; 6]);
        assert_eq!(a.unpaired_poses, 2);
        assert!(a.extra.is_none());
    }

    #[test]
    fn cap_bounds_memory_and_counts_drops() {
        let mut b = WindowBuffer::new(3);
        for i in 0..10 {
            b.push_pose(i as f64, pose(0.0), Some(0.1));
            b.push_reference(i as f64, [0.0; 6]);
        }
        assert_eq!(b.poses.len(), 3);
        assert_eq!(b.references.len(), 3);
        assert_eq!(b.dropped_over_cap, 14);
        let a = b.align(1e-6);
        assert_eq!(a.extra.as_ref().map(|e| e.len()), Some(3));
    }
}
