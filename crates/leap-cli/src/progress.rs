//! Progress of long work (campaign generation, training, the demo's protocol loop).
//!
//! On a terminal it is an indicatif bar with rate and ETA; elsewhere (CI logs, pipes)
//! it prints one plain line when a phase starts and one when it ends, so a log still
//! shows what ran and how long it took without a flood of redraws.

use std::io::IsTerminal;
use std::sync::Mutex;
use std::time::Instant;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// Implements `leap_method::Progress` (which leap-sim re-exports), and is used
/// for the CLI's own loops.
pub struct CliProgress {
    state: Mutex<State>,
    interactive: bool,
}

struct State {
    bar: Option<ProgressBar>,
    phase: String,
    total: u64,
    done: u64,
    started: Option<Instant>,
    last_message: String,
}

impl Default for CliProgress {
    fn default() -> Self {
        Self::new()
    }
}

impl CliProgress {
    /// A bar when stderr is a terminal, plain phase lines otherwise.
    pub fn new() -> Self {
        Self::with_interactive(std::io::stderr().is_terminal())
    }

    pub fn with_interactive(interactive: bool) -> Self {
        CliProgress {
            state: Mutex::new(State {
                bar: None,
                phase: String::new(),
                total: 0,
                done: 0,
                started: None,
                last_message: String::new(),
            }),
            interactive,
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, State> {
        // A panic elsewhere must not turn progress reporting into a second panic.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    pub fn start_phase(&self, phase: &str, total: u64) {
        let mut s = self.lock();
        if let Some(bar) = s.bar.take() {
            bar.finish_and_clear();
        }
        s.phase = phase.to_string();
        s.total = total;
        s.done = 0;
        s.started = Some(Instant::now());
        s.last_message.clear();
        if self.interactive {
            let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr());
            let style = ProgressStyle::with_template(
                "{prefix:>12.bold} [{bar:30}] {pos}/{len} {per_sec} ETA {eta} {msg}",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> ");
            bar.set_style(style);
            bar.set_prefix(phase.to_string());
            s.bar = Some(bar);
        } else {
            eprintln!("[leap] {phase}: started ({total} steps)");
        }
    }

    pub fn advance(&self, n: u64) {
        let mut s = self.lock();
        s.done += n;
        if let Some(bar) = &s.bar {
            bar.inc(n);
        }
    }

    pub fn set_message(&self, msg: &str) {
        let mut s = self.lock();
        if let Some(bar) = &s.bar {
            bar.set_message(msg.to_string());
        }
        s.last_message = msg.to_string();
    }

    pub fn finish_phase(&self) {
        let mut s = self.lock();
        let elapsed = s.started.map(|t| t.elapsed().as_secs_f64()).unwrap_or(0.0);
        if let Some(bar) = s.bar.take() {
            bar.finish_and_clear();
        }
        if !s.phase.is_empty() {
            let tail = if s.last_message.is_empty() {
                String::new()
            } else {
                format!(" ({})", s.last_message)
            };
            eprintln!(
                "[leap] {}: done, {}/{} in {:.1} s{}",
                s.phase, s.done, s.total, elapsed, tail
            );
        }
        s.phase.clear();
    }
}

impl leap_method::Progress for CliProgress {
    fn start(&self, phase: &str, total: u64) {
        self.start_phase(phase, total)
    }
    fn inc(&self, n: u64) {
        self.advance(n)
    }
    fn message(&self, msg: &str) {
        self.set_message(msg)
    }
    fn finish(&self) {
        self.finish_phase()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_steps_of_a_phase() {
        let p = CliProgress::with_interactive(false);
        p.start_phase("test", 10);
        p.advance(3);
        p.advance(4);
        assert_eq!(p.lock().done, 7);
        p.finish_phase();
        assert!(p.lock().phase.is_empty());
    }
}
