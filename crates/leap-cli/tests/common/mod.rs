//! Running the `leap` binary from the end-to-end tests: one definition of "run it",
//! "it must succeed" (stdout) and "it must fail cleanly" (stderr, no panic).
#![allow(dead_code)]

use std::path::Path;
use std::process::{Command, Output};

use serde_json::Value;

pub fn leap(args: &[&str], cwd: &Path) -> Output {
    leap_env(args, cwd, &[])
}

pub fn leap_env(args: &[&str], cwd: &Path, env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_leap"));
    c.args(args).current_dir(cwd);
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("the leap binary runs")
}

/// Runs a command that must succeed; returns its stdout.
pub fn ok(args: &[&str], cwd: &Path) -> String {
    let o = leap(args, cwd);
    let stdout = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(
        o.status.success(),
        "leap {args:?} failed\nstdout:\n{stdout}\nstderr:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    stdout
}

/// Runs a command that must fail without panicking; returns its stderr.
pub fn fails(args: &[&str], cwd: &Path) -> String {
    let o = leap(args, cwd);
    let stderr = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(!o.status.success(), "leap {args:?} should have failed");
    assert!(
        !stderr.contains("panicked"),
        "leap {args:?} panicked:\n{stderr}"
    );
    stderr
}

pub fn json(path: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}
