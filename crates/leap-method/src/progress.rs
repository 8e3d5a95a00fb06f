//! Progress reporting hook, so the CLI can draw a bar (rate, ETA) over training
//! without this crate choosing a terminal library's policy.
//!
//! This is the workspace's one progress trait: the simulator (leap-sim, which
//! depends on this crate through leap-hsa anyway) re-exports it for recordings
//! and campaigns, and the CLI implements it once.

/// Fed by long operations: `start` once per phase with the number of units
/// (training: mini-batches over all epochs; simulation: output rows), `inc` per
/// unit, `message` per epoch or item, `finish` at the end (also on early
/// stopping). `Sync` because campaigns record specimens on several threads and
/// report from each.
pub trait Progress: Sync {
    fn start(&self, phase: &str, total: u64);
    fn inc(&self, n: u64);
    fn message(&self, msg: &str);
    fn finish(&self);
}

/// Reports nothing (tests, library use).
#[derive(Clone, Copy, Debug, Default)]
pub struct NoProgress;

impl Progress for NoProgress {
    fn start(&self, _phase: &str, _total: u64) {}
    fn inc(&self, _n: u64) {}
    fn message(&self, _msg: &str) {}
    fn finish(&self) {}
}

/// An indicatif bar: the obvious implementation for a terminal.
impl Progress for indicatif::ProgressBar {
    fn start(&self, phase: &str, total: u64) {
        self.set_length(total);
        self.set_position(0);
        self.set_prefix(phase.to_string());
    }
    fn inc(&self, n: u64) {
        indicatif::ProgressBar::inc(self, n)
    }
    fn message(&self, msg: &str) {
        self.set_message(msg.to_string())
    }
    fn finish(&self) {
        indicatif::ProgressBar::finish(self)
    }
}
