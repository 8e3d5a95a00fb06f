//! Several actuators in one node (the wrist case): PoseStamped sources, one
//! wrench per actuator and their total in the common frame, checked against
//! leap-method's predictions moved by each base's fixed transform; a NaN pose is
//! dropped and counted. The node runs in-process here (its own thread) and talks
//! over DDS on loopback inside a private network namespace.

mod common;

use leap_method::{AdaptedPredictor, Pose, Wrench};
use leap_ros2::frames::{parts_from_pose, wrench_in_frame};
use leap_ros2::msgs::{type_names as tn, Header, PoseStamped, Time, WrenchStamped};
use leap_ros2::{
    make_context, msgs, run_model_node, sensor_qos, uniform_weights, ActuatorConfig,
    FixedTransform, NodeConfig, PoseSource, TotalConfig,
};
use rand::SeedableRng;
use ros2_client::{Name, NodeName, NodeOptions};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

fn actuator(name: &str, base: FixedTransform, dir: &std::path::Path) -> ActuatorConfig {
    ActuatorConfig {
        name: name.into(),
        pose: PoseSource::PoseStamped {
            topic: format!("/{name}/pose"),
        },
        servo: None,
        output_topic: format!("/{name}/wrench"),
        std_topic: None,
        frame_id: format!("{name}_base"),
        reference_topic: None,
        weights: None,
        weights_out: dir.join(format!("{name}.json")),
        base_in_common: base,
        pose_clock_offset_s: 0.0,
        reference_clock_offset_s: 0.0,
    }
}

fn pose_msg(stamp: Time, p: &Pose) -> PoseStamped {
    let (t, q) = parts_from_pose(p);
    PoseStamped {
        header: Header {
            stamp,
            frame_id: "base".into(),
        },
        pose: msgs::Pose {
            position: msgs::Point(t),
            orientation: q,
        },
    }
}

fn wait_for(
    sub: &ros2_client::dds::Subscription<WrenchStamped>,
    stamp: Time,
    what: &str,
) -> Wrench {
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        if let Ok(Some((m, _))) = sub.take() {
            if m.header.stamp == stamp {
                return m.wrench.to_array();
            }
        } else {
            assert!(
                Instant::now() < deadline,
                "no {what} at stamp {stamp:?} within 10 s"
            );
            std::thread::sleep(Duration::from_millis(1));
        }
    }
}

#[test]
fn two_actuators_and_their_total() {
    if !common::inside_private_netns("two_actuators_and_their_total", &[]) {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let (model, _) = common::tiny_model();
    let h = std::f64::consts::FRAC_1_SQRT_2;
    let base1 = FixedTransform {
        translation_m: [0.1, 0.0, 0.0],
        rotation_wxyz: [h, 0.0, 0.0, h],
    };
    let mut cfg = NodeConfig::single_tf("unused", "unused_top");
    cfg.localhost_only = true;
    cfg.adaptation.service = None;
    cfg.adaptation.command_topic = None;
    cfg.actuators = vec![
        actuator("hsa0", FixedTransform::default(), dir.path()),
        actuator("hsa1", base1.clone(), dir.path()),
    ];
    cfg.total = Some(TotalConfig {
        topic: "/wrist/wrench_total".into(),
        frame_id: "wrist_base".into(),
    });
    let model = Arc::new(model);
    let stop = Arc::new(AtomicBool::new(false));
    let node_thread = {
        let (stop, model) = (stop.clone(), model.clone());
        std::thread::spawn(move || run_model_node(cfg, model, None, stop))
    };

    let ctx = make_context(0, true).unwrap();
    let mut node = ctx
        .new_node(
            NodeName::new("/", "leap_multi_tester").unwrap(),
            NodeOptions::new(),
        )
        .unwrap();
    let q = sensor_qos(5);
    let deep = sensor_qos(1000);
    let topic = |n: &str, ty: &str| {
        node.create_topic(
            &Name::parse(n).unwrap(),
            leap_ros2::names::message_type_name(ty).unwrap(),
            &q,
        )
        .unwrap()
    };
    let (tp0, tp1) = (
        topic("/hsa0/pose", tn::POSE_STAMPED),
        topic("/hsa1/pose", tn::POSE_STAMPED),
    );
    let (tw0, tt) = (
        topic("/hsa0/wrench", tn::WRENCH_STAMPED),
        topic("/wrist/wrench_total", tn::WRENCH_STAMPED),
    );
    let p0 = node
        .create_publisher::<PoseStamped>(&tp0, Some(q.clone()))
        .unwrap();
    let p1 = node
        .create_publisher::<PoseStamped>(&tp1, Some(q.clone()))
        .unwrap();
    let w0 = node
        .create_subscription::<WrenchStamped>(&tw0, Some(deep.clone()))
        .unwrap();
    let total = node
        .create_subscription::<WrenchStamped>(&tt, Some(deep))
        .unwrap();

    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let poses = leap_method::synthetic::SyntheticProblem::poses(200, &mut rng);
    let mut pred = AdaptedPredictor::new(&model, &uniform_weights(&model).unwrap()).unwrap();
    let t1 = base1.isometry();

    // Discovery: until a total comes back (both actuators have a wrench).
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut k = 0u32;
    loop {
        k += 1;
        p0.publish(pose_msg(Time { sec: 1, nanosec: k }, &poses[0]))
            .unwrap();
        p1.publish(pose_msg(Time { sec: 2, nanosec: k }, &poses[1]))
            .unwrap();
        std::thread::sleep(Duration::from_millis(50));
        if let Ok(Some(_)) = total.take() {
            break;
        }
        assert!(Instant::now() < deadline, "no total wrench within 20 s");
    }
    std::thread::sleep(Duration::from_millis(200));
    while let Ok(Some(_)) = total.take() {}
    while let Ok(Some(_)) = w0.take() {}

    let mut valid = 0;
    for i in 0..30 {
        let (a, b) = (&poses[2 + 2 * i], &poses[3 + 2 * i]);
        let s0 = Time {
            sec: 10,
            nanosec: i as u32,
        };
        p0.publish(pose_msg(s0, a)).unwrap();
        let got0 = wait_for(&w0, s0, "hsa0 wrench");
        let e0 = pred.predict(a, None).unwrap();
        assert!(
            got0.iter().zip(&e0).all(|(x, y)| (x - y).abs() < 1e-9),
            "{got0:?} vs {e0:?}"
        );
        let s1 = Time {
            sec: 11,
            nanosec: i as u32,
        };
        p1.publish(pose_msg(s1, b)).unwrap();
        let got = wait_for(&total, s1, "total");
        let (c0, c1) = (
            wrench_in_frame(&Pose::identity(), &e0),
            wrench_in_frame(&t1, &pred.predict(b, None).unwrap()),
        );
        for c in 0..6 {
            assert!(
                (got[c] - (c0[c] + c1[c])).abs() < 1e-9 * (1.0 + got[c].abs()),
                "total component {c}: {got:?} vs {c0:?} + {c1:?}"
            );
        }
        valid += 2;
    }
    // A NaN pose is dropped, counted, and the node keeps going.
    let mut bad = pose_msg(
        Time {
            sec: 20,
            nanosec: 0,
        },
        &poses[0],
    );
    bad.pose.position.0.x = f64::NAN;
    p0.publish(bad).unwrap();
    let s = Time {
        sec: 21,
        nanosec: 0,
    };
    p0.publish(pose_msg(s, &poses[0])).unwrap();
    wait_for(&w0, s, "hsa0 wrench after a NaN pose");
    stop.store(true, Ordering::Relaxed);
    let summary = node_thread.join().unwrap().expect("node ran");
    assert_eq!(summary.dropped_nonfinite, 1, "{summary:?}");
    assert!(summary.poses_in > valid, "{summary:?}");
    assert!(summary.totals_out >= 60, "{summary:?}");
}
