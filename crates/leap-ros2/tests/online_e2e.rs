//! End-to-end online mode: the node (a separate process) tracks its weights from the
//! reference F/T topic and publishes a damage event on `/leap/damage_event` when the
//! synthetic actuator it watches is damaged mid-stream; a frozen F/T stream before that
//! is held as a sensor fault, not read as a damage. Real RTPS on loopback inside a
//! private network namespace this test creates (`leap_ros2::netns`).

mod common;

use common::peer::{self, topic};

use leap_ros2::msgs::{Header, TfMessage, Time, WrenchStamped};
use leap_ros2::{msgs, sensor_qos};
use rand::SeedableRng;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

struct KillOnDrop(Child);
impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[test]
fn online_node_detects_a_damage_event_and_holds_through_a_frozen_sensor() {
    if !common::inside_private_netns(
        "online_node_detects_a_damage_event_and_holds_through_a_frozen_sensor",
        &[],
    ) {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let (model, problem) = common::tiny_model();
    let model_dir = dir.path().join("model");
    model.save(&model_dir).unwrap();
    let cfg = format!(
        r#"
node_name = "leap_online_e2e"
localhost_only = true
[adaptation]
align_tolerance_s = 0.001
service = "/leap/adapt"
command_topic = "/leap/adapt_command"
result_topic = "/leap/adaptation_result"
[online]
event_topic = "/leap/damage_event"
forgetting = 0.995
threshold = 60.0
warmup_samples = 200
holdoff_samples = 200
[[actuators]]
name = "hsa0"
pose = {{ tf = {{ parent = "hsa_base", child = "hsa_top" }} }}
output_topic = "/leap/wrench"
frame_id = "hsa_base"
reference_topic = "/ft_sensor/wrench"
weights_out = "{}"
"#,
        dir.path().join("adapted.json").display()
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
    let _node_proc = KillOnDrop(child);
    let log = || std::fs::read_to_string(&log_path).unwrap_or_default();

    let mut node = peer::tester("leap_online_tester");
    let sensor = sensor_qos(5);
    let deep = peer::deep_qos();
    let reliable = peer::reliable_qos();
    use leap_ros2::msgs::type_names as tn;
    let t_tf = topic(&node, "/tf", tn::TF_MESSAGE, &sensor);
    let t_ft = topic(&node, "/ft_sensor/wrench", tn::WRENCH_STAMPED, &sensor);
    let t_out = topic(&node, "/leap/wrench", tn::WRENCH_STAMPED, &sensor);
    let t_ev = topic(&node, "/leap/damage_event", tn::STRING, &reliable);
    let pub_tf = node
        .create_publisher::<TfMessage>(&t_tf, Some(sensor.clone()))
        .unwrap();
    let pub_ft = node
        .create_publisher::<WrenchStamped>(&t_ft, Some(sensor.clone()))
        .unwrap();
    let sub_out = node
        .create_subscription::<WrenchStamped>(&t_out, Some(deep))
        .unwrap();
    let sub_ev = node
        .create_subscription::<String>(&t_ev, Some(reliable.clone()))
        .unwrap();

    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let poses = leap_method::synthetic::SyntheticProblem::poses(20_000, &mut rng);
    let stamp_of = |k: usize| Time::from_secs_f64(2000.0 + k as f64 * 0.005);
    let intact = vec![false; 4];
    let damaged = vec![true, false, true, false];
    let mut next = 0usize;
    let send = |next: &mut usize, wrench: [f64; 6]| {
        let st = stamp_of(*next);
        pub_tf.publish(peer::tf_of_pose(st, &poses[*next])).unwrap();
        pub_ft
            .publish(WrenchStamped {
                header: Header {
                    stamp: st,
                    frame_id: "ft_sensor".into(),
                },
                wrench: msgs::Wrench::from_array(wrench),
            })
            .unwrap();
        *next += 1;
        std::thread::sleep(Duration::from_millis(5));
    };

    // Discovery: until the node's wrench output arrives.
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        assert!(
            Instant::now() < deadline,
            "no output within 20 s; node log:\n{}",
            log()
        );
        let w = problem.wrench(&intact, &poses[next]);
        send(&mut next, w);
        if let Ok(Some(_)) = sub_out.take() {
            break;
        }
    }
    let events = || {
        let mut v = Vec::new();
        while let Ok(Some((m, _))) = sub_ev.take() {
            v.push(serde_json::from_str::<serde_json::Value>(&m).unwrap());
        }
        v
    };
    // Intact: warm-up and steady tracking, then a frozen F/T driver, then intact again.
    for _ in 0..700 {
        let w = problem.wrench(&intact, &poses[next]);
        send(&mut next, w);
    }
    let frozen = problem.wrench(&intact, &poses[next]);
    for _ in 0..200 {
        send(&mut next, frozen);
    }
    for _ in 0..300 {
        let w = problem.wrench(&intact, &poses[next]);
        send(&mut next, w);
    }
    std::thread::sleep(Duration::from_millis(300));
    let before = events();
    assert!(
        before.is_empty(),
        "damage events on an intact actuator (a frozen sensor is not a damage): {before:?}\nnode log:\n{}",
        log()
    );
    // The damage: the same motions now load a damaged actuator.
    let t_damage = stamp_of(next).as_secs_f64();
    let deadline = Instant::now() + Duration::from_secs(20);
    let event = loop {
        assert!(
            Instant::now() < deadline,
            "no damage event within 20 s of the damage; node log:\n{}",
            log()
        );
        // The synthetic problem's own damages change the wrench less than the tiny
        // model's misfit; this damaged actuator also pushes back three times as hard.
        let w = problem.wrench(&damaged, &poses[next]).map(|v| 3.0 * v);
        send(&mut next, w);
        if let Some(e) = events().into_iter().next() {
            break e;
        }
    };
    eprintln!("damage event: {event}");
    assert_eq!(event["actuator"], "hsa0");
    let t = event["t_s"].as_f64().unwrap();
    assert!(
        t >= t_damage - 1e-6 && t < t_damage + 5.0,
        "event at {t} s, damage at {t_damage} s"
    );
    assert!(
        !event["components"].as_array().unwrap().is_empty(),
        "{event}"
    );
}
