//! Import a bag written by a tool that is not this project: the Python `rosbags` package
//! (tests/gen_bag.py). Checks values against the generator's analytic signals, the 100 Hz grid,
//! the reported wrench dropout and the counted NaN message.
//!
//! Needs `python3` with pip. When `rosbags` (0.11 or newer) is not importable, the test
//! installs it privately under cargo's target dir (`pip install --target`), so `cargo test`
//! on a fresh machine needs nothing else. Without python3, or when that install fails, this
//! test FAILS, on purpose, so CI cannot pass by silently not running it; set
//! LEAP_SKIP_PY_TESTS=1 to skip.

// Parallel arrays (time, pose, wrench) are compared index by index.
#![allow(clippy::needless_range_loop)]

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use leap_bag::{import_bag, BagError, TopicsConfig};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};

const T0_NS: i64 = 1_765_000_000_000_000_000;
const LATENCY_NS: i64 = 2_000_000;

/// A `python3` command that can import rosbags: the machine's own, or with a private copy
/// installed once under cargo's target dir and put on PYTHONPATH.
fn python() -> Command {
    static PYTHONPATH: OnceLock<Option<PathBuf>> = OnceLock::new();
    let extra = PYTHONPATH.get_or_init(|| {
        let has = Command::new("python3")
            .args(["-c", "import rosbags"])
            .output()
            .map(|o| o.status.success())
            .unwrap_or(false);
        if has {
            return None;
        }
        let target = Path::new(env!("CARGO_TARGET_TMPDIR")).join("pydeps");
        let probe = Command::new("python3")
            .args(["-c", "import rosbags"])
            .env("PYTHONPATH", &target)
            .output()
            .map(|o| o.status.success())
            .unwrap_or(false);
        if !probe {
            let out = Command::new("python3")
                .args([
                    "-m",
                    "pip",
                    "install",
                    "--quiet",
                    "--disable-pip-version-check",
                ])
                .arg("--target")
                .arg(&target)
                .arg("rosbags>=0.11")
                .output()
                .unwrap_or_else(|e| panic!("cannot run python3 -m pip ({e})"));
            assert!(
                out.status.success(),
                "installing rosbags for the independent-writer test failed: {}\n\
                 (install it with `python3 -m pip install 'rosbags>=0.11'`, or set \
                 LEAP_SKIP_PY_TESTS=1 to skip)",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        Some(target)
    });
    let mut cmd = Command::new("python3");
    if let Some(path) = extra {
        cmd.env("PYTHONPATH", path);
    }
    cmd
}

/// Runs gen_bag.py into a fresh temp dir; None when skipping is requested.
fn generate(seconds: f64) -> Option<(tempfile::TempDir, PathBuf)> {
    if std::env::var("LEAP_SKIP_PY_TESTS").as_deref() == Ok("1") {
        eprintln!("LEAP_SKIP_PY_TESTS=1: skipping the independent-writer (rosbags) test");
        return None;
    }
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/gen_bag.py");
    let dir = tempfile::tempdir().unwrap();
    let bag_dir = dir.path().join("bag");
    let out = python()
        .arg(&script)
        .arg(&bag_dir)
        .arg(seconds.to_string())
        .output()
        .unwrap_or_else(|e| {
            panic!(
                "cannot run python3 ({e}); the independent-writer test needs python3 with \
                 `pip install rosbags` (or set LEAP_SKIP_PY_TESTS=1 to skip it)"
            )
        });
    assert!(
        out.status.success(),
        "{} failed: {}\nthe independent-writer test needs python3 with `pip install rosbags` \
         (or set LEAP_SKIP_PY_TESTS=1 to skip it)",
        script.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    Some((dir, bag_dir))
}

/// gen_bag.py's top_in_base(t).
fn top_in_base(t: f64) -> Isometry3<f64> {
    let p = Translation3::new(
        0.01 * (1.3 * t).sin(),
        -0.005 * (0.7 * t).cos(),
        0.10 + 0.01 * (0.5 * t).sin(),
    );
    let axis = Vector3::new(0.3, -0.2, 0.93).normalize();
    let ang = 0.4 * (0.9 * t).sin();
    let s = (ang / 2.0).sin();
    let q = UnitQuaternion::from_quaternion(Quaternion::new(
        (ang / 2.0).cos(),
        axis.x * s,
        axis.y * s,
        axis.z * s,
    ));
    Isometry3::from_parts(p, q)
}

fn wrench(t: f64) -> [f64; 6] {
    [
        2.0 * t.sin(),
        -1.0 + 0.5 * (2.0 * t).cos(),
        -5.0 + t,
        0.01 * t,
        0.02 * t.sin(),
        -0.03,
    ]
}

const TF_TOPICS: &str = r#"
[time]
grid_hz = 100.0
[pose]
parent = "hsa_base"
child = "hsa_top"
[wrench]
topic = "/ft/wrench"
frame = "ft_sensor"
[servo]
topic = "/servo/joint_states"
joint = "servo_joint"
[metadata]
specimen = "rosbags-gen"
damage = "HC B3"
"#;

#[test]
fn rosbags_written_bag_imports_with_gap_and_nan_reported() {
    let Some((_dir, bag)) = generate(5.0) else {
        return;
    };
    let cfg = TopicsConfig::from_toml_str(TF_TOPICS).unwrap();
    // The bag directory (metadata.yaml + .mcap) is accepted as rosbag2 users pass it.
    let imported = import_bag(&bag, &cfg).unwrap();
    let r = &imported.report;
    eprintln!("{r}");
    assert!(r.read.complete);
    assert_eq!(r.t0_ns, T0_NS);

    // Topic counts: 1801 tf messages at 360 Hz carrying 2 transforms each.
    let topic = |name: &str| r.topics.iter().find(|t| t.topic == name).unwrap();
    assert_eq!(topic("/tf").messages, 1801);
    assert_eq!(topic("/tf").samples, 3602);
    assert_eq!(topic("/tf_static").samples, 1);
    let w = topic("/ft/wrench");
    // 108 messages in the [2.0, 2.3) s dropout were never written; one of the rest is NaN.
    assert_eq!(w.messages, 1801 - 108);
    assert_eq!(w.skipped.get("non-finite value"), Some(&1), "{w:?}");
    assert_eq!(w.samples, 1801 - 108 - 1);
    assert_eq!(w.frame_ids, vec!["ft_sensor".to_string()]);
    assert!(r
        .unmapped_topics
        .iter()
        .any(|(t, ty, n)| t == "/camera/hsa_pose"
            && ty == "geometry_msgs/msg/PoseStamped"
            && *n == 501));

    // Exactly one gap, in the wrench stream, bracketing the dropout.
    assert_eq!(r.gaps.len(), 1, "{r}");
    let g = &r.gaps[0];
    assert_eq!(g.stream, "/ft/wrench");
    assert!((g.from_s - 719.0 / 360.0).abs() < 1e-6, "{g:?}");
    assert!((g.to_s - 828.0 / 360.0).abs() < 1e-6, "{g:?}");

    // Two runs on the 100 Hz grid: 0.00..1.99 s and 2.30..5.00 s.
    assert_eq!(r.runs.len(), 2, "{r}");
    assert_eq!(r.runs[0].rows, 200);
    assert!((r.runs[1].from_s - 2.30).abs() < 1e-9);
    assert!((r.runs[1].to_s - 5.00).abs() < 1e-9);
    assert_eq!(r.rows, 200 + 271);

    // The NaN message (index 500, t = 1.389 s) lies between grid points: its neighbours are
    // interpolated over 2 periods, still within the 3-period maximum gap, so no extra split.
    // leap-data splits a segment at a time jump over 5 median periods, so the two runs come
    // back as two segments of the same specimen and damage.
    let lens: Vec<usize> = imported.segments.iter().map(|s| s.t_s.len()).collect();
    assert_eq!(lens, vec![200, 271], "segments split at the gap");
    for seg in &imported.segments {
        assert_eq!(seg.specimen, "rosbags-gen");
        assert_eq!(seg.damage, "HC B3");
        let servo = seg.servo_rad.as_ref().unwrap();
        for i in 0..seg.t_s.len() {
            let t = seg.t_s[i];
            let k = (t * 100.0).round();
            assert!((t - k / 100.0).abs() < 1e-9, "off-grid t {t}");
            let e = top_in_base(t);
            let p = &seg.poses[i];
            // world->hsa_top at 360 Hz, composed with the inverse of static world->hsa_base:
            // slerp between samples 2.8 ms apart is within 1e-6 of the analytic pose.
            assert!(
                (p.translation.vector - e.translation.vector).norm() < 2e-6,
                "pose at {t}"
            );
            assert!(p.rotation.angle_to(&e.rotation) < 2e-6, "rotation at {t}");
            let ew = wrench(t);
            for c in 0..6 {
                assert!(
                    (seg.wrenches[i][c] - ew[c]).abs() < 1e-4,
                    "wrench[{c}] at {t}"
                );
            }
            // Servo at 50 Hz: linear interpolation of 1.2 sin(0.4 t) errs below 1e-5.
            assert!(
                (servo[i] - 1.2 * (0.4 * t).sin()).abs() < 1e-5,
                "servo at {t}"
            );
        }
    }
}

#[test]
fn rosbags_bag_second_pose_source_and_log_times() {
    let Some((_dir, bag)) = generate(5.0) else {
        return;
    };
    // The 100 Hz PoseStamped source, on the bag's log times (2 ms after the header stamps).
    let cfg = TopicsConfig::from_toml_str(
        r#"
[time]
stamps = "log"
[pose]
topic = "/camera/hsa_pose"
[wrench]
topic = "/ft/wrench"
"#,
    )
    .unwrap();
    let imported = import_bag(&bag, &cfg).unwrap();
    let r = &imported.report;
    assert_eq!(r.t0_ns, T0_NS + LATENCY_NS);
    assert_eq!(r.gaps.len(), 1);
    let seg = &imported.segments[0];
    assert!(seg.servo_rad.is_none());
    for i in 0..seg.t_s.len() {
        let t = seg.t_s[i];
        // The 100 Hz grid falls on the camera's samples exactly.
        let e = top_in_base(t);
        assert!((seg.poses[i].translation.vector - e.translation.vector).norm() < 1e-12);
        assert!(seg.poses[i].rotation.angle_to(&e.rotation) < 1e-9);
    }

    // A clock offset shifts that stream: the camera said to be 5 ms late moves t0 by 5 ms.
    let cfg2 = TopicsConfig::from_toml_str(
        "[pose]\ntopic = \"/camera/hsa_pose\"\nclock_offset_s = 0.005\n[wrench]\ntopic = \"/ft/wrench\"\n",
    )
    .unwrap();
    let r2 = import_bag(&bag, &cfg2).unwrap().report;
    assert_eq!(r2.t0_ns, T0_NS + 5_000_000);
}

#[test]
fn rosbags_bag_bad_mappings_name_the_topic_or_frame() {
    let Some((_dir, bag)) = generate(1.0) else {
        return;
    };
    let wrong_type = TopicsConfig::from_toml_str(
        "[pose]\ntopic = \"/camera/hsa_pose\"\n[wrench]\ntopic = \"/servo/joint_states\"\n",
    )
    .unwrap();
    let e = import_bag(&bag, &wrong_type).unwrap_err();
    assert!(matches!(e, BagError::WrongType { .. }), "{e}");
    let msg = e.to_string();
    assert!(
        msg.contains("/servo/joint_states") && msg.contains("sensor_msgs/msg/JointState"),
        "{msg}"
    );

    let missing_frame = TopicsConfig::from_toml_str(
        "[pose]\nparent = \"hsa_base\"\nchild = \"hsa_tip\"\n[wrench]\ntopic = \"/ft/wrench\"\n",
    )
    .unwrap();
    let e = import_bag(&bag, &missing_frame).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, BagError::MissingFrame { .. }), "{msg}");
    assert!(msg.contains("hsa_tip") && msg.contains("hsa_top"), "{msg}");

    let missing_topic = TopicsConfig::from_toml_str(
        "[pose]\ntopic = \"/camera/hsa_pose\"\n[wrench]\ntopic = \"/ft/wrnch\"\n",
    )
    .unwrap();
    let e = import_bag(&bag, &missing_topic).unwrap_err();
    assert!(e.to_string().contains("/ft/wrnch"), "{e}");

    let missing_joint = TopicsConfig::from_toml_str(
        "[pose]\ntopic = \"/camera/hsa_pose\"\n[wrench]\ntopic = \"/ft/wrench\"\n[servo]\ntopic = \"/servo/joint_states\"\njoint = \"wrist\"\n",
    )
    .unwrap();
    let e = import_bag(&bag, &missing_joint).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("wrist") && msg.contains("servo_joint"),
        "{msg}"
    );
}

#[test]
fn rosbags_bag_cut_short_is_reported_not_panicked() {
    let Some((_dir, bag)) = generate(1.0) else {
        return;
    };
    let mcap = leap_bag::import::resolve_bag_path(&bag).unwrap();
    let bytes = std::fs::read(&mcap).unwrap();
    let cfg = TopicsConfig::from_toml_str(TF_TOPICS).unwrap();
    let full = import_bag(&mcap, &cfg).unwrap();
    let full_seg = &full.segments[0];
    // rosbags writes one uncompressed chunk without a CRC for this short bag, so the reader can
    // recover the records of a chunk cut short up to the cut.
    let mut last_rows = 0;
    for frac in [0.0, 0.01, 0.1, 0.3, 0.5, 0.9, 0.999] {
        let cut = (bytes.len() as f64 * frac) as usize;
        let p = _dir.path().join(format!("cut{cut}.mcap"));
        std::fs::write(&p, &bytes[..cut]).unwrap();
        match import_bag(&p, &cfg) {
            Ok(part) => {
                let r = &part.report;
                assert!(!r.read.complete, "cut at {cut} must be reported incomplete");
                assert!(r.read.stopped_by.is_some());
                assert!(r.warnings.iter().any(|w| w.contains("truncated")), "{r}");
                assert!(
                    r.rows >= last_rows,
                    "a longer prefix recovers no fewer rows"
                );
                last_rows = r.rows;
                // What is recovered is the same data as in the full bag.
                let seg = &part.segments[0];
                for i in 0..seg.t_s.len() {
                    assert_eq!(seg.t_s[i], full_seg.t_s[i]);
                    assert_eq!(seg.wrenches[i], full_seg.wrenches[i]);
                }
            }
            Err(e) => {
                assert!(
                    matches!(
                        e,
                        BagError::NotMcap { .. }
                            | BagError::MissingTopic { .. }
                            | BagError::MissingFrame { .. }
                            | BagError::Align { .. }
                            | BagError::NothingAligned { .. }
                    ),
                    "cut at {cut}: {e}"
                );
                assert_eq!(
                    last_rows, 0,
                    "cut at {cut} failed after a shorter cut succeeded: {e}"
                );
            }
        }
    }
    assert!(
        last_rows > 50,
        "a 99.9% prefix must recover most rows, got {last_rows}"
    );
}

/// The other direction: a bag this project exported, read by `rosbags` (tests/read_bag.py),
/// which builds its message types from the bag's own schema texts.
#[test]
fn export_is_readable_by_rosbags() {
    if std::env::var("LEAP_SKIP_PY_TESTS").as_deref() == Ok("1") {
        eprintln!("LEAP_SKIP_PY_TESTS=1: skipping the rosbags reader test");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("export.mcap");
    let mut seg = leap_data::Segment::new("s", "B C0", true);
    for i in 0..50 {
        let t = i as f64 / 100.0;
        seg.t_s.push(t);
        seg.poses.push(top_in_base(t));
        seg.wrenches.push(wrench(t));
        seg.servo_rad.as_mut().unwrap().push(0.25 * t);
    }
    let cfg = leap_bag::ExportConfig::default();
    let preds = vec![seg
        .wrenches
        .iter()
        .map(|w| w.map(|x| -x))
        .collect::<Vec<_>>()];
    leap_bag::export_bag(std::slice::from_ref(&seg), Some(&preds), &bag, &cfg).unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/read_bag.py");
    let out = python()
        .arg(&script)
        .arg(&bag)
        .output()
        .unwrap_or_else(|e| panic!("cannot run python3 ({e}); needs `pip install rosbags`"));
    assert!(
        out.status.success(),
        "{} failed: {}\n(needs python3 with `pip install rosbags`, or LEAP_SKIP_PY_TESTS=1)",
        script.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let topics = &v["topics"];
    assert_eq!(topics["/tf"]["type"], "tf2_msgs/msg/TFMessage");
    assert_eq!(topics["/tf"]["count"], 50);
    assert_eq!(topics["/leap/wrench"]["count"], 50);
    assert_eq!(topics["/leap/wrench_predicted"]["count"], 50);
    assert_eq!(
        topics["/leap/joint_states"]["type"],
        "sensor_msgs/msg/JointState"
    );
    let tf = &v["first"]["/tf"];
    assert_eq!(tf["parent"], "hsa_base");
    assert_eq!(tf["child"], "hsa_top");
    assert_eq!(tf["stamp_ns"].as_i64().unwrap(), cfg.t0_ns);
    let p0 = top_in_base(0.0);
    for k in 0..3 {
        assert!((tf["p"][k].as_f64().unwrap() - p0.translation.vector[k]).abs() < 1e-15);
    }
    let w = &v["first"]["/leap/wrench"]["w"];
    let wp = &v["first"]["/leap/wrench_predicted"]["w"];
    for k in 0..6 {
        assert_eq!(w[k].as_f64().unwrap(), wrench(0.0)[k]);
        assert_eq!(wp[k].as_f64().unwrap(), -wrench(0.0)[k]);
    }
    assert_eq!(v["first"]["/leap/joint_states"]["name"][0], "servo");
    // The rosbag2 metadata record parses as YAML and agrees with the bag.
    assert_eq!(v["rosbag2_message_count"], 200);
    assert_eq!(v["rosbag2_topics"].as_array().unwrap().len(), 4);
}
