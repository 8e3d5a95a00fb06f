//! Corpus replay: every committed fuzz input (`fuzz/corpus/<target>/`) and every
//! minimised crash input (`fuzz/regressions/<target>/`) through the same check
//! the fuzz target runs, on stable and without fuzzing, so `cargo test
//! --workspace` (and `.ci/run`) fails when a fixed finding comes back. Plus the
//! truncation sweeps the fuzzer only samples: every cut of the seed `.leapbin`
//! files and many cuts of the seed bags.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};

use leap_fuzz_checks::alloc::{installed, largest_allocation, PeakAlloc};
use leap_fuzz_checks::{check_for, TARGETS};

#[global_allocator]
static ALLOC: PeakAlloc = PeakAlloc;

fn fuzz_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz")
}

fn files(dir: &Path) -> Vec<PathBuf> {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut v: Vec<PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file())
        .collect();
    v.sort();
    v
}

/// Runs `check` on every file; the failures, each with its file and message.
fn replay(files: &[PathBuf], check: fn(&[u8])) -> Vec<String> {
    let mut failed = Vec::new();
    for f in files {
        let bytes = std::fs::read(f).unwrap();
        if let Err(e) = catch_unwind(AssertUnwindSafe(|| check(&bytes))) {
            let msg = e
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            failed.push(format!("{}: {msg}", f.display()));
        }
    }
    failed
}

fn replay_target(name: &str) {
    let check = check_for(name).expect("a known target");
    let corpus = files(&fuzz_dir().join("corpus").join(name));
    assert!(
        !corpus.is_empty(),
        "fuzz/corpus/{name} holds no seeds (run the make_fuzz_corpus example)"
    );
    let mut all = corpus;
    all.extend(files(&fuzz_dir().join("regressions").join(name)));
    let failed = replay(&all, check);
    assert!(failed.is_empty(), "{name}: {}", failed.join("\n"));
}

macro_rules! replay_tests {
    ($($t:ident),* $(,)?) => {
        $(#[test] fn $t() { replay_target(stringify!($t)); })*
        #[test]
        fn every_target_has_a_replay_test() {
            let tested = [$(stringify!($t)),*];
            for (name, _) in TARGETS {
                assert!(tested.contains(name), "no replay test for target {name}");
            }
        }
    };
}

replay_tests!(
    dataset_csv,
    dataset_leapbin,
    wrist_csv,
    mcap_import,
    cdr_wrench_stamped,
    cdr_pose_stamped,
    cdr_transform_stamped,
    cdr_tf_message,
    cdr_joint_state,
    topics_toml,
    node_config,
    mechanism_file,
    damage_notation,
    catalogue_file,
    weights_json,
    model_bundle,
);

#[test]
fn the_allocation_bound_is_live() {
    assert!(installed(), "PeakAlloc is not the global allocator");
    let (v, peak) = largest_allocation(|| vec![7u8; 3 << 20]);
    assert!(peak >= 3 << 20, "a 3 MiB vector measured as {peak} bytes");
    drop(v);
    let r = catch_unwind(|| {
        leap_fuzz_checks::alloc::bounded("test", 1, 1024, || vec![0u8; 4096].len())
    });
    assert!(r.is_err(), "a 4 KiB allocation passed a 1 KiB bound");
}

#[test]
fn every_cut_and_many_flips_of_the_seed_leapbins_are_refused() {
    let seeds = files(&fuzz_dir().join("corpus/dataset_leapbin"));
    assert!(!seeds.is_empty());
    for f in seeds {
        let bytes = std::fs::read(&f).unwrap();
        let name = Path::new("seed.leapbin");
        assert!(leap_data::read_dataset_bytes(&bytes, name).is_ok(), "{f:?}");
        for cut in 0..bytes.len() {
            assert!(
                leap_data::read_dataset_bytes(&bytes[..cut], name).is_err(),
                "{f:?} cut at byte {cut} read"
            );
        }
        // Seeds spread over the file: cut and flipped positions both vary.
        for seed in 0..200u64 {
            let s = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15);
            leap_fuzz_checks::dataset::leapbin_damage_is_refused(&bytes, s);
        }
    }
}

#[test]
fn cuts_of_the_seed_bags_import_what_precedes_with_a_warning() {
    let seeds = files(&fuzz_dir().join("corpus/mcap_import"));
    assert!(!seeds.is_empty());
    let cfg =
        leap_bag::TopicsConfig::from_toml_str(leap_fuzz_checks::bag::TOPICS_TF_SERVO).unwrap();
    for f in seeds {
        let bytes = std::fs::read(&f).unwrap();
        let whole = leap_bag::import_bag_bytes(&bytes, &f, &cfg).unwrap();
        assert!(whole.report.rows > 0, "{f:?} imports no rows");
        let step = (bytes.len() / 150).max(1);
        let mut recovered = 0;
        // Spread over the file, and every cut in the footer and closing magic (a cut
        // there once imported as complete, without a warning).
        let tail = bytes.len().saturating_sub(40)..bytes.len();
        for cut in (0..bytes.len()).step_by(step).chain(tail) {
            leap_fuzz_checks::bag::mcap_cut_is_reported(&bytes, &cfg, cut);
            if leap_bag::import_bag_bytes(&bytes[..cut], &f, &cfg).is_ok_and(|b| b.report.rows > 0)
            {
                recovered += 1;
            }
        }
        assert!(recovered > 0, "{f:?}: no cut of the bag recovered any rows");
    }
}

/// Two samples per stream, far apart in time: the median period is the whole
/// span, so no gap is seen; the grid must still not grow beyond what the bag
/// justifies (it once interpolated ten million rows from a 7 kB bag); the same
/// bag is committed as `fuzz/regressions/mcap_import/sparse.mcap`.
#[test]
fn sparse_samples_far_apart_do_not_blow_up_the_grid() {
    use nalgebra::Isometry3;
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("sparse.mcap");
    let mut seg = leap_data::Segment::new("s1", "", true);
    for t in [0.0, 1e5] {
        seg.t_s.push(t);
        seg.poses.push(Isometry3::identity());
        seg.wrenches.push([1.0; 6]);
        seg.servo_rad.as_mut().unwrap().push(0.0);
    }
    leap_bag::export_bag(&[seg], None, &p, &leap_bag::ExportConfig::default()).unwrap();
    let bytes = std::fs::read(&p).unwrap();
    leap_fuzz_checks::check_for("mcap_import").unwrap()(&bytes);
    let cfg =
        leap_bag::TopicsConfig::from_toml_str(leap_fuzz_checks::bag::TOPICS_TF_SERVO).unwrap();
    let err = leap_bag::import_bag_bytes(&bytes, &p, &cfg)
        .unwrap_err()
        .to_string();
    assert!(err.contains("grid instants"), "{err}");
}

/// The lz4 seed is the zstd seed's messages re-chunked by the mcap crate's own
/// writer (make_fuzz_corpus): both decompressors must hand the importer the same
/// records, so the two import to the same rows.
#[test]
fn the_lz4_seed_imports_the_rows_of_the_zstd_seed() {
    let cfg =
        leap_bag::TopicsConfig::from_toml_str(leap_fuzz_checks::bag::TOPICS_TF_SERVO).unwrap();
    let read = |name: &str| {
        let p = fuzz_dir().join("corpus/mcap_import").join(name);
        let bytes = std::fs::read(&p).unwrap();
        leap_bag::import_bag_bytes(&bytes, &p, &cfg).unwrap()
    };
    let (lz4, zstd) = (read("lz4.mcap"), read("zstd.mcap"));
    assert!(lz4.report.rows > 0);
    assert_eq!(lz4.report.rows, zstd.report.rows);
    assert_eq!(lz4.segments, zstd.segments);
}
