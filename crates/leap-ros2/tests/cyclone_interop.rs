//! Interoperability with a DDS implementation this project did not write:
//! Eclipse Cyclone DDS (what rmw_cyclonedds_cpp, a common ROS 2 middleware,
//! is built on), through its Python package, against the node binary, inside
//! a private network namespace this test creates (see `leap_ros2::netns`).
//!
//! The peer (tests/cyclone_peer.py) uses the ROS 2 DDS names and types it
//! would see from any rclcpp node (`rt/leap/wrench`,
//! `geometry_msgs::msg::dds_::WrenchStamped_`, ...) while the node is
//! configured with the relative names of the example configuration in the
//! root namespace, which is where the double-slash bug hid. The peer
//! publishes the top pose as a chain `hsa_base -> mid` (on /tf_static,
//! transient local, before the node starts) and `mid -> hsa_top` (on /tf),
//! servo JointStates one sample ahead and stamped with another clock, and
//! reference F/T wrenches stamped 40 ms late; it calls the `leap/adapt`
//! Trigger service with rmw_cyclonedds's request header and reads the result
//! topic. This test then checks every wrench against leap-method's prediction
//! for the same pose and servo angle (before and after adaptation), the
//! clock offsets (output stamps shifted, F/T paired only if its offset is
//! applied), the service reply and its request id.
//!
//! `cyclonedds` is installed under cargo's target dir with pip when python3
//! cannot import it (before entering the namespace, which has no network).
//! LEAP_SKIP_DDS_TESTS=1 skips the test with a printed reason.
//!
//! The second test drives the node's wrist mode from the same peer (`main_wrist`):
//! AprilTag detections and the arm's pose on /tf, six servos in one JointState, the F/T
//! sensor, and the F/T and payload Trigger services (see `cyclone_dds_peer_drives_the_wrist`).

mod common;

use leap_method::{AdaptedPredictor, EnsembleWeights, Pose, Wrench};
use leap_ros2::frames::parts_from_pose;
use leap_ros2::netns::{INNER_ENV, SKIP_ENV};
use leap_ros2::uniform_weights;
use nalgebra::{Isometry3, Vector3};
use rand::SeedableRng;
use serde_json::{json, Value};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Instant;

const PYTHONPATH_ENV: &str = "LEAP_CYCLONE_PYTHONPATH";
const T0_NS: i64 = 1_765_000_000_000_000_000;
const PERIOD_NS: i64 = 5_000_000;
const POSE_OFFSET_S: f64 = 0.25;
const FT_LAG_NS: i64 = 40_000_000;
const SERVO_LEAD_NS: i64 = 100_000_000;

struct KillOnDrop(Child);
impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A PYTHONPATH under which python3 imports cyclonedds (empty: it already does). Once per
/// test process: the tests of this file run in parallel and must not pip-install twice.
fn ensure_cyclonedds() -> Result<String, String> {
    static ONCE: std::sync::OnceLock<Result<String, String>> = std::sync::OnceLock::new();
    ONCE.get_or_init(install_cyclonedds).clone()
}

fn install_cyclonedds() -> Result<String, String> {
    let imports = |path: &str| {
        Command::new("python3")
            .args(["-c", "import cyclonedds.domain"])
            .env("PYTHONPATH", path)
            .output()
            .map(|o| o.status.success())
    };
    match imports("") {
        Ok(true) => return Ok(String::new()),
        Ok(false) => {}
        Err(e) => return Err(format!("cannot run python3 ({e})")),
    }
    let target = Path::new(env!("CARGO_TARGET_TMPDIR")).join("pydeps-cyclonedds");
    let path = target.display().to_string();
    if matches!(imports(&path), Ok(true)) {
        return Ok(path);
    }
    eprintln!("installing the cyclonedds Python package under {path} (pip)...");
    let out = Command::new("python3")
        .args([
            "-m",
            "pip",
            "install",
            "--quiet",
            "--disable-pip-version-check",
            "--target",
        ])
        .arg(&target)
        .arg("cyclonedds>=0.10")
        .output()
        .map_err(|e| format!("cannot run python3 -m pip ({e})"))?;
    if !out.status.success() {
        return Err(format!(
            "`pip install cyclonedds` failed (is PyPI reachable?): {}",
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    if !matches!(imports(&path), Ok(true)) {
        return Err(format!(
            "cyclonedds installed under {path} but does not import"
        ));
    }
    Ok(path)
}

fn servo_of(k: usize) -> f64 {
    0.4 * (k as f64 * 0.37).sin()
}

fn close(a: &[f64], b: &Wrench) -> bool {
    a.iter()
        .zip(b)
        .all(|(x, y)| (x - y).abs() <= 1e-6 * (1.0 + y.abs()))
}

/// The sample index of an output stamp (shifted by the pose clock offset).
fn index_of(stamp_ns: i64, n: usize) -> usize {
    let k = (stamp_ns - T0_NS - (POSE_OFFSET_S * 1e9).round() as i64) / PERIOD_NS;
    k as usize % n
}

#[test]
fn cyclone_dds_peer_talks_to_the_node() {
    let skip = std::env::var(SKIP_ENV).map(|v| v == "1").unwrap_or(false);
    if skip {
        eprintln!("skipped: {SKIP_ENV}=1 (the Cyclone DDS interoperability test did not run)");
        return;
    }
    if std::env::var_os(INNER_ENV).is_none() {
        match ensure_cyclonedds() {
            Ok(p) => std::env::set_var(PYTHONPATH_ENV, p),
            Err(e) => panic!(
                "\n*** the Cyclone DDS interoperability test cannot get its peer: {e}\n\
                 *** install it with `python3 -m pip install cyclonedds`, or set {SKIP_ENV}=1 to skip\n"
            ),
        }
    }
    if !common::inside_private_netns("cyclone_dds_peer_talks_to_the_node", &[]) {
        return;
    }
    let t0 = Instant::now();
    let dir = tempfile::tempdir().unwrap();
    let (model, problem) = common::tiny_servo_model();
    assert_eq!(model.extra_dim(), 1);
    let model_dir = dir.path().join("model");
    model.save(&model_dir).unwrap();
    let weights_out = dir.path().join("adapted.json");

    // The pose chain hsa_base -> mid (static) -> hsa_top (dynamic).
    let t_base_mid = Isometry3::new(Vector3::new(0.0, 0.0, 0.02), Vector3::new(0.0, 0.0, 0.4));
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let poses: Vec<Pose> = leap_method::synthetic::SyntheticProblem::poses(1500, &mut rng);
    let damaged = vec![false, true, false, false];
    let part = |p: &Pose| {
        let (t, q) = parts_from_pose(p);
        vec![t.x, t.y, t.z, q.x, q.y, q.z, q.w]
    };
    let samples: Vec<Value> = poses
        .iter()
        .enumerate()
        .map(|(k, p)| {
            json!({
                "t_mid_top": part(&(t_base_mid.inverse() * p)),
                "servo": servo_of(k),
                "reference": problem.wrench(&damaged, p).to_vec(),
            })
        })
        .collect();
    let spec = json!({
        "frames": ["hsa_base", "mid", "hsa_top"],
        "t_base_mid": part(&t_base_mid),
        "t0_ns": T0_NS,
        "period_ns": PERIOD_NS,
        "ft_lag_ns": FT_LAG_NS,
        "servo_lead_ns": SERVO_LEAD_NS,
        "pose_offset_ns": (POSE_OFFSET_S * 1e9).round() as i64,
        "joint": "servo0",
        "phase1": 200,
        "phase3": 100,
        "samples": samples,
    });
    let spec_path = dir.path().join("spec.json");
    std::fs::write(&spec_path, spec.to_string()).unwrap();

    // The example configuration's names (relative, root namespace) plus the chain, servo and offsets.
    let cfg = format!(
        r#"
node_name = "leap_wrench"
namespace = "/"
localhost_only = true
[adaptation]
window_s = 1.5
reference_timeout_s = 0.5
align_tolerance_s = 0.001
service = "leap/adapt"
command_topic = "leap/adapt_command"
result_topic = "leap/adaptation_result"
service_mapping = "cyclone"
[[actuators]]
name = "hsa0"
pose = {{ tf = {{ parent = "hsa_base", child = "hsa_top" }} }}
servo = {{ topic = "/joint_states", joint = "servo0", clock_offset_s = {servo_off} }}
output_topic = "leap/wrench"
frame_id = "hsa_base"
reference_topic = "ft_sensor/wrench"
weights_out = "{w}"
pose_clock_offset_s = {POSE_OFFSET_S}
reference_clock_offset_s = {ref_off}
"#,
        servo_off = POSE_OFFSET_S - SERVO_LEAD_NS as f64 * 1e-9,
        ref_off = POSE_OFFSET_S + FT_LAG_NS as f64 * 1e-9,
        w = weights_out.display(),
    );
    let cfg_path = dir.path().join("node.toml");
    std::fs::write(&cfg_path, cfg).unwrap();

    // The peer starts first: its /tf_static sample must reach the node by durability.
    let out_path = dir.path().join("peer_out.json");
    let peer_log = dir.path().join("peer.log");
    let peer = Command::new("python3")
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/cyclone_peer.py"))
        .arg(&spec_path)
        .arg(&out_path)
        .env(
            "PYTHONPATH",
            std::env::var(PYTHONPATH_ENV).unwrap_or_default(),
        )
        // Cyclone in the namespace: loopback only, multicast on it.
        .env(
            "CYCLONEDDS_URI",
            "<CycloneDDS><Domain><General><Interfaces><NetworkInterface name=\"lo\" multicast=\"true\"/></Interfaces></General></Domain></CycloneDDS>",
        )
        .stdout(Stdio::from(std::fs::File::create(&peer_log).unwrap()))
        .stderr(Stdio::from(
            std::fs::File::options()
                .append(true)
                .open(&peer_log)
                .unwrap(),
        ))
        .spawn()
        .expect("python3 starts");
    let mut peer = KillOnDrop(peer);
    std::thread::sleep(std::time::Duration::from_millis(500));
    let log_path = dir.path().join("node.log");
    let node = Command::new(env!("CARGO_BIN_EXE_leap-ros2-node"))
        .arg("--model")
        .arg(&model_dir)
        .arg("--config")
        .arg(&cfg_path)
        .env("NO_COLOR", "1")
        .env("RUST_LOG", "info,rustdds=warn")
        .stderr(Stdio::from(std::fs::File::create(&log_path).unwrap()))
        .spawn()
        .expect("node binary starts");
    let _node = KillOnDrop(node);

    let deadline = Instant::now() + std::time::Duration::from_secs(45);
    let status = loop {
        if let Some(s) = peer.0.try_wait().unwrap() {
            break s;
        }
        assert!(
            Instant::now() < deadline,
            "the Cyclone peer did not finish in 45 s"
        );
        std::thread::sleep(std::time::Duration::from_millis(50));
    };
    let logs = || {
        format!(
            "peer log:\n{}\nnode log:\n{}",
            std::fs::read_to_string(&peer_log).unwrap_or_default(),
            std::fs::read_to_string(&log_path).unwrap_or_default()
        )
    };
    assert!(
        status.success(),
        "Cyclone peer failed: {status}\n{}",
        logs()
    );
    let out: Value = serde_json::from_str(&std::fs::read_to_string(&out_path).unwrap()).unwrap();
    let node_log = std::fs::read_to_string(&log_path).unwrap();
    assert!(
        node_log.contains("dds_topic=rt/leap/wrench") && !node_log.contains("rt//"),
        "DDS names in the node log:\n{node_log}"
    );

    // Phase 1: every wrench equals leap-method's prediction for the pose and servo angle.
    let uniform = uniform_weights(&model).unwrap();
    let mut before = AdaptedPredictor::new(&model, &uniform).unwrap();
    let check = |phase: &str, sent_key: &str, pred: &mut AdaptedPredictor, min: usize| {
        let sent = out[sent_key].as_array().unwrap();
        let got = out[phase].as_object().unwrap();
        assert!(
            got.len() >= min,
            "{phase}: {} wrenches for {} poses\n{}",
            got.len(),
            sent.len(),
            logs()
        );
        let shift = (POSE_OFFSET_S * 1e9).round() as i64;
        let sent: Vec<i64> = sent.iter().map(|v| v.as_i64().unwrap()).collect();
        // The servo angle reaches the node on another topic than the pose. Under load
        // DDS may deliver a pose before the JointState that was written a sample
        // earlier; the node then uses the newest angle it has (an older sample's), as
        // documented. Such a wrench must still be leap-method's prediction for that
        // pose and one of the last few angles, and it must stay rare.
        let mut stale = 0usize;
        for (k, v) in got {
            let stamp: i64 = k.parse().unwrap();
            assert!(
                sent.contains(&(stamp - shift)),
                "{phase}: output stamp {stamp} is not a published pose stamp + {POSE_OFFSET_S} s"
            );
            let v = v.as_array().unwrap();
            assert_eq!(v[0], "hsa_base");
            let w: Vec<f64> = v[1..].iter().map(|x| x.as_f64().unwrap()).collect();
            let i = index_of(stamp, poses.len());
            let expect = pred.predict(&poses[i], Some(servo_of(i))).unwrap();
            if close(&w, &expect) {
                continue;
            }
            let older = (i.saturating_sub(3)..i)
                .any(|j| close(&w, &pred.predict(&poses[i], Some(servo_of(j))).unwrap()));
            assert!(
                older,
                "{phase}, sample {i}: Cyclone received {w:?}, leap-method predicts {expect:?} \
                 (nor with any of the 3 angles before)"
            );
            stale += 1;
        }
        assert!(
            stale * 20 <= got.len(),
            "{phase}: {stale} of {} wrenches used an older servo angle",
            got.len()
        );
        if stale > 0 {
            eprintln!(
                "{phase}: {stale} of {} wrenches used an older servo angle (late JointState)",
                got.len()
            );
        }
        got.len()
    };
    let n1 = check("phase1", "phase1_sent", &mut before, 196);

    // The service: answered with rmw_cyclonedds's header echoed and the result JSON.
    let reply = &out["reply"];
    assert_eq!(reply["success"], true, "{reply}\n{}", logs());
    assert_eq!(reply["client_guid"].as_u64(), Some(0x1234_5678_9ABC_DEF0));
    assert_eq!(reply["sequence_number"].as_i64(), Some(1));
    let doc: Value = serde_json::from_str(reply["message"].as_str().unwrap()).unwrap();
    let act = &doc["actuators"][0];
    assert_eq!(act["ok"], true, "{doc}");
    assert!(act["samples"].as_u64().unwrap() >= 150, "F/T paired: {act}");
    let topic_doc: Value = serde_json::from_str(
        out["result_topic"][0]
            .as_str()
            .expect("result also on leap/adaptation_result"),
    )
    .unwrap();
    assert_eq!(topic_doc, doc);

    // Phase 3: the adapted weights are in use.
    let adapted = EnsembleWeights::load(&weights_out).expect("weights file written");
    assert_ne!(adapted.weights, uniform.weights);
    let mut after = AdaptedPredictor::new(&model, &adapted).unwrap();
    let n3 = check("phase3", "phase3_sent", &mut after, 98);

    let lat = &out["latency_s"];
    eprintln!(
        "Cyclone peer: {n1}/200 and {n3}/100 wrenches equal to leap-method; service answered in {:.2} s; \
         tf publish -> wrench receive latency median {:.2} ms, p99 {:.2} ms over {} samples; test {:.1} s",
        out["service_s"].as_f64().unwrap_or(f64::NAN),
        lat["median"].as_f64().unwrap_or(f64::NAN) * 1e3,
        lat["p99"].as_f64().unwrap_or(f64::NAN) * 1e3,
        lat["n"],
        t0.elapsed().as_secs_f64()
    );
}

/// The wrist mode driven by the Cyclone peer: the AprilTag detection and the arm's
/// world -> wrist_base on /tf, six servos in one JointState, the F/T sensor, then the
/// F/T Trigger service and a payload's Trigger service as rmw_cyclonedds calls them.
/// Every total wrench Cyclone receives equals `predict_multi` with the weights in force
/// (the initial file, then each file the node saved).
#[test]
fn cyclone_dds_peer_drives_the_wrist() {
    use common::wrist::{gravity_orientation, library_total, motion, skewed_weights, JOINTS};
    use leap_mechanism::Mechanism;
    use leap_method::multi::MultiEnsembleWeights;

    let skip = std::env::var(SKIP_ENV).map(|v| v == "1").unwrap_or(false);
    if skip {
        eprintln!("skipped: {SKIP_ENV}=1 (the Cyclone DDS wrist test did not run)");
        return;
    }
    if std::env::var_os(INNER_ENV).is_none() {
        match ensure_cyclonedds() {
            Ok(p) => std::env::set_var(PYTHONPATH_ENV, p),
            Err(e) => panic!(
                "\n*** the Cyclone DDS wrist test cannot get its peer: {e}\n\
                 *** install it with `python3 -m pip install cyclonedds`, or set {SKIP_ENV}=1 to skip\n"
            ),
        }
    }
    if !common::inside_private_netns("cyclone_dds_peer_drives_the_wrist", &[]) {
        return;
    }
    let t0 = Instant::now();
    let dir = tempfile::tempdir().unwrap();
    let (model, _) = common::tiny_model();
    let model_dir = dir.path().join("model");
    model.save(&model_dir).unwrap();
    let mech = Mechanism::paper_wrist();
    let w0 = skewed_weights(&model, 0.5);
    let w0_path = dir.path().join("w0.json");
    w0.save(&w0_path).unwrap();
    let w_true = skewed_weights(&model, 2.5);
    let weights_out = dir.path().join("adapted.json");

    const N: usize = 2500;
    let mo = motion(&mech, N + 20, 21);
    let (t_base_camera, t_platform_tag) = (mech.t_base_camera(), mech.t_platform_tag());
    let ns_of = |k: usize| T0_NS + k as i64 * PERIOD_NS;
    let part = |p: &Pose| {
        let (t, q) = parts_from_pose(p);
        vec![t.x, t.y, t.z, q.x, q.y, q.z, q.w]
    };
    let joint_msg = |j: usize| {
        json!({"ns": ns_of(j), "names": JOINTS.iter().rev().collect::<Vec<_>>(),
               "positions": mo.servo[j].iter().rev().collect::<Vec<_>>()})
    };
    let samples: Vec<Value> = (0..N)
        .map(|k| {
            let t_camera_tag = t_base_camera.inverse() * mo.platform[k] * t_platform_tag;
            let world_base = Isometry3::from_parts(
                nalgebra::Translation3::new(0.3, 0.1, 0.5),
                gravity_orientation(k),
            );
            let joints = if k % 10 == 0 {
                vec![joint_msg(k), joint_msg(k + 10)]
            } else {
                Vec::new()
            };
            json!({
                "ns": ns_of(k),
                "edges": [["wrist_camera", "wrist_tag", part(&t_camera_tag)],
                          ["world", "wrist_base", part(&world_base)]],
                "joints": joints,
                "reference": library_total(&model, &mech, &w_true, &mo.platform[k], &mo.servo[k]).to_vec(),
            })
        })
        .collect();
    let spec = json!({
        "mode": "wrist",
        "output_topic": "rt/leap/wrist/wrench",
        "period_ns": PERIOD_NS,
        "block": 10,
        "guid": 0x0bad_cafe_u64,
        "weights_out": weights_out.display().to_string(),
        "phases": [
            {"name": "initial", "count": 150},
            {"name": "ft", "service": "leap/adapt", "reference": true},
            {"name": "after_ft", "count": 80},
            {"name": "payload", "service": "leap/adapt_payload/m200", "reference": false},
            {"name": "after_payload", "count": 80},
        ],
        "samples": samples,
    });
    let spec_path = dir.path().join("spec.json");
    std::fs::write(&spec_path, spec.to_string()).unwrap();
    let cfg = format!(
        r#"
node_name = "leap_wrist"
localhost_only = true
[adaptation]
window_s = 1.0
reference_timeout_s = 0.5
align_tolerance_s = 0.001
service = "leap/adapt"
result_topic = "leap/adaptation_result"
service_mapping = "cyclone"
[wrist]
pose = {{ tag = {{ camera = "wrist_camera", tag = "wrist_tag" }} }}
servo = {{ topic = "/joint_states", joints = ["s0", "s1", "s2", "s3", "s4", "s5"] }}
output_topic = "leap/wrist/wrench"
reference_topic = "ft_sensor/wrench"
weights = "{w0}"
weights_out = "{w}"
[[wrist.payloads]]
name = "m200"
payload = {{ mass_kg = 0.2, com_in_platform_m = [0.004, -0.002, 0.03] }}
gravity_frame = "world"
"#,
        w0 = w0_path.display(),
        w = weights_out.display(),
    );
    let cfg_path = dir.path().join("wrist.toml");
    std::fs::write(&cfg_path, cfg).unwrap();

    let log_path = dir.path().join("node.log");
    let node = Command::new(env!("CARGO_BIN_EXE_leap-ros2-node"))
        .arg("--model")
        .arg(&model_dir)
        .arg("--config")
        .arg(&cfg_path)
        .env("NO_COLOR", "1")
        .env("RUST_LOG", "info,rustdds=warn")
        .stderr(Stdio::from(std::fs::File::create(&log_path).unwrap()))
        .spawn()
        .expect("node binary starts");
    let _node = KillOnDrop(node);
    let out_path = dir.path().join("peer_out.json");
    let peer_log = dir.path().join("peer.log");
    let peer = Command::new("python3")
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/cyclone_peer.py"))
        .arg(&spec_path)
        .arg(&out_path)
        .env(
            "PYTHONPATH",
            std::env::var(PYTHONPATH_ENV).unwrap_or_default(),
        )
        .env(
            "CYCLONEDDS_URI",
            "<CycloneDDS><Domain><General><Interfaces><NetworkInterface name=\"lo\" multicast=\"true\"/></Interfaces></General></Domain></CycloneDDS>",
        )
        .stdout(Stdio::from(std::fs::File::create(&peer_log).unwrap()))
        .stderr(Stdio::from(
            std::fs::File::options()
                .append(true)
                .open(&peer_log)
                .unwrap(),
        ))
        .spawn()
        .expect("python3 starts");
    let mut peer = KillOnDrop(peer);
    let deadline = Instant::now() + std::time::Duration::from_secs(60);
    let status = loop {
        if let Some(s) = peer.0.try_wait().unwrap() {
            break s;
        }
        assert!(
            Instant::now() < deadline,
            "the Cyclone wrist peer did not finish in 60 s"
        );
        std::thread::sleep(std::time::Duration::from_millis(50));
    };
    let logs = || {
        format!(
            "peer log:\n{}\nnode log:\n{}",
            std::fs::read_to_string(&peer_log).unwrap_or_default(),
            std::fs::read_to_string(&log_path).unwrap_or_default()
        )
    };
    assert!(
        status.success(),
        "Cyclone wrist peer failed: {status}\n{}",
        logs()
    );
    let out: Value = serde_json::from_str(&std::fs::read_to_string(&out_path).unwrap()).unwrap();

    let check = |phase: &str, w: &MultiEnsembleWeights, min: usize| {
        let got = out[phase].as_object().unwrap();
        assert!(
            got.len() >= min,
            "{phase}: {} wrenches\n{}",
            got.len(),
            logs()
        );
        for (k, v) in got {
            let stamp: i64 = k.parse().unwrap();
            let i = ((stamp - T0_NS) / PERIOD_NS) as usize;
            let v = v.as_array().unwrap();
            assert_eq!(v[0], "wrist_base");
            let got: Vec<f64> = v[1..].iter().map(|x| x.as_f64().unwrap()).collect();
            let expect = library_total(&model, &mech, w, &mo.platform[i], &mo.servo[i]);
            assert!(
                close(&got, &expect),
                "{phase}, sample {i}: Cyclone received {got:?}, predict_multi gives {expect:?}"
            );
        }
        got.len()
    };
    let reply_doc = |phase: &str| -> Value {
        let r = &out[phase];
        assert_eq!(r["success"], true, "{phase}: {r}\n{}", logs());
        assert_eq!(r["client_guid"].as_u64(), Some(0x0bad_cafe));
        let doc: Value = serde_json::from_str(r["message"].as_str().unwrap()).unwrap();
        let topic: Value =
            serde_json::from_str(r["result_topic"][0].as_str().expect("result on the topic"))
                .unwrap();
        assert_eq!(topic, doc);
        doc
    };
    let n0 = check("initial", &w0, 147);
    let ft = reply_doc("ft");
    assert_eq!(out["ft"]["sequence_number"].as_i64(), Some(1));
    assert!(ft["samples"].as_u64().unwrap() >= 100, "{ft}");
    let w_ft = MultiEnsembleWeights::load(&dir.path().join("adapted.json.ft")).unwrap();
    assert_ne!(w_ft, w0);
    let n1 = check("after_ft", &w_ft, 78);
    let pl = reply_doc("payload");
    assert_eq!(out["payload"]["sequence_number"].as_i64(), Some(2));
    assert_eq!(pl["payload"], "m200", "{pl}");
    assert_eq!(pl["samples_without_gravity"], 0, "{pl}");
    let w_pl = MultiEnsembleWeights::load(&dir.path().join("adapted.json.payload")).unwrap();
    assert_ne!(w_pl, w_ft);
    let n2 = check("after_payload", &w_pl, 78);
    eprintln!(
        "Cyclone wrist peer: {n0}/150, {n1}/80, {n2}/80 wrist wrenches equal to predict_multi; \
         F/T service {:.2} s ({} samples), payload service {:.2} s ({} samples); test {:.1} s",
        out["ft"]["service_s"].as_f64().unwrap_or(f64::NAN),
        ft["samples"],
        out["payload"]["service_s"].as_f64().unwrap_or(f64::NAN),
        pl["samples"],
        t0.elapsed().as_secs_f64()
    );
}
