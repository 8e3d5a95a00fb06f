//! Writes the seed corpora under `fuzz/corpus/<target>/` from the project's own
//! writers (dataset writers, bag exporter, CDR encoder, model save, weights
//! save, mechanism writer), so the fuzzer starts from valid files and mutates
//! inward. Deterministic: rerunning rewrites the same bytes.
//!
//! `cargo run -p leap-fuzz-checks --example make_fuzz_corpus [ROOT]` (ROOT
//! defaults to the workspace root).

use std::path::{Path, PathBuf};

use leap_bag::cdr::{
    encode, Header, JointState, Point, Pose, PoseStamped, Quaternion, TfMessage, Time, Transform,
    TransformStamped, Vector3, Wrench, WrenchStamped,
};
use leap_bag::{export_bag, ExportConfig};
use leap_data::wrist::{write_wrist_csv, HsaLabel, WristSegment};
use leap_data::{write_segments, Format, Segment};
use leap_fuzz_checks::bag::{TOPICS_POSE_TOPIC, TOPICS_TF, TOPICS_TF_SERVO};
use leap_fuzz_checks::method::join_bundle;
use leap_hsa::{catalogue_to_json, embedded_catalogue, EMBEDDED_CATALOGUE_JSON};
use leap_mechanism::Mechanism;
use leap_method::synthetic::SyntheticProblem;
use leap_method::{
    adapt_guarded, Activation, EnsembleConfig, GuardConfig, LeapModel, ModelConfig, NoProgress,
    TrainConfig, Window,
};
use leap_ros2::online::OnlineNodeConfig;
use leap_ros2::NodeConfig;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3 as NaVector3};

fn segment(specimen: &str, damage: &str, n: usize, servo: bool, phase: f64) -> Segment {
    let mut s = Segment::new(specimen, damage, servo);
    for i in 0..n {
        let t = i as f64 / 100.0;
        s.t_s.push(t);
        s.poses.push(Isometry3::from_parts(
            Translation3::new(0.01 * (t + phase).sin(), 0.002 * t, 0.1),
            UnitQuaternion::from_axis_angle(&NaVector3::x_axis(), 0.3 * (t + phase).sin()),
        ));
        s.wrenches
            .push([t.sin(), -t, 3.0 + phase, 0.1 * t.cos(), 0.0, -0.02 * t]);
        if let Some(v) = s.servo_rad.as_mut() {
            v.push(0.5 * (t + phase).sin());
        }
    }
    s
}

/// A wrist segment of `n` rows at 100 Hz; slot 1 carries `damage`.
fn wrist_segment(slots: usize, damage: &str, n: usize, phase: f64) -> WristSegment {
    let mut s = WristSegment {
        hsas: (0..slots)
            .map(|i| HsaLabel {
                specimen: format!("hsa{i}"),
                damage: if i == 1 { damage.into() } else { String::new() },
                repairs: String::new(),
            })
            .collect(),
        ..WristSegment::default()
    };
    for i in 0..n {
        let t = i as f64 / 100.0 + phase;
        s.t_s.push(t);
        s.t_base_platform.push(Isometry3::from_parts(
            Translation3::new(0.002 * t.sin(), -0.001 * t, 0.12),
            UnitQuaternion::from_axis_angle(&NaVector3::y_axis(), 0.2 * t.cos()),
        ));
        s.servo_rad
            .push((0..slots).map(|k| 0.3 * (t + k as f64).sin()).collect());
        s.base_wrench
            .push([0.5 * t, -1.0, 4.0 + t, 0.01, -0.02 * t, 0.003]);
    }
    s
}

fn put(root: &Path, target: &str, name: &str, bytes: &[u8]) {
    let dir = root.join("fuzz/corpus").join(target);
    std::fs::create_dir_all(&dir).expect("corpus folder");
    std::fs::write(dir.join(name), bytes).expect("corpus file");
}

fn via_file(format: Format, segments: &[Segment]) -> Vec<u8> {
    let dir = tempfile::tempdir().expect("temp folder");
    let p = dir.path().join(format!("seed.{}", format.extension()));
    write_segments(&p, format, segments).expect("seed dataset");
    std::fs::read(p).expect("seed dataset bytes")
}

fn header(frame: &str, ns: i64) -> Header {
    Header {
        stamp: Time::from_nanos(ns),
        frame_id: frame.into(),
    }
}

fn transform(child: &str, ns: i64) -> TransformStamped {
    TransformStamped {
        header: header("hsa_base", ns),
        child_frame_id: child.into(),
        transform: Transform {
            translation: Vector3::from_array([0.01, -0.002, 0.1]),
            rotation: Quaternion {
                x: 0.0,
                y: 0.0,
                z: 0.6,
                w: 0.8,
            },
        },
    }
}

/// Zeroes the uncompressed-data CRC of every top-level chunk record.
/// The same schemas, channels and messages in lz4 chunks of 2 kB.
fn rechunked_lz4(bag: &[u8]) -> Vec<u8> {
    use std::collections::BTreeMap;
    let mut out = std::io::Cursor::new(Vec::new());
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .compression(Some(mcap::Compression::Lz4))
        .chunk_size(Some(2048))
        .create(&mut out)
        .expect("lz4 writer");
    let mut channels: BTreeMap<u16, u16> = BTreeMap::new();
    for m in mcap::MessageStream::new(bag).expect("seed bag reads") {
        let m = m.expect("seed bag message");
        let id = match channels.get(&m.channel.id) {
            Some(&id) => id,
            None => {
                let sid = match &m.channel.schema {
                    Some(s) => w.add_schema(&s.name, &s.encoding, &s.data).expect("schema"),
                    None => 0,
                };
                let id = w
                    .add_channel(
                        sid,
                        &m.channel.topic,
                        &m.channel.message_encoding,
                        &m.channel.metadata,
                    )
                    .expect("channel");
                channels.insert(m.channel.id, id);
                id
            }
        };
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: id,
                sequence: m.sequence,
                log_time: m.log_time,
                publish_time: m.publish_time,
            },
            &m.data,
        )
        .expect("message");
    }
    w.finish().expect("lz4 bag closes");
    drop(w);
    out.into_inner()
}

fn without_chunk_crcs(mut b: Vec<u8>) -> Vec<u8> {
    let mut at = 8usize;
    while at + 9 <= b.len() {
        let op = b[at];
        let len = u64::from_le_bytes(b[at + 1..at + 9].try_into().unwrap()) as usize;
        if op == 0x06 {
            // start_time, end_time, uncompressed_size (u64 each), then the CRC.
            let crc = at + 9 + 24;
            b[crc..crc + 4].fill(0);
        }
        if op == 0x02 {
            break; // footer
        }
        at += 9 + len;
    }
    b
}

fn main() {
    let root = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR"))
                .join("../..")
                .canonicalize()
                .expect("workspace root")
        });

    // Datasets: two segments (servo and none, damaged and intact), both forms.
    let with_servo = [segment("s1", "VC A1, HC B3", 12, true, 0.2)];
    let mixed = [
        // Servo first: the CSV header follows the first row.
        segment("s2", "B C0", 6, true, 0.5),
        segment("s1", "", 6, false, 0.0),
    ];
    for (name, segs) in [("servo", &with_servo[..]), ("mixed", &mixed[..])] {
        put(
            &root,
            "dataset_csv",
            &format!("{name}.csv"),
            &via_file(Format::Csv, segs),
        );
        put(
            &root,
            "dataset_leapbin",
            &format!("{name}.leapbin"),
            &via_file(Format::Binary, segs),
        );
    }
    // What people write by hand: columns reordered, spaces, an extra channel.
    put(
        &root,
        "dataset_csv",
        "hand_written.csv",
        b"specimen,damage,t_s,px_m,py_m,pz_m,qw,qx,qy,qz,fx_n,fy_n,fz_n,tx_nm,ty_nm,tz_nm,temp_c\n\
          a,\"VC A1, B A2\",0, 0,0,0.1,1,0,0,0,1,2,3,0.1,0.2,0.3,21\n\
          a,\"VC A1, B A2\",0.01,0,0,0.1,0.7071068,0.7071068,0,0,1,2,3,0.1,0.2,0.3,21\n",
    );

    // Bags from the exporter: tf + wrench + joint states, compressed or not,
    // small chunks so a cut loses only a part.
    let dir = tempfile::tempdir().expect("temp folder");
    for (name, compress) in [("plain", false), ("zstd", true)] {
        let p = dir.path().join(format!("{name}.mcap"));
        let cfg = ExportConfig {
            compress,
            chunk_size: 2048,
            ..ExportConfig::default()
        };
        let seg = segment("s1", "VC A1", 12, true, 0.1);
        export_bag(std::slice::from_ref(&seg), None, &p, &cfg).expect("seed bag");
        let bytes = std::fs::read(&p).unwrap();
        put(&root, "mcap_import", &format!("{name}.mcap"), &bytes);
        if compress {
            // The exporter writes zstd only; the reader also takes lz4 (other
            // MCAP writers use it), so the same messages re-chunked with lz4 by
            // the mcap crate's writer seed that decoder too.
            put(&root, "mcap_import", "lz4.mcap", &rechunked_lz4(&bytes));
        }
        if !compress {
            // Chunk CRC 0 means "not checked" (MCAP spec): mutations inside the
            // chunk then reach the record parser, CDR decoder and alignment
            // instead of all stopping at the CRC.
            put(
                &root,
                "mcap_import",
                "plain_no_crc.mcap",
                &without_chunk_crcs(bytes),
            );
        }
    }

    // CDR messages of each type the import decodes.
    let ws = WrenchStamped {
        header: header("ft_sensor", 1_700_000_000_123_456_789),
        wrench: Wrench {
            force: Vector3::from_array([1.0, -2.0, 3.5]),
            torque: Vector3::from_array([0.01, -0.02, 0.03]),
        },
    };
    put(&root, "cdr_wrench_stamped", "wrench.cdr", &encode(&ws));
    let ps = PoseStamped {
        header: header("mocap", 1_700_000_000_000_000_000),
        pose: Pose {
            position: Point(Vector3::from_array([0.0, 0.01, 0.1])),
            orientation: Quaternion {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                w: 1.0,
            },
        },
    };
    put(&root, "cdr_pose_stamped", "pose.cdr", &encode(&ps));
    put(
        &root,
        "cdr_transform_stamped",
        "transform.cdr",
        &encode(&transform("hsa_top", 5)),
    );
    let tf = TfMessage {
        transforms: vec![transform("hsa_top", 7), transform("hsa_mid", 8)],
    };
    put(&root, "cdr_tf_message", "tf.cdr", &encode(&tf));
    let js = JointState {
        header: header("", 9),
        name: vec!["servo".into(), "other".into()],
        position: vec![0.5, -1.0],
        velocity: vec![],
        effort: vec![0.1, 0.2],
    };
    put(&root, "cdr_joint_state", "joint_state.cdr", &encode(&js));

    // Hand-edited text files.
    for (name, text) in [
        ("tf_servo.toml", TOPICS_TF_SERVO),
        ("tf.toml", TOPICS_TF),
        ("pose_topic.toml", TOPICS_POSE_TOPIC),
    ] {
        put(&root, "topics_toml", name, text.as_bytes());
    }
    let node = std::fs::read(root.join("crates/leap-ros2/examples/node.toml")).expect("node.toml");
    put(&root, "node_config", "example_node.toml", &node);
    let wrist_node =
        std::fs::read(root.join("crates/leap-ros2/examples/wrist.toml")).expect("wrist.toml");
    put(&root, "node_config", "example_wrist.toml", &wrist_node);
    // The examples leave `[online]` out; the same configurations with it, as
    // the node's own serialiser writes them.
    for (name, bytes) in [
        ("node_online.toml", &node),
        ("wrist_online.toml", &wrist_node),
    ] {
        let text = std::str::from_utf8(bytes).expect("UTF-8 example");
        let mut cfg = NodeConfig::from_toml_str(text, Path::new(name)).expect("example config");
        cfg.online = Some(OnlineNodeConfig::default());
        let written = toml::to_string(&cfg).expect("node config serialises");
        NodeConfig::from_toml_str(&written, Path::new(name)).expect("written config reads");
        put(&root, "node_config", name, written.as_bytes());
    }
    let wrist = std::fs::read(root.join("crates/leap-mechanism/examples/paper_wrist.toml"))
        .expect("paper_wrist.toml");
    put(&root, "mechanism_file", "paper_wrist.toml", &wrist);
    put(
        &root,
        "mechanism_file",
        "paper_wrist_written.toml",
        Mechanism::paper_wrist().to_toml_string().as_bytes(),
    );
    for (i, d) in [
        "VC A1",
        "VC A1, HC B3, B C0",
        "hc c6,vc b7",
        "intact",
        "",
        "B A3, VC C0",
    ]
    .iter()
    .enumerate()
    {
        put(
            &root,
            "damage_notation",
            &format!("damage_{i}.txt"),
            d.as_bytes(),
        );
    }

    // The HSA catalogue: the embedded table as printed, as the writer prints it,
    // inside measurements.json's nesting, and a bare array of a few rows.
    put(
        &root,
        "catalogue_file",
        "embedded.json",
        EMBEDDED_CATALOGUE_JSON.as_bytes(),
    );
    let table = embedded_catalogue();
    let written = catalogue_to_json(&table);
    put(&root, "catalogue_file", "written.json", written.as_bytes());
    let rows: serde_json::Value = serde_json::from_str(&written).expect("written catalogue");
    let nested = serde_json::json!({ "seed_paper": { "hsa_catalogue": { "rows": rows["rows"] } } });
    put(
        &root,
        "catalogue_file",
        "measurements_shape.json",
        serde_json::to_string_pretty(&nested).unwrap().as_bytes(),
    );
    let few: Vec<_> = rows["rows"].as_array().unwrap()[..4].to_vec();
    put(
        &root,
        "catalogue_file",
        "bare_rows.json",
        serde_json::to_string(&few).unwrap().as_bytes(),
    );

    // Wrist recordings from the wrist writer: the paper's six slots over two
    // segments (a damage appears), and a two-slot mechanism.
    for (name, slots) in [("six_slots.csv", 6), ("two_slots.csv", 2)] {
        let segs = [
            wrist_segment(slots, "", 5, 0.0),
            wrist_segment(slots, "VC A1", 4, 0.1),
        ];
        let p = dir.path().join(name);
        write_wrist_csv(&p, &segs).expect("seed wrist CSV");
        put(&root, "wrist_csv", name, &std::fs::read(&p).unwrap());
    }

    // A tiny trained model (synthetic scheme), its bundle, and its weights.
    let p = SyntheticProblem::new(3, 2, 21);
    let data = p.campaign(1, 200, 1);
    let mc = ModelConfig {
        latent_dim: 2,
        encoder_hidden: vec![4],
        predictor_hidden: vec![8],
        activation: Activation::Relu,
    };
    let tc = TrainConfig {
        max_epochs: 3,
        batch_size: 256,
        seed: 2,
        ..TrainConfig::default()
    };
    let (mut model, _) = LeapModel::train(&p.scheme, &data, &mc, &tc, &NoProgress).unwrap();
    model
        .build_ensemble(&EnsembleConfig {
            n_samples: 100,
            k: 3,
            n_restarts: 1,
            ..EnsembleConfig::default()
        })
        .unwrap();
    let mdir = dir.path().join("model");
    model.save(&mdir).unwrap();
    let json = std::fs::read(mdir.join("model.json")).unwrap();
    let tensors = std::fs::read(mdir.join("model.safetensors")).unwrap();
    put(
        &root,
        "model_bundle",
        "tiny.bundle",
        &join_bundle(&json, &tensors),
    );
    let win = p.recording("s", vec![true, false, true], 400, 30);
    let w = Window {
        poses: &win.poses,
        extra: None,
        wrenches: &win.wrenches,
    };
    let g = adapt_guarded(&model, &w, &GuardConfig::default(), None).unwrap();
    let wp = dir.path().join("trusted.json");
    g.weights.save(&wp).unwrap();
    put(
        &root,
        "weights_json",
        "trusted.json",
        &std::fs::read(&wp).unwrap(),
    );
    let pp = dir.path().join("plain.json");
    g.weights.weights.save(&pp).unwrap();
    put(
        &root,
        "weights_json",
        "plain.json",
        &std::fs::read(&pp).unwrap(),
    );
    println!(
        "seed corpora written under {}",
        root.join("fuzz/corpus").display()
    );
}
