//! End-to-end: the node (a separate process, `leap-ros2-node`) and this test's
//! own DDS participant publish and subscribe over real RTPS on loopback, inside
//! a private network namespace this test creates (see `leap_ros2::netns`).
//!
//! Checks message content (each wrench equals leap-method's prediction for the
//! pose published, at the pose's stamp), rate (one output per input), an
//! adaptation round trip (command -> JSON result -> weights file -> changed
//! predictions), the same through the Trigger service, an aborted adaptation when the F/T topic is silent (weights
//! kept), and a clean exit on SIGTERM.

mod common;

use common::peer::{self, topic};

use leap_method::{AdaptedPredictor, EnsembleWeights, Pose, TrustedWeights, Wrench};
use leap_ros2::msgs::{Header, TfMessage, Time, TriggerRequest, TriggerResponse, WrenchStamped};
use leap_ros2::{msgs, sensor_qos, uniform_weights};
use rand::SeedableRng;
use ros2_client::dds::ServiceMapping;
use ros2_client::qos::{History, QosProfile};
use ros2_client::Name;
use std::collections::BTreeMap;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

struct KillOnDrop(Child);
impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn close(a: &Wrench, b: &Wrench) -> bool {
    a.iter()
        .zip(b)
        .all(|(x, y)| (x - y).abs() <= 1e-9 * (1.0 + y.abs()))
}

#[test]
fn node_round_trip_over_dds() {
    if !common::inside_private_netns("node_round_trip_over_dds", &[]) {
        return;
    }
    let t0 = Instant::now();
    let dir = tempfile::tempdir().unwrap();
    let (model, problem) = common::tiny_model();
    let model_dir = dir.path().join("model");
    model.save(&model_dir).unwrap();
    let weights_out = dir.path().join("adapted.json");
    let cfg = format!(
        r#"
node_name = "leap_e2e"
localhost_only = true
[adaptation]
window_s = 1.5
reference_timeout_s = 0.5
align_tolerance_s = 0.001
service = "/leap/adapt"
command_topic = "/leap/adapt_command"
result_topic = "/leap/adaptation_result"
[[actuators]]
name = "hsa0"
pose = {{ tf = {{ parent = "hsa_base", child = "hsa_top" }} }}
output_topic = "/leap/wrench"
frame_id = "hsa_base"
reference_topic = "/ft_sensor/wrench"
weights_out = "{}"
"#,
        weights_out.display()
    );
    let cfg_path = dir.path().join("node.toml");
    std::fs::write(&cfg_path, cfg).unwrap();
    let log_path = dir.path().join("node.log");
    let child = Command::new(env!("CARGO_BIN_EXE_leap-ros2-node"))
        .arg("--model")
        .arg(&model_dir)
        .arg("--config")
        .arg(&cfg_path)
        .stderr(Stdio::from(std::fs::File::create(&log_path).unwrap()))
        .spawn()
        .expect("node binary starts");
    let mut node_proc = KillOnDrop(child);

    // The test's own participant.
    let mut node = peer::tester("leap_e2e_tester");
    let sensor = sensor_qos(5);
    let deep = peer::deep_qos();
    let reliable = peer::reliable_qos();
    use leap_ros2::msgs::type_names as tn;
    let t_tf = topic(&node, "/tf", tn::TF_MESSAGE, &sensor);
    let t_ft = topic(&node, "/ft_sensor/wrench", tn::WRENCH_STAMPED, &sensor);
    let t_out = topic(&node, "/leap/wrench", tn::WRENCH_STAMPED, &sensor);
    let t_std = topic(&node, "/leap/wrench_std", tn::WRENCH_STAMPED, &sensor);
    let t_cmd = topic(&node, "/leap/adapt_command", tn::STRING, &reliable);
    let t_res = topic(&node, "/leap/adaptation_result", tn::STRING, &reliable);
    let pub_tf = node
        .create_publisher::<TfMessage>(&t_tf, Some(sensor.clone()))
        .unwrap();
    let pub_ft = node
        .create_publisher::<WrenchStamped>(&t_ft, Some(sensor.clone()))
        .unwrap();
    let pub_cmd = node
        .create_publisher::<String>(&t_cmd, Some(reliable.clone()))
        .unwrap();
    let sub_out = node
        .create_subscription::<WrenchStamped>(&t_out, Some(deep))
        .unwrap();
    let sub_res = node
        .create_subscription::<String>(&t_res, Some(reliable.clone()))
        .unwrap();
    let sub_std = node
        .create_subscription::<WrenchStamped>(
            &t_std,
            Some(QosProfile::subscription_default().history(History::KeepLast { depth: 2000 })),
        )
        .unwrap();
    let client = node
        .create_client::<TriggerRequest, TriggerResponse>(
            ServiceMapping::Cyclone,
            &Name::parse("/leap/adapt").unwrap(),
            &leap_ros2::names::service_type_name(tn::TRIGGER).unwrap(),
            reliable.clone(),
            reliable.clone(),
        )
        .unwrap();

    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let poses = leap_method::synthetic::SyntheticProblem::poses(4000, &mut rng);
    let mut next = 0usize;
    let mut sent: BTreeMap<(i32, u32), Pose> = BTreeMap::new();
    let mut received: BTreeMap<(i32, u32), Wrench> = BTreeMap::new();
    let stamp_of = |k: usize| Time::from_secs_f64(1000.0 + k as f64 * 0.005);
    let drain = |received: &mut BTreeMap<(i32, u32), Wrench>| {
        while let Ok(Some((m, _))) = sub_out.take() {
            assert_eq!(m.header.frame_id, "hsa_base");
            received.insert(
                (m.header.stamp.sec, m.header.stamp.nanosec),
                m.wrench.to_array(),
            );
        }
    };
    let damaged = vec![false, true, false, false];

    // Discovery: publish until the node answers (its output proves both directions matched).
    let deadline = Instant::now() + Duration::from_secs(20);
    while received.is_empty() {
        assert!(
            Instant::now() < deadline,
            "no wrench from the node within 20 s; node log:\n{}",
            std::fs::read_to_string(&log_path).unwrap_or_default()
        );
        pub_tf
            .publish(peer::tf_of_pose(stamp_of(next), &poses[next]))
            .unwrap();
        next += 1;
        std::thread::sleep(Duration::from_millis(50));
        drain(&mut received);
    }
    std::thread::sleep(Duration::from_millis(300));
    drain(&mut received);
    received.clear();

    // Phase 1: content and rate with the initial (uniform) weights, 200 poses at 200 Hz.
    let uniform = uniform_weights(&model).unwrap();
    let mut before = AdaptedPredictor::new(&model, &uniform).unwrap();
    for _ in 0..200 {
        let st = stamp_of(next);
        pub_tf.publish(peer::tf_of_pose(st, &poses[next])).unwrap();
        sent.insert((st.sec, st.nanosec), poses[next]);
        next += 1;
        std::thread::sleep(Duration::from_millis(5));
        drain(&mut received);
    }
    std::thread::sleep(Duration::from_millis(300));
    drain(&mut received);
    let in_phase: Vec<_> = received
        .iter()
        .filter(|(k, _)| sent.contains_key(k))
        .collect();
    assert_eq!(
        in_phase.len(),
        received.len(),
        "outputs with stamps that were never published"
    );
    assert!(
        received.len() >= 196,
        "rate: {} outputs for 200 inputs",
        received.len()
    );
    for (k, w) in &received {
        let expect = before.predict(&sent[k], None).unwrap();
        assert!(
            close(w, &expect),
            "stamp {k:?}: node {w:?} vs leap-method {expect:?}"
        );
    }
    eprintln!(
        "phase 1: {} of 200 wrenches, all equal to leap-method's prediction ({:.1} s)",
        received.len(),
        t0.elapsed().as_secs_f64()
    );

    // Phase 2: adaptation round trip against the damaged synthetic actuator.
    let wait_result = |what: &str, feed: &mut dyn FnMut()| -> serde_json::Value {
        let deadline = Instant::now() + Duration::from_secs(15);
        loop {
            if let Ok(Some((m, _))) = sub_res.take() {
                return serde_json::from_str(&m).unwrap();
            }
            assert!(
                Instant::now() < deadline,
                "no {what} result within 15 s; node log:\n{}",
                std::fs::read_to_string(&log_path).unwrap_or_default()
            );
            feed();
        }
    };
    pub_cmd.publish("hsa0".to_string()).unwrap();
    let t_req = Instant::now();
    let result = wait_result("adaptation", &mut || {
        let st = stamp_of(next);
        pub_tf.publish(peer::tf_of_pose(st, &poses[next])).unwrap();
        pub_ft
            .publish(WrenchStamped {
                header: Header {
                    stamp: st,
                    frame_id: "ft_sensor".into(),
                },
                wrench: msgs::Wrench::from_array(problem.wrench(&damaged, &poses[next])),
            })
            .unwrap();
        next += 1;
        std::thread::sleep(Duration::from_millis(5));
        drain(&mut received);
    });
    eprintln!(
        "adaptation result after {:.2} s: {result}",
        t_req.elapsed().as_secs_f64()
    );
    assert_eq!(result["ok"], true, "{result}");
    let act = &result["actuators"][0];
    assert_eq!(act["actuator"], "hsa0");
    assert!(act["samples"].as_u64().unwrap() >= 150, "{act}");
    // The guarded adaptation (as `leap adapt --previous`) judged the window.
    let verdict = act["verdict"].as_str().unwrap_or_default();
    assert!(
        matches!(verdict, "accepted" | "partially_accepted"),
        "{act}"
    );
    assert_eq!(act["condition_number"].as_array().unwrap().len(), 6);
    assert_eq!(act["heldout_mse_previous"].as_array().unwrap().len(), 6);
    let adapted = EnsembleWeights::load(&weights_out).expect("weights file written");
    adapted.check_model(&model).unwrap();
    assert_ne!(adapted.weights, uniform.weights);
    let trusted = TrustedWeights::load(&weights_out).unwrap();
    assert_eq!(trusted.verdict.map(|v| v.as_str()), Some(verdict));
    // No posterior before adaptation: no std was published.
    let mut stds: BTreeMap<(i32, u32), Wrench> = BTreeMap::new();
    let drain_std = |stds: &mut BTreeMap<(i32, u32), Wrench>| {
        while let Ok(Some((m, _))) = sub_std.take() {
            stds.insert(
                (m.header.stamp.sec, m.header.stamp.nanosec),
                m.wrench.to_array(),
            );
        }
    };
    drain_std(&mut stds);
    assert!(
        stds.keys().all(|k| !sent.contains_key(k)),
        "std published for uniform weights"
    );
    stds.clear();

    // Phase 3: predictions now use the adapted weights, each with its std.
    let mut after = AdaptedPredictor::with_trusted(&model, &trusted).unwrap();
    sent.clear();
    received.clear();
    for _ in 0..100 {
        let st = stamp_of(next);
        pub_tf.publish(peer::tf_of_pose(st, &poses[next])).unwrap();
        sent.insert((st.sec, st.nanosec), poses[next]);
        next += 1;
        std::thread::sleep(Duration::from_millis(5));
        drain(&mut received);
    }
    std::thread::sleep(Duration::from_millis(300));
    drain(&mut received);
    drain_std(&mut stds);
    let mine: Vec<_> = received
        .iter()
        .filter(|(k, _)| sent.contains_key(k))
        .collect();
    assert!(
        mine.len() >= 98,
        "{} outputs for 100 inputs after adaptation",
        mine.len()
    );
    let mut changed = 0;
    let mut with_std = 0;
    for (k, w) in mine {
        let (expect, expect_std) = after.predict_with_std(&sent[k], None).unwrap();
        if let Some(sd) = stds.get(k) {
            let e = expect_std.expect("adapted weights carry a posterior");
            assert!(
                close(sd, &e) && sd.iter().all(|v| *v > 0.0),
                "std at stamp {k:?}: node {sd:?} vs leap-method {e:?}"
            );
            with_std += 1;
        }
        assert!(
            close(w, &expect),
            "after adaptation, stamp {k:?}: node {w:?} vs adapted {expect:?}"
        );
        if !close(w, &before.predict(&sent[k], None).unwrap()) {
            changed += 1;
        }
    }
    assert!(
        changed >= 98,
        "only {changed} predictions changed after adaptation"
    );
    assert!(
        with_std >= 98,
        "only {with_std} std messages for 100 outputs"
    );

    // Phase 3b: the std_srvs/Trigger service, answered when its window ends.
    client.send_request(TriggerRequest::default()).unwrap();
    let deadline = Instant::now() + Duration::from_secs(15);
    let response = loop {
        if let Ok(Some((_, r))) = client.receive_response() {
            break r;
        }
        assert!(
            Instant::now() < deadline,
            "no service response within 15 s; node log:\n{}",
            std::fs::read_to_string(&log_path).unwrap_or_default()
        );
        let st = stamp_of(next);
        pub_tf.publish(peer::tf_of_pose(st, &poses[next])).unwrap();
        pub_ft
            .publish(WrenchStamped {
                header: Header {
                    stamp: st,
                    frame_id: "ft_sensor".into(),
                },
                wrench: msgs::Wrench::from_array(problem.wrench(&damaged, &poses[next])),
            })
            .unwrap();
        next += 1;
        std::thread::sleep(Duration::from_millis(5));
    };
    assert!(response.success, "service: {}", response.message);
    let doc: serde_json::Value = serde_json::from_str(&response.message).unwrap();
    assert_eq!(doc["actuators"][0]["ok"], true, "{doc}");
    let res_topic: serde_json::Value =
        serde_json::from_str(&sub_res.take().unwrap().expect("result also on the topic").0)
            .unwrap();
    assert_eq!(res_topic, doc);
    let saved_bytes = std::fs::read(&weights_out).unwrap();
    EnsembleWeights::load(&weights_out).expect("service adaptation saved its weights");

    // Phase 4: a window whose F/T topic stays silent aborts and keeps the weights.
    pub_cmd.publish(String::new()).unwrap();
    let result = wait_result("aborted adaptation", &mut || {
        let st = stamp_of(next);
        pub_tf
            .publish(peer::tf_of_pose(st, &poses[next % poses.len()]))
            .unwrap();
        next += 1;
        std::thread::sleep(Duration::from_millis(5));
    });
    assert_eq!(result["ok"], false, "{result}");
    assert!(
        result["error"].as_str().unwrap().contains("silent"),
        "{result}"
    );
    assert_eq!(
        std::fs::read(&weights_out).unwrap(),
        saved_bytes,
        "aborted adaptation touched the weights file"
    );

    // Clean shutdown on SIGTERM.
    let pid = node_proc.0.id().to_string();
    assert!(Command::new("kill")
        .args(["-TERM", &pid])
        .status()
        .unwrap()
        .success());
    let deadline = Instant::now() + Duration::from_secs(5);
    let status = loop {
        if let Some(s) = node_proc.0.try_wait().unwrap() {
            break s;
        }
        assert!(
            Instant::now() < deadline,
            "node did not stop within 5 s of SIGTERM"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    let log = std::fs::read_to_string(&log_path).unwrap();
    assert!(status.success(), "node exit {status}; log:\n{log}");
    assert!(
        log.contains("\"adaptations_ok\":2") && log.contains("\"adaptations_failed\":1"),
        "summary missing; log:\n{log}"
    );
    drop(node);
    eprintln!("end-to-end test took {:.1} s", t0.elapsed().as_secs_f64());
}
