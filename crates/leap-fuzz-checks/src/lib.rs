//! The properties the fuzz targets check, in a library so that the cargo-fuzz
//! targets (`fuzz/`, nightly) and the corpus replay test (`tests/fuzz_corpus.rs`,
//! stable, part of `cargo test --workspace`) run exactly the same code: a crash
//! the fuzzer found and whose input was committed fails CI forever after.
//!
//! Every check takes the raw bytes a fuzzer produced and panics when a property
//! is violated; an input that a parser rejects with an error is fine (that is
//! what bad input should get), unless the property says it must be accepted.
//! Beyond "no crash", where the format allows:
//! * what parses re-serialises and parses again to the same value;
//! * a `.leapbin` cut short or with any one byte changed is an error, never a
//!   shorter or different dataset (the format's CRCs and trailer promise this);
//! * a bag cut short imports the rows before the cut with a warning saying so,
//!   or fails with an error, never panics;
//! * no single allocation is much larger than the input justifies
//!   ([`alloc::PeakAlloc`], installed as the global allocator by the fuzz
//!   targets and the replay test).
//!
//! [`TARGETS`] lists the checks by the fuzz target name that runs them; the
//! corpus of target `NAME` lives in `fuzz/corpus/NAME/`, its minimised crash
//! inputs in `fuzz/regressions/NAME/`.

pub mod alloc;
pub mod bag;
pub mod config;
pub mod dataset;
pub mod method;

/// A check: panics when the property fails for this input.
pub type Check = fn(&[u8]);

/// Fuzz target name -> the check it runs.
pub const TARGETS: &[(&str, Check)] = &[
    ("dataset_csv", dataset::dataset_csv),
    ("dataset_leapbin", dataset::dataset_leapbin),
    ("wrist_csv", dataset::wrist_csv),
    ("mcap_import", bag::mcap_import),
    ("cdr_wrench_stamped", bag::cdr_wrench_stamped),
    ("cdr_pose_stamped", bag::cdr_pose_stamped),
    ("cdr_transform_stamped", bag::cdr_transform_stamped),
    ("cdr_tf_message", bag::cdr_tf_message),
    ("cdr_joint_state", bag::cdr_joint_state),
    ("topics_toml", config::topics_toml),
    ("node_config", config::node_config),
    ("mechanism_file", config::mechanism_file),
    ("damage_notation", config::damage_notation),
    ("catalogue_file", config::catalogue_file),
    ("weights_json", method::weights_json),
    ("model_bundle", method::model_bundle),
];

/// The check of fuzz target `name`.
pub fn check_for(name: &str) -> Option<Check> {
    TARGETS.iter().find(|(n, _)| *n == name).map(|(_, f)| *f)
}

/// A cheap, deterministic hash of the input: picks the cut or corrupted byte
/// for the truncation and corruption properties, so a replayed input checks the
/// same positions as when it was fuzzed.
pub fn input_hash(data: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in data {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// A fresh path in a process-wide temporary folder for checks that must write
/// a file (the writers take paths; each call gets its own name so parallel
/// replay tests do not collide).
pub fn scratch_path(name: &str) -> std::path::PathBuf {
    use std::sync::atomic::{AtomicU64, Ordering};
    use std::sync::OnceLock;
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    static N: AtomicU64 = AtomicU64::new(0);
    let dir = DIR.get_or_init(|| tempfile::tempdir().expect("a temporary folder for the checks"));
    dir.path()
        .join(format!("{}-{name}", N.fetch_add(1, Ordering::Relaxed)))
}
