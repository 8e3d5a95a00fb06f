//! Latency from a pose message in (/tf) to the wrench message out, one HSA.
//!
//! The node runs in-process ([`leap_ros2::run_model_node`] on its own thread)
//! and talks to this benchmark's own DDS participant over real RTPS on
//! loopback, inside a private network namespace the benchmark creates (root,
//! `unshare -n`), so nothing leaves the machine. Each iteration publishes one
//! TfMessage and busy-polls the wrench subscription until the reply with that
//! stamp arrives. Goal: under 1 ms.

#[path = "../tests/common/mod.rs"]
mod common;

use criterion::Criterion;
use leap_ros2::msgs::{type_names as tn, TfMessage, Time, WrenchStamped};
use leap_ros2::netns::{reexec_in_private_netns, Netns};
use leap_ros2::{make_context, run_model_node, sensor_qos, NodeConfig};
use rand::SeedableRng;
use ros2_client::{Name, NodeName, NodeOptions};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let argv: Vec<&str> = args.iter().map(|s| s.as_str()).collect();
    match reexec_in_private_netns(&argv) {
        Ok(Netns::Inside) => {}
        Ok(Netns::RanInside) => return,
        Ok(Netns::Skipped) => {
            eprintln!("latency bench skipped: LEAP_SKIP_DDS_TESTS=1");
            return;
        }
        Err(e) => panic!("{e}"),
    }
    let dir = tempfile::tempdir().unwrap();
    let (model, _) = common::tiny_model();
    let mut cfg = NodeConfig::single_tf("hsa_base", "hsa_top");
    cfg.localhost_only = true;
    cfg.adaptation.service = None;
    cfg.actuators[0].output_topic = "/leap/wrench".into();
    cfg.actuators[0].weights_out = dir.path().join("w.json");
    let stop = Arc::new(AtomicBool::new(false));
    let node_thread = {
        let (stop, model) = (stop.clone(), Arc::new(model));
        std::thread::spawn(move || run_model_node(cfg, model, None, stop).expect("node runs"))
    };

    let ctx = make_context(0, true).unwrap();
    let mut node = ctx
        .new_node(
            NodeName::new("/", "leap_latency_bench").unwrap(),
            NodeOptions::new(),
        )
        .unwrap();
    let q = sensor_qos(5);
    let t_tf = node
        .create_topic(
            &Name::parse("/tf").unwrap(),
            leap_ros2::names::message_type_name(tn::TF_MESSAGE).unwrap(),
            &q,
        )
        .unwrap();
    let t_out = node
        .create_topic(
            &Name::parse("/leap/wrench").unwrap(),
            leap_ros2::names::message_type_name(tn::WRENCH_STAMPED).unwrap(),
            &q,
        )
        .unwrap();
    let pub_tf = node
        .create_publisher::<TfMessage>(&t_tf, Some(q.clone()))
        .unwrap();
    let sub = node
        .create_subscription::<WrenchStamped>(&t_out, Some(q.clone()))
        .unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let poses = leap_method::synthetic::SyntheticProblem::poses(1024, &mut rng);
    let mut k: u32 = 0;
    // One round trip; None when the reply was lost (best effort) within 50 ms.
    let mut round_trip = || -> Option<Duration> {
        k += 1;
        let stamp = Time { sec: 1, nanosec: k };
        let msg = common::peer::tf_of_pose(stamp, &poses[k as usize % poses.len()]);
        let t = Instant::now();
        pub_tf.publish(msg).unwrap();
        loop {
            if let Ok(Some((m, _))) = sub.take() {
                if m.header.stamp == stamp {
                    return Some(t.elapsed());
                }
            }
            if t.elapsed() > Duration::from_millis(50) {
                return None;
            }
            std::hint::spin_loop();
        }
    };
    let deadline = Instant::now() + Duration::from_secs(20);
    while round_trip().is_none() {
        assert!(Instant::now() < deadline, "node did not answer within 20 s");
    }
    for _ in 0..200 {
        round_trip();
    }
    // Percentiles of a plain run, then criterion's estimate.
    let mut lat: Vec<f64> = Vec::new();
    let mut lost = 0;
    for _ in 0..3000 {
        match round_trip() {
            Some(d) => lat.push(d.as_secs_f64() * 1e6),
            None => lost += 1,
        }
    }
    lat.sort_by(f64::total_cmp);
    let pct = |p: f64| lat[((lat.len() - 1) as f64 * p) as usize];
    println!(
        "pose in -> wrench out over DDS loopback, 1 HSA: median {:.0} us, p90 {:.0} us, p99 {:.0} us, max {:.0} us ({} samples, {lost} lost)",
        pct(0.5),
        pct(0.9),
        pct(0.99),
        lat[lat.len() - 1],
        lat.len()
    );
    let mut c = Criterion::default().configure_from_args();
    c.bench_function("pose_in_to_wrench_out_1_hsa", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for _ in 0..iters {
                total += round_trip().unwrap_or(Duration::from_millis(50));
            }
            total
        })
    });
    c.final_summary();
    stop.store(true, Ordering::Relaxed);
    let s = node_thread.join().unwrap();
    println!("node summary: {}", serde_json::to_string(&s).unwrap());
}
