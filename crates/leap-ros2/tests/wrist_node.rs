//! Wrist mode end to end: a peer publishes what a real wrist gives (the AprilTag
//! detection camera -> tag on /tf, one JointState with the six servo angles, the F/T
//! sensor under the base, the arm's world -> wrist_base for gravity), the node runs from
//! a TOML configuration with a mechanism file and a weights file written by
//! `MultiEnsembleWeights::save` (what `leap wrist adapt` writes), and every total base
//! wrench it publishes equals `leap_method::multi::predict_multi` on the same platform
//! pose and servo angles, derived in this test straight from the mechanism. Then an F/T
//! adaptation through the Trigger service and a payload adaptation through the
//! payload's own Trigger service each change the weights, and the wrenches published
//! after each equal the library's prediction with the weights file the node saved. An
//! unknown payload on the command topic is refused by name. Runs inside a private
//! network namespace (`leap_ros2::netns`), the node in-process.
//!
//! Without DDS: the payload window's solve equals `adapt_multi` on the gravity
//! reference that `leap_method::reference::PayloadReference` builds (as `leap wrist
//! adapt --reference` does), and the F/T window pairs by stamp.

mod common;

use common::peer::{self, topic};

use common::wrist::{gravity_orientation, library_total, motion, payload, skewed_weights, JOINTS};

use leap_mechanism::Mechanism;
use leap_method::multi::{adapt_multi, ActuatorInputs, MultiEnsembleWeights};
use leap_method::reference::{PayloadReference, PointMass};
use leap_method::{AdaptConfig, Pose, Wrench};
use leap_ros2::frames::parts_from_pose;
use leap_ros2::msgs::{
    type_names as tn, Header, JointState, TfMessage, Time, Transform, TransformStamped,
    TriggerRequest, TriggerResponse, WrenchStamped,
};
use leap_ros2::netns::{reexec_in_private_netns, Netns};
use leap_ros2::wrist::{solve_wrist_window, WristReference, WristSample};
use leap_ros2::{msgs, run_model_node, sensor_qos, NodeConfig};
use nalgebra::{Isometry3, Vector3};
use ros2_client::dds::ServiceMapping;
use ros2_client::Name;
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

fn close(a: &Wrench, b: &Wrench, rel: f64) -> bool {
    a.iter()
        .zip(b)
        .all(|(x, y)| (x - y).abs() <= rel * (1.0 + y.abs()))
}

#[test]
fn payload_window_solves_like_the_library() {
    let (model, _) = common::tiny_model();
    let m = Mechanism::paper_wrist();
    let mo = motion(&m, 240, 11);
    let samples: Vec<WristSample> = (0..240)
        .map(|k| WristSample {
            t_s: k as f64 * 0.01,
            t_base_platform: mo.platform[k],
            servo_rad: mo.servo[k].clone(),
            gravity_in_base_mps2: Some(
                gravity_orientation(k).inverse() * Vector3::new(0.0, 0.0, -9.80665),
            ),
        })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("w.json");
    let o = solve_wrist_window(
        &model,
        &m,
        WristReference::Payload(0),
        &[payload()],
        samples.clone(),
        Vec::new(),
        0.001,
        &out,
        JOINTS.iter().map(|s| s.to_string()).collect(),
    );
    assert_eq!(o.report["ok"], true, "{}", o.report);
    // What was saved (JSON: equal to the last digit or so) is what the node swaps in.
    let saved = MultiEnsembleWeights::load(&out).unwrap();
    let applied = o.weights.expect("weights");
    assert_eq!(saved.actuator_names, JOINTS);

    // The library on its own: PayloadReference with the mechanism's platform, adapt_multi.
    let c = m.platform_com_m();
    let reference = PayloadReference {
        payload: payload().payload,
        platform: PointMass {
            mass_kg: m.platform_mass_kg(),
            com_in_platform_m: [c.x, c.y, c.z],
        },
        min_orientation_change_rad: 0.2,
    };
    let g: Vec<Vector3<f64>> = samples
        .iter()
        .map(|s| s.gravity_in_base_mps2.unwrap())
        .collect();
    let targets = reference
        .reference_wrenches(&mo.platform, &g, "test")
        .unwrap();
    let inputs: Vec<Vec<Pose>> = mo
        .platform
        .iter()
        .zip(&mo.servo)
        .map(|(p, s)| m.actuator_inputs(p, s))
        .collect();
    let per: Vec<Vec<Pose>> = (0..6)
        .map(|i| inputs.iter().map(|v| v[i]).collect())
        .collect();
    let bases: Vec<Vec<Pose>> = (0..6)
        .map(|i| {
            mo.servo
                .iter()
                .map(|s| m.t_base_actuator(i, s[i]))
                .collect()
        })
        .collect();
    let acts: Vec<ActuatorInputs> = (0..6)
        .map(|i| ActuatorInputs {
            poses: &per[i],
            extra: None,
            t_common_base: &bases[i],
        })
        .collect();
    let lib = adapt_multi(
        &model,
        &leap_method::multi::MultiWindow {
            actuators: &acts,
            wrenches: &targets,
        },
        &AdaptConfig::default(),
    )
    .unwrap();
    for w in [&saved, &applied] {
        for (a, (x, y)) in w.actuators.iter().zip(&lib.weights.actuators).enumerate() {
            for (i, (rx, ry)) in x.weights.iter().zip(&y.weights).enumerate() {
                for c in 0..6 {
                    assert!(
                        (rx[c] - ry[c]).abs() <= 1e-12 * (1.0 + ry[c].abs()),
                        "actuator {a} member {i} component {c}: {} vs {}",
                        rx[c],
                        ry[c]
                    );
                }
            }
        }
    }

    // One orientation only: refused, naming the payload and the orientations.
    let same: Vec<WristSample> = samples[..20].to_vec();
    let o = solve_wrist_window(
        &model,
        &m,
        WristReference::Payload(0),
        &[payload()],
        same,
        Vec::new(),
        0.001,
        &dir.path().join("x.json"),
        Vec::new(),
    );
    let e = o.report["error"].as_str().unwrap_or_default().to_string();
    assert!(
        o.weights.is_none() && e.contains("m200") && e.contains("orientations"),
        "{e}"
    );
    assert!(!dir.path().join("x.json").exists());

    // F/T: pairs by stamp within the tolerance; none paired is a clear error.
    let refs: Vec<(f64, Wrench)> = samples.iter().map(|s| (s.t_s + 0.0004, [1.0; 6])).collect();
    let o = solve_wrist_window(
        &model,
        &m,
        WristReference::ForceTorque,
        &[],
        samples.clone(),
        refs.clone(),
        0.001,
        &dir.path().join("ft.json"),
        Vec::new(),
    );
    assert_eq!(o.report["samples"], 240, "{}", o.report);
    let o = solve_wrist_window(
        &model,
        &m,
        WristReference::ForceTorque,
        &[],
        samples,
        refs,
        0.0001,
        &dir.path().join("ft.json"),
        Vec::new(),
    );
    let e = o.report["error"].as_str().unwrap_or_default().to_string();
    assert!(e.contains("no pose had a reference wrench"), "{e}");
}

fn tf_msg(stamp: Time, edges: &[(&str, &str, Pose)]) -> TfMessage {
    TfMessage {
        transforms: edges
            .iter()
            .map(|(parent, child, p)| {
                let (translation, rotation) = parts_from_pose(p);
                TransformStamped {
                    header: Header {
                        stamp,
                        frame_id: parent.to_string(),
                    },
                    child_frame_id: child.to_string(),
                    transform: Transform {
                        translation,
                        rotation,
                    },
                }
            })
            .collect(),
    }
}

#[test]
fn wrist_node_over_dds() {
    match reexec_in_private_netns(&[
        "wrist_node_over_dds",
        "--exact",
        "--nocapture",
        "--test-threads=1",
    ]) {
        Ok(Netns::Inside) => {}
        Ok(Netns::RanInside) => return,
        Ok(Netns::Skipped) => return eprintln!("skipped: LEAP_SKIP_DDS_TESTS=1"),
        Err(e) => panic!("{e}"),
    }
    let t_start = Instant::now();
    let dir = tempfile::tempdir().unwrap();
    let (model, _) = common::tiny_model();
    let model = Arc::new(model);
    let mech = Mechanism::paper_wrist();
    let mech_path = dir.path().join("wrist.toml");
    std::fs::write(&mech_path, mech.to_toml_string()).unwrap();
    let w0 = {
        let mut w = skewed_weights(&model, 0.0);
        w.actuator_names = (1..=6).map(|i| format!("hsa{i}")).collect();
        w
    };
    let w0_path = dir.path().join("w0.json");
    w0.save(&w0_path).unwrap();
    let w_true = skewed_weights(&model, 2.0);
    let out_path = dir.path().join("adapted.json");
    let cfg_text = format!(
        r#"
node_name = "leap_wrist"
localhost_only = true
[adaptation]
window_s = 1.0
reference_timeout_s = 0.5
align_tolerance_s = 0.001
service = "/leap/adapt"
command_topic = "/leap/adapt_command"
result_topic = "/leap/adaptation_result"
[wrist]
mechanism = "{}"
pose = {{ tag = {{ camera = "wrist_camera", tag = "wrist_tag" }} }}
servo = {{ topic = "/joint_states", joints = ["s0", "s1", "s2", "s3", "s4", "s5"] }}
output_topic = "/leap/wrist/wrench"
frame_id = "wrist_base"
actuator_topic_prefix = "/leap/wrist/hsa"
reference_topic = "/ft_sensor/wrench"
weights = "{}"
weights_out = "{}"
[[wrist.payloads]]
name = "m200"
payload = {{ mass_kg = 0.2, com_in_platform_m = [0.004, -0.002, 0.03] }}
gravity_frame = "world"
"#,
        mech_path.display(),
        w0_path.display(),
        out_path.display()
    );
    let cfg = NodeConfig::from_toml_str(&cfg_text, Path::new("wrist_node.toml")).unwrap();
    assert_eq!(
        cfg.wrist.as_ref().unwrap().payloads[0].service_name(),
        "leap/adapt_payload/m200"
    );
    let stop = Arc::new(AtomicBool::new(false));
    let node_thread = {
        let (stop, model) = (stop.clone(), model.clone());
        std::thread::spawn(move || run_model_node(cfg, model, None, stop))
    };

    let mut node = peer::tester("leap_wrist_tester");
    let sensor = sensor_qos(50);
    let deep = peer::deep_qos();
    let reliable = peer::reliable_qos();
    let t_tf = topic(&node, "/tf", tn::TF_MESSAGE, &sensor);
    let t_js = topic(&node, "/joint_states", tn::JOINT_STATE, &sensor);
    let t_ft = topic(&node, "/ft_sensor/wrench", tn::WRENCH_STAMPED, &sensor);
    let t_out = topic(&node, "/leap/wrist/wrench", tn::WRENCH_STAMPED, &deep);
    let t_cmd = topic(&node, "/leap/adapt_command", tn::STRING, &reliable);
    let t_res = topic(&node, "/leap/adaptation_result", tn::STRING, &reliable);
    let pub_tf = node
        .create_publisher::<TfMessage>(&t_tf, Some(sensor.clone()))
        .unwrap();
    let pub_js = node
        .create_publisher::<JointState>(&t_js, Some(sensor.clone()))
        .unwrap();
    let pub_ft = node
        .create_publisher::<WrenchStamped>(&t_ft, Some(sensor.clone()))
        .unwrap();
    let pub_cmd = node
        .create_publisher::<String>(&t_cmd, Some(reliable.clone()))
        .unwrap();
    let sub_out = node
        .create_subscription::<WrenchStamped>(&t_out, Some(deep.clone()))
        .unwrap();
    let sub_shares: Vec<_> = (0..6)
        .map(|i| {
            let t = topic(
                &node,
                &format!("/leap/wrist/hsa{i}"),
                tn::WRENCH_STAMPED,
                &deep,
            );
            node.create_subscription::<WrenchStamped>(&t, Some(deep.clone()))
                .unwrap()
        })
        .collect();
    let sub_res = node
        .create_subscription::<String>(&t_res, Some(reliable.clone()))
        .unwrap();
    let mut client = |name: &str| {
        node.create_client::<TriggerRequest, TriggerResponse>(
            ServiceMapping::Cyclone,
            &Name::parse(name).unwrap(),
            &leap_ros2::names::service_type_name(tn::TRIGGER).unwrap(),
            reliable.clone(),
            reliable.clone(),
        )
        .unwrap()
    };
    let ft_client = client("/leap/adapt");
    let payload_client = client("/leap/adapt_payload/m200");

    let mo = motion(&mech, 3000, 7);
    let (t_base_camera, t_platform_tag) = (mech.t_base_camera(), mech.t_platform_tag());
    let stamp_of = |k: usize| Time::from_secs_f64(1000.0 + k as f64 * 0.005);
    // Sample k: the servo block of k+1 (stamped at its first sample, so the node keeps
    // using block k's until then), then the tag detection and the arm's pose, together.
    let publish_servo = |j: usize| {
        let mut names: Vec<String> = JOINTS.iter().rev().map(|s| s.to_string()).collect();
        names.insert(2, "gripper".into());
        let mut pos: Vec<f64> = mo.servo[j].iter().rev().copied().collect();
        pos.insert(2, 9.0);
        pub_js
            .publish(JointState {
                header: Header {
                    stamp: stamp_of(j),
                    frame_id: String::new(),
                },
                name: names,
                position: pos,
                velocity: Vec::new(),
                effort: Vec::new(),
            })
            .unwrap();
    };
    // The next servo block after `k`, its JointState sent well before its first pose.
    let at_block = |k: usize| {
        let b = (k / 10 + 1) * 10;
        publish_servo(b);
        std::thread::sleep(Duration::from_millis(50));
        b
    };
    let publish = |k: usize, with_ft: Option<&MultiEnsembleWeights>| {
        if k.is_multiple_of(10) {
            for j in [k, k + 10] {
                publish_servo(j);
            }
        }
        let t_camera_tag = t_base_camera.inverse() * mo.platform[k] * t_platform_tag;
        let world_base = Isometry3::from_parts(
            nalgebra::Translation3::new(0.3, 0.1, 0.5),
            gravity_orientation(k),
        );
        pub_tf
            .publish(tf_msg(
                stamp_of(k),
                &[
                    ("wrist_camera", "wrist_tag", t_camera_tag),
                    ("world", "wrist_base", world_base),
                ],
            ))
            .unwrap();
        if let Some(w) = with_ft {
            let truth = library_total(&model, &mech, w, &mo.platform[k], &mo.servo[k]);
            pub_ft
                .publish(WrenchStamped {
                    header: Header {
                        stamp: stamp_of(k),
                        frame_id: "ft_sensor".into(),
                    },
                    wrench: msgs::Wrench::from_array(truth),
                })
                .unwrap();
        }
    };
    let drain = |got: &mut BTreeMap<(i32, u32), Wrench>| {
        while let Ok(Some((m, _))) = sub_out.take() {
            assert_eq!(m.header.frame_id, "wrist_base");
            got.insert(
                (m.header.stamp.sec, m.header.stamp.nanosec),
                m.wrench.to_array(),
            );
        }
    };
    let key = |k: usize| {
        let s = stamp_of(k);
        (s.sec, s.nanosec)
    };
    // Publishes samples from `from` on at 200 Hz until `n` of them have come back.
    let run_samples = |from: usize, n: usize, got: &mut BTreeMap<(i32, u32), Wrench>| -> usize {
        let mut k = from;
        let deadline = Instant::now() + Duration::from_secs(15);
        while (from..k).filter(|j| got.contains_key(&key(*j))).count() < n {
            assert!(
                Instant::now() < deadline,
                "fewer than {n} wrist wrenches back within 15 s"
            );
            publish(k, None);
            k += 1;
            std::thread::sleep(Duration::from_millis(5));
            drain(got);
        }
        std::thread::sleep(Duration::from_millis(100));
        drain(got);
        k
    };
    let check = |from: usize,
                 to: usize,
                 w: &MultiEnsembleWeights,
                 got: &BTreeMap<(i32, u32), Wrench>,
                 what: &str| {
        let mut n = 0;
        for k in from..to {
            if let Some(g) = got.get(&key(k)) {
                let e = library_total(&model, &mech, w, &mo.platform[k], &mo.servo[k]);
                assert!(
                    close(g, &e, 1e-6),
                    "{what}, sample {k}: node {g:?} vs predict_multi {e:?}"
                );
                n += 1;
            }
        }
        n
    };

    // Discovery: until the node answers.
    let mut got = BTreeMap::new();
    let mut next = 0;
    let deadline = Instant::now() + Duration::from_secs(20);
    while got.is_empty() {
        assert!(
            Instant::now() < deadline,
            "no wrist wrench from the node within 20 s"
        );
        publish(next, None);
        next += 1;
        std::thread::sleep(Duration::from_millis(50));
        drain(&mut got);
    }
    std::thread::sleep(Duration::from_millis(300));
    drain(&mut got);
    next = at_block(next);
    got.clear();
    for s in &sub_shares {
        while let Ok(Some(_)) = s.take() {}
    }

    // Phase 1: the initial weights file, every wrench equal to the library's.
    let p1 = next;
    next = run_samples(p1, 100, &mut got);
    let n1 = check(p1, next, &w0, &got, "initial weights");
    assert!(n1 >= 100, "{n1}");
    // The six shares (per-HSA topics) sum to the total.
    let mut shares: BTreeMap<(i32, u32), (usize, Wrench)> = BTreeMap::new();
    for s in &sub_shares {
        while let Ok(Some((m, _))) = s.take() {
            let e = shares
                .entry((m.header.stamp.sec, m.header.stamp.nanosec))
                .or_insert((0, [0.0; 6]));
            e.0 += 1;
            for c in 0..6 {
                e.1[c] += m.wrench.to_array()[c];
            }
        }
    }
    let mut summed = 0;
    for (k, (n, sum)) in &shares {
        if let (6, Some(t)) = (*n, got.get(k)) {
            assert!(close(sum, t, 1e-9), "shares {sum:?} vs total {t:?}");
            summed += 1;
        }
    }
    assert!(summed >= 90, "only {summed} complete sets of six shares");

    // An unknown payload on the command topic: refused by name, weights kept.
    pub_cmd.publish("payload nosuch".to_string()).unwrap();
    let deadline = Instant::now() + Duration::from_secs(10);
    let refusal = loop {
        if let Ok(Some((m, _))) = sub_res.take() {
            break m;
        }
        assert!(
            Instant::now() < deadline,
            "no refusal for an unknown payload"
        );
        std::thread::sleep(Duration::from_millis(10));
    };
    assert!(
        refusal.contains("nosuch") && refusal.contains("m200"),
        "{refusal}"
    );

    // Phase 2: F/T adaptation through the Trigger service (resent until matched).
    let call = |c: &ros2_client::dds::Client<TriggerRequest, TriggerResponse>,
                mut k: usize,
                ft: Option<&MultiEnsembleWeights>|
     -> (TriggerResponse, usize) {
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            c.send_request(TriggerRequest::default()).unwrap();
            let resend = Instant::now() + Duration::from_secs(3);
            while Instant::now() < resend {
                if let Ok(Some((_, r))) = c.receive_response() {
                    return (r, k);
                }
                publish(k, ft);
                k += 1;
                std::thread::sleep(Duration::from_millis(5));
            }
            assert!(Instant::now() < deadline, "no service response within 20 s");
        }
    };
    let (r, k) = call(&ft_client, next, Some(&w_true));
    next = at_block(k);
    assert!(r.success, "F/T adaptation failed: {}", r.message);
    let doc: serde_json::Value = serde_json::from_str(&r.message).unwrap();
    assert_eq!(doc["reference"], "force/torque sensor", "{doc}");
    assert!(doc["samples"].as_u64().unwrap() >= 100, "{doc}");
    let w_ft = MultiEnsembleWeights::load(&out_path).unwrap();
    assert_ne!(w_ft, w0);
    assert_eq!(w_ft.actuator_names, w0.actuator_names);
    got.clear();
    let p2 = next;
    next = run_samples(p2, 60, &mut got);
    assert!(check(p2, next, &w_ft, &got, "after F/T adaptation") >= 60);
    // The fit: the adapted weights reproduce the reference better than the initial ones.
    let err = |w: &MultiEnsembleWeights| -> f64 {
        (p2..next)
            .map(|k| {
                let t = library_total(&model, &mech, &w_true, &mo.platform[k], &mo.servo[k]);
                let p = library_total(&model, &mech, w, &mo.platform[k], &mo.servo[k]);
                (0..6).map(|c| (t[c] - p[c]).powi(2)).sum::<f64>()
            })
            .sum()
    };
    assert!(
        err(&w_ft) < 0.1 * err(&w0),
        "{} vs {}",
        err(&w_ft),
        err(&w0)
    );
    while let Ok(Some(_)) = sub_res.take() {}

    // Phase 3: the payload's Trigger service; gravity from world -> wrist_base on /tf.
    let (r, k) = call(&payload_client, next, None);
    next = at_block(k);
    assert!(r.success, "payload adaptation failed: {}", r.message);
    let doc: serde_json::Value = serde_json::from_str(&r.message).unwrap();
    assert_eq!(doc["payload"], "m200", "{doc}");
    assert_eq!(doc["samples_without_gravity"], 0, "{doc}");
    assert!(doc["samples"].as_u64().unwrap() >= 100, "{doc}");
    assert!(
        doc["orientation_spread_rad"].as_f64().unwrap() > 0.5,
        "{doc}"
    );
    let w_pl = MultiEnsembleWeights::load(&out_path).unwrap();
    assert_ne!(w_pl, w_ft);
    got.clear();
    let p3 = next;
    next = run_samples(p3, 60, &mut got);
    assert!(check(p3, next, &w_pl, &got, "after payload adaptation") >= 60);
    // The same JSON went to the result topic.
    let deadline = Instant::now() + Duration::from_secs(5);
    let published = loop {
        if let Ok(Some((m, _))) = sub_res.take() {
            break m;
        }
        assert!(Instant::now() < deadline, "no result on the result topic");
        std::thread::sleep(Duration::from_millis(10));
    };
    assert_eq!(published, r.message);

    stop.store(true, Ordering::Relaxed);
    let summary = node_thread.join().unwrap().expect("node ran");
    assert_eq!(summary.adaptations_ok, 2, "{summary:?}");
    assert!(summary.actuator_shares_out >= 600, "{summary:?}");
    eprintln!(
        "wrist node test: {next} samples, {:.1} s in the namespace",
        t_start.elapsed().as_secs_f64()
    );
}
