//! Damaged and awkward bags: cut at many byte offsets, a corrupted chunk, timestamps out of
//! order, NaN and broken quaternions in tf, a non-CDR topic, a tf chain through several frames.
//! Everything must end in a report or a clear error, never a panic.

// Parallel arrays (time, pose, wrench) are compared index by index.
#![allow(clippy::needless_range_loop)]

use std::collections::BTreeMap;
use std::path::Path;

use leap_bag::cdr::{
    self, Header, Quaternion, TfMessage, Time, Transform, TransformStamped, Vector3, Wrench,
    WrenchStamped,
};
use leap_bag::export::schema_text;
use leap_bag::{export_bag, import_bag, BagError, ExportConfig, TopicsConfig};
use leap_data::Segment;
use nalgebra::{Isometry3, Translation3, UnitQuaternion};

fn dataset(n: usize) -> Segment {
    let mut s = Segment::new("s", "", false);
    for i in 0..n {
        let t = i as f64 / 100.0;
        s.t_s.push(t);
        s.poses.push(Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 0.1 + 0.01 * t.sin()),
            UnitQuaternion::from_euler_angles(0.1 * t.sin(), 0.0, 0.2 * t),
        ));
        s.wrenches.push([t, 0.0, 0.0, 0.0, 0.0, 1.0]);
    }
    s
}

const TOPICS: &str =
    "[pose]\nparent = \"hsa_base\"\nchild = \"hsa_top\"\n[wrench]\ntopic = \"/leap/wrench\"\n";

#[test]
fn cut_at_many_offsets_recovers_a_prefix_or_fails_clearly() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("full.mcap");
    let cfg = ExportConfig {
        chunk_size: 16 * 1024,
        ..Default::default()
    };
    export_bag(&[dataset(3000)], None, &bag, &cfg).unwrap();
    let bytes = std::fs::read(&bag).unwrap();
    let topics = TopicsConfig::from_toml_str(TOPICS).unwrap();
    let full = import_bag(&bag, &topics).unwrap();
    assert!(full.report.read.complete);
    assert_eq!(full.report.rows, 3000);
    let mut last = 0;
    let mut recovered_some = 0;
    for k in 0..=40 {
        let cut = bytes.len() * k / 41 + k; // also odd offsets, not just record boundaries
        let cut = cut.min(bytes.len() - 1);
        let p = dir.path().join("cut.mcap");
        std::fs::write(&p, &bytes[..cut]).unwrap();
        match import_bag(&p, &topics) {
            Ok(part) => {
                let r = &part.report;
                assert!(!r.read.complete, "cut {cut}");
                assert!(r.read.stopped_by.is_some(), "cut {cut}");
                // A cut in the summary section after the data keeps every row.
                assert!(
                    r.rows >= last && r.rows <= 3000,
                    "cut {cut}: {} rows",
                    r.rows
                );
                last = r.rows;
                recovered_some += 1;
                let seg = &part.segments[0];
                let f = &full.segments[0];
                for i in 0..seg.t_s.len() {
                    assert_eq!(seg.t_s[i], f.t_s[i]);
                    assert_eq!(seg.wrenches[i], f.wrenches[i]);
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
                    "cut {cut}: {e}"
                );
                assert_eq!(last, 0, "cut {cut} failed after a shorter cut worked: {e}");
            }
        }
    }
    assert!(
        recovered_some > 30,
        "only {recovered_some} of 41 cuts recovered anything"
    );
    assert!(last > 2500, "the longest cut recovered only {last} rows");
}

#[test]
fn corrupted_chunk_is_skipped_and_reading_resumes_after_it() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("c.mcap");
    let cfg = ExportConfig {
        chunk_size: 16 * 1024,
        compress: false,
        ..Default::default()
    };
    let data = dataset(2000);
    export_bag(std::slice::from_ref(&data), None, &bag, &cfg).unwrap();
    let clean = std::fs::read(&bag).unwrap();
    let topics = TopicsConfig::from_toml_str(TOPICS).unwrap();
    let full = import_bag(&bag, &topics).unwrap();
    assert!(full.report.read.skipped.is_empty());
    // Two kinds of damage in the middle: flipped bytes inside a chunk (its CRC fails, its length
    // still holds) and flipped bytes over a record header (the reader must scan for the next
    // chunk). Rows after the damage must come back, equal to the clean import's.
    let mid = clean.len() / 2;
    let header_at = chunk_offsets(&clean)
        .into_iter()
        .find(|&o| o > mid)
        .expect("a chunk after the middle");
    for (what, range) in [
        ("chunk body", mid..mid + 16),
        ("record header", header_at..header_at + 9),
    ] {
        let mut bytes = clean.clone();
        for b in &mut bytes[range] {
            *b ^= 0x5a;
        }
        std::fs::write(&bag, &bytes).unwrap();
        let part = import_bag(&bag, &topics).unwrap();
        let r = &part.report;
        assert!(!r.read.complete, "{what}");
        assert!(
            r.read.stopped_by.is_none(),
            "{what}: {:?}",
            r.read.stopped_by
        );
        assert!(!r.read.skipped.is_empty(), "{what}");
        let why = &r.read.skipped[0].reason;
        assert!(
            why.to_lowercase().contains("crc") || why.contains("resumed"),
            "{what}: {why}"
        );
        let text = r.to_string();
        assert!(
            text.contains("skipped") && text.contains("DAMAGED"),
            "{what}: {text}"
        );
        // One chunk (~16 KiB of ~2000 rows' messages) lost, the rest kept on both sides.
        assert!(
            r.rows > 1500 && r.rows < 2000,
            "{what}: {} rows recovered",
            r.rows
        );
        assert!(
            part.segments.len() >= 2,
            "{what}: the gap splits the output"
        );
        let last = part.segments.last().unwrap();
        let f = &full.segments[0];
        let n = f.t_s.len();
        let k = last.t_s.len();
        assert!(k > 100, "{what}: {k} rows after the damage");
        for i in 0..k {
            assert_eq!(last.t_s[i], f.t_s[n - k + i], "{what}");
            assert_eq!(last.wrenches[i], f.wrenches[n - k + i], "{what}");
        }
    }
}

/// File offsets of the top-level chunk records of an MCAP file (opcode 0x06).
fn chunk_offsets(bytes: &[u8]) -> Vec<usize> {
    let mut at = 8;
    let mut out = Vec::new();
    while at + 9 <= bytes.len() {
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
        if bytes[at] == 0x06 {
            out.push(at);
        }
        at += 9 + len;
    }
    out
}

/// A hand-built bag with the given (topic, type, encoding, [(log_ns, payload)]).
/// (topic, type, message encoding, [(log time ns, payload)]).
type Channel<'a> = (&'a str, &'a str, &'a str, Vec<(u64, Vec<u8>)>);

fn write_bag(path: &Path, channels: &[Channel<'_>]) {
    let f = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = mcap::WriteOptions::new().profile("ros2").create(f).unwrap();
    for (topic, ty, enc, msgs) in channels {
        let text = schema_text(ty).unwrap_or_default();
        let sid = w.add_schema(ty, "ros2msg", text.as_bytes()).unwrap();
        let cid = w.add_channel(sid, topic, enc, &BTreeMap::new()).unwrap();
        for (i, (t, data)) in msgs.iter().enumerate() {
            w.write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: cid,
                    sequence: i as u32,
                    log_time: *t,
                    publish_time: *t,
                },
                data,
            )
            .unwrap();
        }
    }
    w.finish().unwrap();
}

fn tf(t_ns: i64, edges: &[(&str, &str, [f64; 3], Quaternion)]) -> Vec<u8> {
    cdr::encode(&TfMessage {
        transforms: edges
            .iter()
            .map(|(p, c, x, q)| TransformStamped {
                header: Header {
                    stamp: Time::from_nanos(t_ns),
                    frame_id: p.to_string(),
                },
                child_frame_id: c.to_string(),
                transform: Transform {
                    translation: Vector3::from_array(*x),
                    rotation: *q,
                },
            })
            .collect(),
    })
}

fn wrench(t_ns: i64, fx: f64) -> Vec<u8> {
    cdr::encode(&WrenchStamped {
        header: Header {
            stamp: Time::from_nanos(t_ns),
            frame_id: "base".into(),
        },
        wrench: Wrench::from_array([fx, 0.0, 0.0, 0.0, 0.0, 0.0]),
    })
}

const ID: Quaternion = Quaternion {
    x: 0.0,
    y: 0.0,
    z: 0.0,
    w: 1.0,
};

#[test]
fn out_of_order_stamps_nan_bad_quaternion_and_a_frame_chain() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("x.mcap");
    let ms = 1_000_000i64;
    // Chain: base <-static- mount -dyn-> ... : T_base_top = inv(T_mount_base) * T_mount_marker * T_marker_top
    let mut tf_msgs = Vec::new();
    let mut w_msgs = Vec::new();
    for i in 0..200i64 {
        let t = i * 5 * ms;
        let z = 0.1 + i as f64 * 1e-4;
        let mut q = ID;
        let mut x = [0.0, 0.0, z];
        if i == 50 {
            x[0] = f64::NAN;
        }
        if i == 60 {
            q = Quaternion {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                w: 0.5,
            };
        }
        tf_msgs.push((t as u64, tf(t, &[("mount", "marker", x, q)])));
        // Wrench stamps: messages 100 and 101 arrive swapped.
        let j = match i {
            100 => 101,
            101 => 100,
            j => j,
        };
        w_msgs.push((t as u64, wrench(j * 5 * ms, j as f64)));
    }
    let statics = vec![(
        0u64,
        tf(
            0,
            &[
                ("mount", "hsa_base", [0.0, 0.0, -1.0], ID),
                ("marker", "hsa_top", [0.0, 0.0, 0.5], ID),
            ],
        ),
    )];
    write_bag(
        &bag,
        &[
            ("/tf", "tf2_msgs/msg/TFMessage", "cdr", tf_msgs),
            ("/tf_static", "tf2_msgs/msg/TFMessage", "cdr", statics),
            ("/w", "geometry_msgs/msg/WrenchStamped", "cdr", w_msgs),
        ],
    );
    let cfg = TopicsConfig::from_toml_str(
        "[pose]\nparent = \"hsa_base\"\nchild = \"hsa_top\"\n[wrench]\ntopic = \"/w\"\n",
    )
    .unwrap();
    let out = import_bag(&bag, &cfg).unwrap();
    let r = &out.report;
    let tfr = r.topics.iter().find(|t| t.topic == "/tf").unwrap();
    assert_eq!(tfr.skipped.get("non-finite value"), Some(&1), "{r}");
    assert_eq!(
        tfr.skipped.get("quaternion norm far from 1"),
        Some(&1),
        "{r}"
    );
    let ws = r.streams.iter().find(|s| s.name == "/w").unwrap();
    assert_eq!(ws.out_of_order, 1, "{r}");
    let seg = &out.segments[0];
    for i in 0..seg.t_s.len() {
        // Sorted back into order, fx equals the message index = t / 5 ms.
        let expect_fx = seg.t_s[i] / 0.005;
        assert!(
            (seg.wrenches[i][0] - expect_fx).abs() < 1e-9,
            "at {}",
            seg.t_s[i]
        );
        // z of top in base: +1 (base below mount) + z(marker) + 0.5
        let z = 0.1 + expect_fx * 1e-4 + 1.5;
        assert!((seg.poses[i].translation.vector.z - z).abs() < 1e-9);
    }
    // The dropped NaN and quaternion messages leave 10 ms holes, within 3 x 5 ms: no gap.
    assert!(r.gaps.is_empty(), "{r}");

    // "drop" instead of "sort": the late message is dropped and counted.
    let cfg = TopicsConfig::from_toml_str("[time]\nnon_monotonic = \"drop\"\n[pose]\nparent = \"hsa_base\"\nchild = \"hsa_top\"\n[wrench]\ntopic = \"/w\"\n").unwrap();
    let r = import_bag(&bag, &cfg).unwrap().report;
    let ws = r.streams.iter().find(|s| s.name == "/w").unwrap();
    assert_eq!(ws.dropped_out_of_order, 1, "{r}");
}

#[test]
fn non_cdr_topic_and_disconnected_frames_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("y.mcap");
    let tfs: Vec<(u64, Vec<u8>)> = (0..10)
        .map(|i| {
            (
                i * 10_000_000,
                tf(
                    i as i64 * 10_000_000,
                    &[("a", "b", [0.0; 3], ID), ("c", "d", [0.0; 3], ID)],
                ),
            )
        })
        .collect();
    write_bag(
        &bag,
        &[
            ("/tf", "tf2_msgs/msg/TFMessage", "cdr", tfs),
            (
                "/w",
                "geometry_msgs/msg/WrenchStamped",
                "json",
                vec![(0, b"{}".to_vec())],
            ),
        ],
    );
    let cfg = TopicsConfig::from_toml_str(
        "[pose]\nparent = \"a\"\nchild = \"d\"\n[wrench]\ntopic = \"/w\"\n",
    )
    .unwrap();
    let e = import_bag(&bag, &cfg).unwrap_err();
    assert!(matches!(e, BagError::WrongEncoding { .. }), "{e}");
    assert!(e.to_string().contains("/w") && e.to_string().contains("json"));

    let bag2 = dir.path().join("z.mcap");
    let tfs: Vec<(u64, Vec<u8>)> = (0..10)
        .map(|i| {
            (
                i * 10_000_000,
                tf(
                    i as i64 * 10_000_000,
                    &[("a", "b", [0.0; 3], ID), ("c", "d", [0.0; 3], ID)],
                ),
            )
        })
        .collect();
    let ws: Vec<(u64, Vec<u8>)> = (0..10)
        .map(|i| (i * 10_000_000, wrench(i as i64 * 10_000_000, 0.0)))
        .collect();
    write_bag(
        &bag2,
        &[
            ("/tf", "tf2_msgs/msg/TFMessage", "cdr", tfs),
            ("/w", "geometry_msgs/msg/WrenchStamped", "cdr", ws),
        ],
    );
    let e = import_bag(&bag2, &cfg).unwrap_err();
    assert!(matches!(e, BagError::TfDisconnected { .. }), "{e}");
    assert!(
        e.to_string().contains("`a`") && e.to_string().contains("`c`"),
        "{e}"
    );
}

#[test]
fn not_an_mcap_file_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("notes.mcap");
    std::fs::write(&p, b"SQLite format 3\0 and so on").unwrap();
    let cfg = TopicsConfig::from_toml_str(TOPICS).unwrap();
    let e = import_bag(&p, &cfg).unwrap_err();
    assert!(matches!(e, BagError::NotMcap { .. }), "{e}");
    assert!(e.to_string().contains("notes.mcap"));
}
