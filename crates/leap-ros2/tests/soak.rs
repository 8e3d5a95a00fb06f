//! Fault injection into the live node (issue 12): a soak of the node binary under a
//! peer that breaks every input it can, with a ledger of what it sent so that every
//! check is exact.
//!
//! The node under test (`leap-ros2-node`, a child process) lives through the whole
//! soak, so its memory is measured over all of it. A second node, the victim, is
//! started, SIGKILLed at seeded moments around its weights save and restarted, many
//! times; it has its own topics (`/victim/...`) so the main ledger stays exact.
//! Everything runs over real RTPS inside the private network namespace of
//! `leap_ros2::netns`, with the shared test participant of `common::peer`.
//!
//! The fault schedule runs in phases, cycling until the duration is spent (one
//! full cycle at least): a good adaptation window with a burst of adaptation
//! requests inside it (40/s), NaN/inf F/T bursts and a forward clock jump; windows
//! that must not replace the weights (F/T dropout, only non-finite F/T, an F/T
//! clock offset so nothing pairs, a frozen pose); an F/T publisher reconnect (new
//! GUID); pose faults (NaN, inf, zero and tiny quaternions, non-unit quaternions
//! from 1e-5 to 1e200, duplicates, out-of-order and backwards stamps, negative
//! stamps, absurd translations); malformed CDR on /tf, the F/T topic and the
//! command topic; a restart of the whole publishing participant (new GUIDs); and
//! the kill phase.
//!
//! Checks: every valid pose gets exactly one wrench per copy sent, matched by
//! stamp, equal to leap-method's prediction with the weights that should be in
//! use (the previous or next weights while an adaptation is outstanding, since
//! the swap falls between two messages); no wrench for an invalid pose and no
//! non-finite value ever; latency (pose publish -> wrench receive) below a bound;
//! faulty windows leave the weights file byte for byte and the predictions on the
//! old weights; after every kill the victim's weights file is the old one or a
//! whole new one, and the restarted victim predicts with it; the node's own
//! counters agree with the ledger; RSS stays bounded.
//!
//! `soak_ci` runs ~60 s in CI; `soak_long` (ignored) runs 10 minutes:
//! `nice -n 5 cargo test --workspace --test soak -- --ignored --nocapture` (the
//! workspace's dev profile builds the crates at opt-level 1, dependencies at 3).
//! `LEAP_SOAK_SECONDS` overrides either duration, `LEAP_SOAK_SEED` the seed.

mod common;

use common::peer::{self, topic};

use leap_method::synthetic::SyntheticProblem;
use leap_method::{AdaptedPredictor, LeapModel, Pose, TrustedWeights, Wrench};
use leap_ros2::frames::{parts_from_pose, pose_from_parts};
use leap_ros2::msgs::{
    self, type_names as tn, Header, PoseStamped, Quaternion, TfMessage, Time, Vector3,
    WrenchStamped,
};
use leap_ros2::{sensor_qos, uniform_weights};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use ros2_client::dds::rustdds::Topic;
use ros2_client::dds::{Node, Publisher};
use ros2_client::qos::History;
use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Pose (and F/T) period: 200 Hz, the rate of node_e2e.
const PERIOD: Duration = Duration::from_millis(5);
/// The node's keep-last depth on its inputs. A node that answers later than
/// `QOS_DEPTH * PERIOD` (1 s) would be overwriting poses it has not read: that is
/// the stall the latency bound asserts against. A scheduler hiccup on a loaded
/// 2-core machine is tens of ms, so the bound is honest there and still fails a
/// node that blocks on a solve or a save (hundreds of ms and more).
const QOS_DEPTH: usize = 200;
const LATENCY_BOUND_S: f64 = QOS_DEPTH as f64 * 0.005;
const WINDOW_S: f64 = 1.5;
const VICTIM_WINDOW_S: f64 = 1.0;
/// Keep-last depth of the injector's best-effort writers. RustDDS evicts the oldest
/// unsent samples of a best-effort writer past its history depth, so a writer of
/// depth 5 whose participant's event loop is starved for 25 ms (a victim starting,
/// a build on the other core) silently drops poses that were never on the wire:
/// the first 10-minute run lost 38 valid poses and one invalid one that way, with
/// the kernel's UDP counters at zero. 10 s of samples cannot be evicted unsent.
const INJECTOR_DEPTH: usize = 2000;
/// Generous waits: they only bound a failing run; a passing run never waits them out.
const WAIT: Duration = Duration::from_secs(40);
/// Adaptation requests sent into an open window, 25 ms apart (40/s); fewer than
/// the result writer's keep-last 10, so no refusal can be overwritten unread.
const BURST: usize = 8;
const DAMAGES: [[bool; 4]; 4] = [
    [false, true, false, false],
    [true, false, false, false],
    [false, false, true, false],
    [false, false, false, true],
];

type Key = (i32, u32);

fn key(t: Time) -> Key {
    (t.sec, t.nanosec)
}

struct KillOnDrop(Child);
impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Bytes RustDDS's CDR serialiser writes as they are (a tuple of u8 has no length
/// prefix). Published under a node topic's name and DDS type name, the node's
/// reader matches it (RustDDS matches on names only) and gets exactly these bytes
/// after the encapsulation header: malformed CDR on the node's own topics.
#[derive(Debug)]
struct Raw(Vec<u8>);
impl serde::Serialize for Raw {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeTuple;
        let mut t = s.serialize_tuple(self.0.len())?;
        for b in &self.0 {
            t.serialize_element(b)?;
        }
        t.end()
    }
}

fn cdr<T: serde::Serialize>(m: &T) -> Vec<u8> {
    ros2_client::dds::rustdds::cdr_encoding::to_vec::<T, byteorder::LittleEndian>(m).unwrap()
}

/// Whether `b` decodes as a `T`, as it is or zero-padded to a multiple of 4 (the
/// RTPS submessage alignment a receiver cannot tell from payload).
fn decodes<T: serde::de::DeserializeOwned>(b: &[u8]) -> bool {
    let mut padded = b.to_vec();
    padded.resize(b.len().div_ceil(4) * 4, 0);
    [b, &padded[..]].iter().any(|b| {
        ros2_client::dds::rustdds::cdr_encoding::from_bytes::<T, byteorder::LittleEndian>(b).is_ok()
    })
}

fn ft_msg(stamp: Time, w: Wrench) -> WrenchStamped {
    WrenchStamped {
        header: Header {
            stamp,
            frame_id: "ft_sensor".into(),
        },
        wrench: msgs::Wrench::from_array(w),
    }
}

fn close(a: &Wrench, b: &Wrench) -> bool {
    a.iter()
        .zip(b)
        .all(|(x, y)| (x - y).abs() <= 1e-9 * (1.0 + y.abs()))
}

/// What the observer participant saw, with the instant it took it.
enum Seen {
    Wrench(Instant, WrenchStamped),
    Result(String),
    VictimWrench(Instant, WrenchStamped),
    VictimResult(Instant, String),
    /// The observer matched the main node's writers.
    Ready,
}

/// The participant that only listens (wrenches, results), so that restarting the
/// publishing participant never costs a received message. Polls every 1 ms: the
/// latency figures include up to 1 ms of that.
fn observer(stop: Arc<AtomicBool>, tx: mpsc::Sender<Seen>) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        let (mut node, spinner) = peer::spinning_tester("leap_soak_observer");
        let sensor = sensor_qos(5);
        let deep = peer::deep_qos();
        let results_qos = peer::reliable_qos().history(History::KeepLast { depth: 1000 });
        let mut subs_w = Vec::new();
        let mut subs_r = Vec::new();
        for name in ["/leap/wrench", "/victim/wrench"] {
            let t = topic(&node, name, tn::WRENCH_STAMPED, &sensor);
            subs_w.push(
                node.create_subscription::<WrenchStamped>(&t, Some(deep.clone()))
                    .unwrap(),
            );
        }
        for name in ["/leap/adaptation_result", "/victim/adaptation_result"] {
            let t = topic(&node, name, tn::STRING, &results_qos);
            subs_r.push(
                node.create_subscription::<String>(&t, Some(results_qos.clone()))
                    .unwrap(),
            );
        }
        let (w, vw) = (&subs_w[0], &subs_w[1]);
        let (r, vr) = (&subs_r[0], &subs_r[1]);
        // Matched with the main node's wrench and result writers before anything is
        // sent, so that no wrench the node publishes is missed (its writers are
        // volatile: a reader matched late gets nothing from before), then a grace
        // period for the writer side of the same matches.
        let deadline = Instant::now() + WAIT;
        while w.get_publisher_count(&node) == 0 || r.get_publisher_count(&node) == 0 {
            if Instant::now() > deadline || stop.load(Ordering::Relaxed) {
                // No Ready: the soak fails waiting for it.
                return;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        std::thread::sleep(Duration::from_millis(500));
        let _ = tx.send(Seen::Ready);
        while !stop.load(Ordering::Relaxed) {
            let mut any = false;
            while let Ok(Some((m, _))) = w.take() {
                any |= tx.send(Seen::Wrench(Instant::now(), m)).is_ok();
            }
            while let Ok(Some((m, _))) = r.take() {
                any |= tx.send(Seen::Result(m)).is_ok();
            }
            while let Ok(Some((m, _))) = vw.take() {
                any |= tx.send(Seen::VictimWrench(Instant::now(), m)).is_ok();
            }
            while let Ok(Some((m, _))) = vr.take() {
                any |= tx.send(Seen::VictimResult(Instant::now(), m)).is_ok();
            }
            if !any {
                std::thread::sleep(Duration::from_millis(1));
            }
        }
        drop((subs_w, subs_r));
        drop(node);
        spinner.join().unwrap();
    })
}

/// The publishing participant: everything the injector sends. Dropped and
/// re-created for the "publisher restart with a new GUID" fault.
struct Injector {
    tf: Publisher<TfMessage>,
    ft: Publisher<WrenchStamped>,
    cmd: Publisher<String>,
    raw_tf: Publisher<Raw>,
    raw_ft: Publisher<Raw>,
    raw_cmd: Publisher<Raw>,
    v_pose: Publisher<PoseStamped>,
    v_ft: Publisher<WrenchStamped>,
    /// The victim's command topic of its current life (one per life, so a matched
    /// count of 1 means the live victim, not a killed one whose lease still runs).
    v_cmd: Option<Publisher<String>>,
    t_ft: Topic,
    node: Node,
    /// The node's spinner (matched counts are kept only while it spins).
    spinner: Option<std::thread::JoinHandle<()>>,
}

impl Injector {
    fn new(generation: u32) -> Injector {
        let (mut node, spinner) =
            peer::spinning_tester(&format!("leap_soak_injector_{generation}"));
        let sensor = sensor_qos(INJECTOR_DEPTH);
        let rel = peer::reliable_qos();
        let t_tf = topic(&node, "/tf", tn::TF_MESSAGE, &sensor);
        let t_ft = topic(&node, "/ft_sensor/wrench", tn::WRENCH_STAMPED, &sensor);
        let t_cmd = topic(&node, "/leap/adapt_command", tn::STRING, &rel);
        let t_vp = topic(&node, "/victim/pose", tn::POSE_STAMPED, &sensor);
        let t_vft = topic(&node, "/victim/ft", tn::WRENCH_STAMPED, &sensor);
        Injector {
            tf: node.create_publisher(&t_tf, Some(sensor.clone())).unwrap(),
            ft: node.create_publisher(&t_ft, Some(sensor.clone())).unwrap(),
            cmd: node.create_publisher(&t_cmd, Some(rel.clone())).unwrap(),
            raw_tf: node.create_publisher(&t_tf, Some(sensor.clone())).unwrap(),
            raw_ft: node.create_publisher(&t_ft, Some(sensor.clone())).unwrap(),
            raw_cmd: node.create_publisher(&t_cmd, Some(rel.clone())).unwrap(),
            v_pose: node.create_publisher(&t_vp, Some(sensor.clone())).unwrap(),
            v_ft: node.create_publisher(&t_vft, Some(sensor.clone())).unwrap(),
            v_cmd: None,
            t_ft,
            node,
            spinner: Some(spinner),
        }
    }

    /// Drops the participant and waits for its spinner to end.
    fn close(mut self) {
        let spinner = self.spinner.take();
        drop(self);
        if let Some(h) = spinner {
            h.join().unwrap();
        }
    }

    /// Every main-node publisher sees the node's reader.
    fn matched(&self) -> bool {
        let n = &self.node;
        self.tf.get_subscription_count(n) >= 1
            && self.ft.get_subscription_count(n) >= 1
            && self.cmd.get_subscription_count(n) >= 1
            && self.raw_tf.get_subscription_count(n) >= 1
            && self.raw_ft.get_subscription_count(n) >= 1
            && self.raw_cmd.get_subscription_count(n) >= 1
    }
}

#[derive(Clone, Copy, PartialEq, Debug)]
enum Ft {
    Off,
    Good,
    /// NaN, +inf, -inf in turn.
    NonFinite,
    /// Stamped 2.5 ms after the pose (half a period): nothing pairs within 1 ms.
    Shifted,
}

#[derive(Clone, Copy, PartialEq, Debug)]
enum Fault {
    None,
    Nan,
    Inf,
    ZeroQuat,
    /// Quaternion scaled to norm 1e-7 (below the node's 1e-6 floor: dropped).
    TinyQuat,
    /// Quaternion scaled by this factor: a valid rotation once normalised.
    Scaled(f64),
    Duplicate,
    OutOfOrder,
    /// Translation 1e300 m: finite, so the node predicts; published iff finite.
    Absurd,
}

struct SentPose {
    pose: Pose,
    sent: Instant,
    epoch: usize,
    pending: bool,
    copies: u32,
    /// Sent before the node was known to read this publisher (may be lost by DDS).
    probe: bool,
    /// The phase of the schedule it was sent in.
    phase: &'static str,
}

#[derive(Default, Debug, Clone, Copy, PartialEq)]
enum KillOutcome {
    #[default]
    Old,
    NewNoResult,
    NewAfterResult,
}

struct Soak {
    dir: PathBuf,
    model: LeapModel,
    problem: SyntheticProblem,
    rng: ChaCha8Rng,
    pool: Vec<Pose>,
    inj: Option<Injector>,
    generation: u32,
    rx: mpsc::Receiver<Seen>,
    main: KillOnDrop,
    main_log: PathBuf,
    main_weights: PathBuf,
    t0: Instant,
    next_tick: Instant,
    /// When this tick's poses went out (before the publish calls).
    tick_at: Instant,
    last_rss: Instant,
    // The pose clock: stamp = region + n * 5 ms; a clock jump changes region.
    n: i64,
    region_ns: i64,
    jumps: i64,
    ft: Ft,
    damage: usize,
    frozen: Option<Pose>,
    probing: bool,
    phase: &'static str,
    // Ledger of the main node.
    sent: HashMap<Key, SentPose>,
    invalid: HashSet<Key>,
    received: Vec<(Instant, WrenchStamped)>,
    weights: Vec<TrustedWeights>,
    weights_bytes: Option<Vec<u8>>,
    pending: bool,
    window_results: Vec<serde_json::Value>,
    refusals: u64,
    counts: BTreeMap<&'static str, u64>,
    nonfinite_predictions: u64,
    rss_kb: Vec<(f64, u64)>,
    hwm_kb: u64,
    // The victim.
    victim: Option<KillOnDrop>,
    victim_life: u32,
    victim_feed: bool,
    victim_n: i64,
    victim_weights: PathBuf,
    victim_sent: HashMap<Key, (Pose, u32, Instant)>,
    victim_life_weights: Vec<TrustedWeights>,
    /// When each life was asked to adapt (None: never); poses sent before it
    /// must be answered with the weights the life started from.
    victim_cmd_at: Vec<Option<Instant>>,
    victim_received: Vec<(Instant, WrenchStamped)>,
    victim_results: Vec<(Instant, serde_json::Value)>,
    kills: Vec<(KillOutcome, bool)>,
    kill_delay_cal: f64,
}

fn node_cfg(
    name: &str,
    pose: &str,
    topics: [&str; 5],
    window: f64,
    weights: Option<&Path>,
    out: &Path,
) -> String {
    let [cmd, res, srv, output, ft] = topics;
    let w = weights
        .map(|p| format!("weights = \"{}\"\n", p.display()))
        .unwrap_or_default();
    format!(
        r#"
node_name = "{name}"
localhost_only = true
qos_depth = {QOS_DEPTH}
[adaptation]
window_s = {window}
reference_timeout_s = 0.5
align_tolerance_s = 0.001
service = "{srv}"
command_topic = "{cmd}"
result_topic = "{res}"
[[actuators]]
name = "hsa0"
pose = {pose}
output_topic = "{output}"
frame_id = "hsa_base"
reference_topic = "{ft}"
{w}weights_out = "{}"
"#,
        out.display()
    )
}

fn spawn_node(dir: &Path, tag: &str, cfg: &str, log: &Path) -> KillOnDrop {
    let cfg_path = dir.join(format!("{tag}.toml"));
    std::fs::write(&cfg_path, cfg).unwrap();
    let log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(log)
        .unwrap();
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_leap-ros2-node"));
    cmd.arg("--model")
        .arg(dir.join("model"))
        .arg("--config")
        .arg(&cfg_path)
        // RustDDS logs every full wake-up pipe at info: thousands of lines a second.
        .env("RUST_LOG", "info,rustdds=warn")
        .stderr(Stdio::from(log));
    if tag == "main" {
        // For profiling the node under test alone (docs/soak.md, "Where the memory goes"),
        // e.g. LEAP_SOAK_MAIN_NODE_ENV="LD_PRELOAD=/usr/lib/heaptrack/libheaptrack_preload.so
        // DUMP_HEAPTRACK_OUTPUT=/tmp/node.raw": space-separated NAME=VALUE pairs.
        if let Ok(extra) = std::env::var("LEAP_SOAK_MAIN_NODE_ENV") {
            for pair in extra.split_whitespace() {
                let (k, v) = pair.split_once('=').unwrap_or_else(|| {
                    panic!("LEAP_SOAK_MAIN_NODE_ENV: '{pair}' is not NAME=VALUE")
                });
                cmd.env(k, v);
            }
        }
    }
    KillOnDrop(cmd.spawn().expect("node binary starts"))
}

fn rss(pid: u32) -> Option<(u64, u64)> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let field = |k: &str| {
        s.lines()
            .find(|l| l.starts_with(k))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse().ok())
    };
    Some((field("VmRSS:")?, field("VmHWM:")?))
}

fn tail(p: &Path) -> String {
    let s = std::fs::read_to_string(p).unwrap_or_default();
    let lines: Vec<&str> = s.lines().collect();
    lines[lines.len().saturating_sub(30)..].join("\n")
}

impl Soak {
    fn count(&mut self, k: &'static str, by: u64) {
        *self.counts.entry(k).or_default() += by;
    }

    fn stamp(&self, n: i64) -> Time {
        Time::from_nanos(self.region_ns + n * 5_000_000)
    }

    fn inj(&self) -> &Injector {
        self.inj.as_ref().expect("injector")
    }

    fn fail(&self, msg: String) -> ! {
        panic!(
            "{msg}\n(at {:.1} s) main node log tail:\n{}",
            self.t0.elapsed().as_secs_f64(),
            tail(&self.main_log)
        )
    }

    /// Waits for the next 5 ms slot (no catch-up burst after a stall: a burst
    /// larger than the node's queue would be the test's fault, not the node's).
    fn pace(&mut self) {
        let now = Instant::now();
        if self.next_tick > now {
            std::thread::sleep(self.next_tick - now);
        }
        self.next_tick += PERIOD;
        let now = Instant::now();
        if now > self.next_tick + 10 * PERIOD {
            self.next_tick = now;
        }
    }

    /// One tick: a pose on /tf (with `fault`), the F/T sample of the current mode,
    /// the victim's pose and F/T when it is fed, then whatever was observed.
    fn step(&mut self, fault: Fault) {
        self.pace();
        self.tick_at = Instant::now();
        let n = self.n;
        self.n += 1;
        let pose = self
            .frozen
            .unwrap_or(self.pool[n as usize % self.pool.len()]);
        let st = self.stamp(n);
        let (t, q) = parts_from_pose(&pose);
        match fault {
            Fault::None | Fault::Duplicate => {
                let copies = if fault == Fault::Duplicate { 2 } else { 1 };
                for _ in 0..copies {
                    self.inj().tf.publish(peer::tf_base_top(st, t, q)).unwrap();
                }
                self.record(st, t, q, copies);
                self.count(
                    if copies == 2 {
                        "duplicate"
                    } else {
                        "valid_pose"
                    },
                    1,
                );
            }
            Fault::OutOfOrder => {
                // n + 1 goes out before n.
                let n2 = self.n;
                self.n += 1;
                let pose2 = self.pool[n2 as usize % self.pool.len()];
                let st2 = self.stamp(n2);
                let (t2, q2) = parts_from_pose(&pose2);
                self.inj()
                    .tf
                    .publish(peer::tf_base_top(st2, t2, q2))
                    .unwrap();
                self.record(st2, t2, q2, 1);
                self.inj().tf.publish(peer::tf_base_top(st, t, q)).unwrap();
                self.record(st, t, q, 1);
                self.count("out_of_order_pair", 1);
            }
            Fault::Scaled(s) => {
                let qs = Quaternion {
                    x: q.x * s,
                    y: q.y * s,
                    z: q.z * s,
                    w: q.w * s,
                };
                self.inj().tf.publish(peer::tf_base_top(st, t, qs)).unwrap();
                self.record(st, t, qs, 1);
                // The node must read it as the unit rotation it scales.
                let back = self.sent[&key(st)].pose;
                let err = (back.to_homogeneous() - pose.to_homogeneous()).norm();
                if err > 1e-9 {
                    self.fail(format!(
                        "quaternion scaled by {s:e} is not the same rotation ({err:e})"
                    ));
                }
                self.count("non_unit_quaternion", 1);
            }
            Fault::Absurd => {
                let ta = Vector3 {
                    x: 1e300,
                    y: -1e300,
                    z: 1e300,
                };
                self.inj().tf.publish(peer::tf_base_top(st, ta, q)).unwrap();
                self.record(st, ta, q, 1);
                self.count("absurd_translation", 1);
            }
            Fault::Nan | Fault::Inf | Fault::ZeroQuat | Fault::TinyQuat => {
                let (mut tb, mut qb) = (t, q);
                let name = match fault {
                    Fault::Nan => {
                        tb.y = f64::NAN;
                        "nan_pose"
                    }
                    Fault::Inf => {
                        qb.z = f64::INFINITY;
                        "inf_pose"
                    }
                    Fault::ZeroQuat => {
                        qb = Quaternion {
                            x: 0.0,
                            y: 0.0,
                            z: 0.0,
                            w: 0.0,
                        };
                        "zero_quaternion"
                    }
                    _ => {
                        qb = Quaternion {
                            x: q.x * 1e-7,
                            y: q.y * 1e-7,
                            z: q.z * 1e-7,
                            w: q.w * 1e-7,
                        };
                        "tiny_quaternion"
                    }
                };
                assert!(pose_from_parts(&tb, &qb).is_none());
                self.inj()
                    .tf
                    .publish(peer::tf_base_top(st, tb, qb))
                    .unwrap();
                self.invalid.insert(key(st));
                self.count(name, 1);
            }
        }
        // F/T on the same clock, from the synthetic actuator with the current damage.
        let w = self.problem.wrench(&DAMAGES[self.damage], &pose);
        match self.ft {
            Ft::Off => {}
            Ft::Good => {
                self.inj().ft.publish(ft_msg(st, w)).unwrap();
                self.count("ft", 1);
            }
            Ft::Shifted => {
                let s2 = Time::from_nanos(st.as_nanos() + 2_500_000);
                self.inj().ft.publish(ft_msg(s2, w)).unwrap();
                self.count("ft_clock_offset", 1);
            }
            Ft::NonFinite => {
                let bad = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY][n as usize % 3];
                let mut wb = w;
                wb[n as usize % 6] = bad;
                self.inj().ft.publish(ft_msg(st, wb)).unwrap();
                self.count("ft_nonfinite", 1);
            }
        }
        if self.victim_feed {
            self.feed_victim();
        }
        self.drain();
    }

    fn record(&mut self, st: Time, t: Vector3, q: Quaternion, copies: u32) {
        let pose = pose_from_parts(&t, &q).expect("a valid pose");
        let k = key(st);
        if self.sent.contains_key(&k) || self.invalid.contains(&k) {
            self.fail(format!("ledger: stamp {k:?} used twice"));
        }
        self.sent.insert(
            k,
            SentPose {
                pose,
                sent: self.tick_at,
                epoch: self.weights.len() - 1,
                pending: self.pending,
                copies,
                probe: self.probing,
                phase: self.phase,
            },
        );
    }

    fn feed_victim(&mut self) {
        let n = self.victim_n;
        self.victim_n += 1;
        let pose = self.pool[(n as usize * 7 + 3) % self.pool.len()];
        let st = Time::from_nanos(500_000_000_000_000 + n * 5_000_000);
        let (t, q) = parts_from_pose(&pose);
        let inj = self.inj();
        inj.v_pose
            .publish(PoseStamped {
                header: Header {
                    stamp: st,
                    frame_id: "hsa_base".into(),
                },
                pose: msgs::Pose {
                    position: msgs::Point(t),
                    orientation: q,
                },
            })
            .unwrap();
        let w = self
            .problem
            .wrench(&DAMAGES[(self.victim_life as usize) % 4], &pose);
        inj.v_ft.publish(ft_msg(st, w)).unwrap();
        self.victim_sent
            .insert(key(st), (pose, self.victim_life, Instant::now()));
    }

    fn drain(&mut self) {
        while let Ok(seen) = self.rx.try_recv() {
            match seen {
                Seen::Wrench(t, m) => self.received.push((t, m)),
                Seen::VictimWrench(t, m) => self.victim_received.push((t, m)),
                Seen::VictimResult(t, m) => {
                    let v = serde_json::from_str(&m).unwrap();
                    self.victim_results.push((t, v));
                }
                Seen::Result(m) => self.on_result(&m),
                Seen::Ready => {}
            }
        }
        if self.last_rss.elapsed() >= Duration::from_millis(500) {
            self.last_rss = Instant::now();
            if let Some(status) = self.main.0.try_wait().unwrap() {
                self.fail(format!("the node exited during the soak: {status}"));
            }
            if let Some((r, h)) = rss(self.main.0.id()) {
                self.rss_kb.push((self.t0.elapsed().as_secs_f64(), r));
                self.hwm_kb = h;
            }
        }
    }

    fn on_result(&mut self, text: &str) {
        let v: serde_json::Value = serde_json::from_str(text)
            .unwrap_or_else(|e| self.fail(format!("result is not JSON ({e}): {text}")));
        let err = v["error"].as_str().unwrap_or_default();
        if err.contains("already running") {
            self.refusals += 1;
            return;
        }
        if !self.pending {
            self.fail(format!("a window result with no window open: {v}"));
        }
        self.pending = false;
        if v["ok"] == true {
            let bytes = std::fs::read(&self.main_weights).unwrap();
            let w = TrustedWeights::from_json_slice(&bytes, &self.main_weights)
                .unwrap_or_else(|e| self.fail(format!("saved weights do not load: {e}")));
            w.weights.check_model(&self.model).unwrap();
            self.weights_bytes = Some(bytes);
            self.weights.push(w);
        } else {
            let now = std::fs::read(&self.main_weights).ok();
            if now != self.weights_bytes {
                self.fail(format!("a failed window changed the weights file: {v}"));
            }
            let last = self.weights.last().unwrap().clone();
            self.weights.push(last);
        }
        self.window_results.push(v);
    }

    fn run_for(&mut self, secs: f64, mut fault: impl FnMut(&mut ChaCha8Rng) -> Fault) {
        let end = Instant::now() + Duration::from_secs_f64(secs);
        while Instant::now() < end {
            let f = fault(&mut self.rng);
            self.step(f);
        }
    }

    fn clean(&mut self, secs: f64) {
        self.run_for(secs, |_| Fault::None);
    }

    fn command(&mut self, text: &str, opens: bool) {
        self.inj().cmd.publish(text.to_string()).unwrap();
        if opens {
            self.pending = true;
        }
        self.count("adapt_request", 1);
    }

    fn wait_window(&mut self, what: &str) -> serde_json::Value {
        let n = self.window_results.len();
        let deadline = Instant::now() + WAIT;
        while self.window_results.len() == n {
            if Instant::now() > deadline {
                self.fail(format!("no result of the {what} window within {WAIT:?}"));
            }
            self.step(Fault::None);
        }
        self.window_results[n].clone()
    }

    /// A window with good F/T: must be accepted. Inside it: a burst of requests
    /// (refused, counted), a NaN/inf F/T burst and a forward clock jump.
    fn good_window(&mut self) {
        self.damage = (self.damage + 1) % DAMAGES.len();
        self.ft = Ft::Good;
        self.clean(0.3);
        self.command("hsa0", true);
        self.clean(0.2);
        for _ in 0..BURST {
            self.command("hsa0", false);
            self.count("adapt_request_during_window", 1);
            for _ in 0..5 {
                self.step(Fault::None);
            }
        }
        self.ft = Ft::NonFinite;
        for _ in 0..10 {
            self.step(Fault::None);
        }
        self.ft = Ft::Good;
        self.region_ns += 3600 * 1_000_000_000;
        self.count("clock_jump_forward_in_window", 1);
        let r = self.wait_window("good");
        if r["ok"] != true {
            self.fail(format!("a good window was not accepted: {r}"));
        }
        self.count("window_good", 1);
    }

    /// Moves the pose clock to a fresh region: backwards below every stamp so
    /// far (negative seconds), or forwards above all. Regions are 2e5 s apart and
    /// a region is used for far less than that, so stamps stay unique.
    fn clock_jump(&mut self, backwards: bool) {
        self.jumps += 1;
        let base = self.jumps * 200_000 * 1_000_000_000;
        self.region_ns = if backwards { -base } else { base };
        self.count(
            if backwards {
                "clock_jump_backwards"
            } else {
                "clock_jump_forward"
            },
            1,
        );
    }

    fn faulty_window(&mut self, what: &'static str, expect: &str) {
        let r = self.wait_window(what);
        let text = r.to_string();
        if r["ok"] != false || !text.contains(expect) {
            self.fail(format!(
                "{what} window: expected a failure mentioning '{expect}', got {r}"
            ));
        }
        self.count(what, 1);
    }

    fn dropout_window(&mut self) {
        self.ft = Ft::Good;
        self.command("hsa0", true);
        self.clean(0.3);
        self.ft = Ft::Off;
        self.count("ft_dropout", 1);
        self.faulty_window("window_ft_dropout", "silent");
        // Reconnect: a new F/T writer (new GUID).
        std::thread::sleep(Duration::from_millis(100));
        let inj = self.inj.as_mut().unwrap();
        inj.ft = inj
            .node
            .create_publisher(&inj.t_ft, Some(sensor_qos(INJECTOR_DEPTH)))
            .unwrap();
        self.count("ft_reconnect", 1);
        let deadline = Instant::now() + WAIT;
        while self.inj().ft.get_subscription_count(&self.inj().node) == 0 {
            if Instant::now() > deadline {
                self.fail("the reconnected F/T writer never matched the node".into());
            }
            self.step(Fault::None);
        }
        self.ft = Ft::Good;
        self.clean(0.3);
    }

    fn nonfinite_window(&mut self) {
        self.ft = Ft::NonFinite;
        self.command("hsa0", true);
        self.faulty_window("window_ft_only_nonfinite", "silent");
        self.ft = Ft::Good;
    }

    fn shifted_window(&mut self) {
        self.ft = Ft::Shifted;
        self.command("hsa0", true);
        self.faulty_window("window_ft_clock_offset", "no pose had a reference");
        self.ft = Ft::Good;
    }

    fn frozen_window(&mut self) {
        self.ft = Ft::Good;
        self.frozen = Some(self.pool[self.n as usize % self.pool.len()]);
        self.command("hsa0", true);
        let r = self.wait_window("frozen pose");
        self.frozen = None;
        if r["ok"] != false {
            self.fail(format!("frozen-pose window not refused: {r}"));
        }
        self.count("window_frozen_pose", 1);
    }

    fn pose_faults(&mut self, secs: f64) {
        let third = secs / 3.0;
        let pick = |r: &mut ChaCha8Rng| {
            if r.random_bool(0.6) {
                return Fault::None;
            }
            match r.random_range(0..9) {
                0 => Fault::Nan,
                1 => Fault::Inf,
                2 => Fault::ZeroQuat,
                3 => Fault::TinyQuat,
                4 => Fault::Scaled([1e-5, 0.5, 3.0, 1e3, 1e200][r.random_range(0..5)]),
                5 | 6 => Fault::Duplicate,
                7 => Fault::OutOfOrder,
                _ => Fault::Absurd,
            }
        };
        self.run_for(third, pick);
        self.clock_jump(true);
        self.run_for(third, pick);
        self.clock_jump(false);
        self.run_for(third, pick);
    }

    /// Malformed CDR on /tf, the F/T topic and the command topic, verified here to
    /// fail decoding, between valid poses.
    fn malformed(&mut self, secs: f64) {
        let end = Instant::now() + Duration::from_secs_f64(secs);
        while Instant::now() < end {
            self.step(Fault::None);
            if !self.rng.random_bool(0.3) {
                continue;
            }
            let which = self.rng.random_range(0..3);
            let bytes = loop {
                let b = self.malformed_bytes(which);
                let ok = match which {
                    0 => decodes::<TfMessage>(&b),
                    1 => decodes::<WrenchStamped>(&b),
                    _ => decodes::<String>(&b),
                };
                if !ok {
                    break b;
                }
            };
            let inj = self.inj();
            match which {
                0 => inj.raw_tf.publish(Raw(bytes)).unwrap(),
                1 => inj.raw_ft.publish(Raw(bytes)).unwrap(),
                _ => inj.raw_cmd.publish(Raw(bytes)).unwrap(),
            }
            self.count(
                ["malformed_tf", "malformed_ft", "malformed_command"][which],
                1,
            );
        }
    }

    fn malformed_bytes(&mut self, which: usize) -> Vec<u8> {
        let r = &mut self.rng;
        let valid = match which {
            0 => cdr(&peer::tf_base_top(
                Time::from_nanos(5),
                Vector3::from_array([0.0, 0.0, 0.1]),
                Quaternion::default(),
            )),
            1 => cdr(&ft_msg(Time::from_nanos(5), [1.0; 6])),
            _ => cdr(&"hsa0".to_string()),
        };
        let mut b = Vec::new();
        match r.random_range(0..5) {
            // Truncated.
            0 => b.extend_from_slice(&valid[..r.random_range(0..valid.len())]),
            // Random bytes.
            1 => b.extend((0..r.random_range(1..200)).map(|_| r.random::<u8>())),
            // A sequence or string length far beyond the payload.
            2 => {
                if which == 0 {
                    b.extend_from_slice(&u32::MAX.to_le_bytes());
                } else if which == 1 {
                    b.extend_from_slice(&valid[..8]);
                    b.extend_from_slice(&0x7fff_ffffu32.to_le_bytes());
                } else {
                    b.extend_from_slice(&0xffff_fff0u32.to_le_bytes());
                }
                b.extend((0..16).map(|_| r.random::<u8>()));
            }
            // Invalid UTF-8 in a string.
            3 => {
                if which == 0 {
                    b.extend_from_slice(&1u32.to_le_bytes());
                }
                if which < 2 {
                    b.extend_from_slice(&[0; 8]);
                }
                b.extend_from_slice(&4u32.to_le_bytes());
                b.extend_from_slice(&[0xc3, 0x28, 0xff, 0]);
                b.extend_from_slice(&valid[valid.len().min(16)..]);
            }
            // Empty.
            _ => {}
        }
        b
    }

    /// Drops the whole publishing participant and creates a new one (new GUIDs),
    /// then probes until the node answers again.
    fn restart_publisher(&mut self) {
        // Let the last samples leave before the participant goes.
        self.idle(0.3);
        self.inj.take().unwrap().close();
        self.generation += 1;
        self.inj = Some(Injector::new(self.generation));
        self.count("publisher_restart", 1);
        self.probe();
    }

    fn idle(&mut self, secs: f64) {
        let end = Instant::now() + Duration::from_secs_f64(secs);
        while Instant::now() < end {
            std::thread::sleep(Duration::from_millis(5));
            self.drain();
        }
    }

    /// Poses until the node answered one and every publisher matched; those
    /// poses are checked if answered but not expected (DDS drops what a writer
    /// sends before it matched).
    fn probe(&mut self) {
        self.probing = true;
        let deadline = Instant::now() + WAIT;
        loop {
            if Instant::now() > deadline {
                let inj = self.inj();
                let n = &inj.node;
                let counts = [
                    inj.tf.get_subscription_count(n),
                    inj.ft.get_subscription_count(n),
                    inj.cmd.get_subscription_count(n),
                    inj.raw_tf.get_subscription_count(n),
                    inj.raw_ft.get_subscription_count(n),
                    inj.raw_cmd.get_subscription_count(n),
                ];
                self.fail(format!(
                    "the node did not answer a probe within {WAIT:?} ({} wrenches received, \
                     subscriptions matched per publisher (tf, ft, cmd, raw tf, raw ft, raw cmd): {counts:?})",
                    self.received.len()
                ));
            }
            self.step(Fault::None);
            let answered = self
                .received
                .iter()
                .rev()
                .take(50)
                .any(|(_, m)| self.sent.get(&key(m.header.stamp)).is_some_and(|s| s.probe));
            if answered && self.inj().matched() {
                break;
            }
        }
        // The reader side of each match may lag the writer side a little.
        self.clean(0.5);
        self.probing = false;
    }

    fn start_victim(&mut self) {
        self.victim_life += 1;
        let life = self.victim_life;
        let weights = self
            .victim_weights
            .exists()
            .then_some(self.victim_weights.as_path());
        let w = match weights {
            Some(p) => TrustedWeights::load(p).unwrap(),
            None => TrustedWeights::plain(uniform_weights(&self.model).unwrap()),
        };
        self.victim_life_weights.push(w);
        self.victim_cmd_at.push(None);
        let cmd = format!("/victim/adapt_{life}");
        let cfg = node_cfg(
            &format!("leap_victim_{life}"),
            "{ pose_stamped = { topic = \"/victim/pose\" } }",
            [
                &cmd,
                "/victim/adaptation_result",
                &format!("/victim/adapt_srv_{life}"),
                "/victim/wrench",
                "/victim/ft",
            ],
            VICTIM_WINDOW_S,
            weights,
            &self.victim_weights,
        );
        let log = self.dir.join("victim.log");
        self.victim = Some(spawn_node(&self.dir, "victim", &cfg, &log));
        let inj = self.inj.as_mut().unwrap();
        let t = topic(&inj.node, &cmd, tn::STRING, &peer::reliable_qos());
        inj.v_cmd = Some(
            inj.node
                .create_publisher(&t, Some(peer::reliable_qos()))
                .unwrap(),
        );
        self.victim_feed = true;
        let deadline = Instant::now() + WAIT;
        let seen = self.victim_received.len();
        loop {
            if Instant::now() > deadline {
                self.fail(format!(
                    "victim life {life} never answered; victim log:\n{}",
                    tail(&log)
                ));
            }
            self.step(Fault::None);
            let answered = self.victim_received[seen..].iter().any(|(_, m)| {
                self.victim_sent
                    .get(&key(m.header.stamp))
                    .is_some_and(|s| s.1 == life)
            });
            let inj = self.inj();
            let matched = inj
                .v_cmd
                .as_ref()
                .unwrap()
                .get_subscription_count(&inj.node)
                >= 1;
            if answered && matched {
                break;
            }
        }
        self.clean(0.2);
    }

    /// Start (or keep) the victim, request an adaptation, SIGKILL it at a seeded
    /// moment around its save, and judge the weights file it left.
    fn kill_once(&mut self) {
        if self.victim.is_none() {
            self.start_victim();
        }
        let old = std::fs::read(&self.victim_weights).ok();
        let results_before = self.victim_results.len();
        let inj = self.inj();
        inj.v_cmd
            .as_ref()
            .unwrap()
            .publish("hsa0".to_string())
            .unwrap();
        let t_cmd = Instant::now();
        self.victim_cmd_at[self.victim_life as usize - 1] = Some(t_cmd);
        self.count("victim_adapt_request", 1);
        let delay = self.kill_delay_cal + self.rng.random_range(-0.06..0.03);
        while t_cmd.elapsed().as_secs_f64() < delay {
            self.step(Fault::None);
        }
        let mut v = self.victim.take().unwrap();
        v.0.kill().unwrap();
        v.0.wait().unwrap();
        self.count("victim_sigkill", 1);
        // The observer may still hold a result sent just before the kill.
        self.idle(0.1);
        let result = self.victim_results[results_before..]
            .iter()
            .find(|(_, r)| r.get("actuators").is_some())
            .cloned();
        if let Some((t, r)) = &result {
            if r["ok"] == true {
                let d = (*t - t_cmd).as_secs_f64();
                self.kill_delay_cal = 0.8 * self.kill_delay_cal + 0.2 * d;
            }
        }
        let now = std::fs::read(&self.victim_weights).ok();
        let result_ok = result.as_ref().map(|(_, r)| r["ok"] == true);
        let outcome = if now == old {
            if result_ok == Some(true) {
                self.fail("victim reported new weights but the file is the old one".into());
            }
            KillOutcome::Old
        } else {
            let bytes = now.unwrap_or_else(|| self.fail("victim weights file vanished".into()));
            if result_ok == Some(false) {
                self.fail("victim refused the window but its weights file changed".into());
            }
            match TrustedWeights::from_json_slice(&bytes, &self.victim_weights) {
                Ok(w) => w.weights.check_model(&self.model).unwrap(),
                Err(e) => self.fail(format!("torn weights file after a kill: {e}")),
            }
            if result.is_some() {
                KillOutcome::NewAfterResult
            } else {
                KillOutcome::NewNoResult
            }
        };
        // A temporary file left behind means the kill fell inside the save.
        let tmp: Vec<PathBuf> = std::fs::read_dir(&self.dir)
            .unwrap()
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.file_name()
                    .and_then(|n| n.to_str())
                    .is_some_and(|n| n.starts_with(".victim_weights.json.tmp-"))
            })
            .collect();
        for p in &tmp {
            std::fs::remove_file(p).unwrap();
        }
        self.kills.push((outcome, !tmp.is_empty()));
        self.start_victim();
    }

    fn kill_phase(&mut self, kills: usize) {
        for _ in 0..kills {
            self.kill_once();
        }
        self.victim_feed = false;
        if let Some(mut v) = self.victim.take() {
            v.0.kill().unwrap();
            v.0.wait().unwrap();
        }
    }
}

fn soak_entry(test: &str, default_s: f64, ignored: bool) {
    let extra: &[&str] = if ignored { &["--ignored"] } else { &[] };
    if !common::inside_private_netns(test, extra) {
        return;
    }
    let secs = match std::env::var("LEAP_SOAK_SECONDS") {
        Ok(v) => v
            .parse::<f64>()
            .ok()
            .filter(|s| s.is_finite() && *s > 0.0)
            .unwrap_or_else(|| panic!("LEAP_SOAK_SECONDS='{v}': not a positive number of seconds")),
        Err(_) => default_s,
    };
    let seed = match std::env::var("LEAP_SOAK_SEED") {
        Ok(v) => v
            .parse::<u64>()
            .unwrap_or_else(|_| panic!("LEAP_SOAK_SEED='{v}': not an unsigned integer")),
        Err(_) => 12,
    };
    soak(secs, seed);
}

#[test]
fn soak_ci() {
    soak_entry("soak_ci", 60.0, false);
}

#[test]
#[ignore = "10-minute soak: nice -n 5 cargo test --workspace --test soak -- --ignored --nocapture"]
fn soak_long() {
    soak_entry("soak_long", 600.0, true);
}

/// The kernel's UDP counters of this network namespace (`/proc/net/snmp`): datagrams
/// dropped on a full receive or send buffer show up there, nowhere else.
fn udp_counters() -> BTreeMap<String, u64> {
    let text = std::fs::read_to_string("/proc/net/snmp").unwrap_or_default();
    let mut rows = text.lines().filter(|l| l.starts_with("Udp:"));
    match (rows.next(), rows.next()) {
        (Some(h), Some(v)) => h
            .split_whitespace()
            .skip(1)
            .zip(v.split_whitespace().skip(1))
            .filter_map(|(k, v)| Some((k.to_string(), v.parse().ok()?)))
            .collect(),
        _ => BTreeMap::new(),
    }
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

fn soak(secs: f64, seed: u64) {
    let t0 = Instant::now();
    let dir = tempfile::tempdir().unwrap();
    let (model, problem) = common::tiny_model();
    model.save(&dir.path().join("model")).unwrap();
    let main_weights = dir.path().join("main_weights.json");
    let main_log = dir.path().join("main.log");
    let cfg = node_cfg(
        "leap_soak",
        "{ tf = { parent = \"hsa_base\", child = \"hsa_top\" } }",
        [
            "/leap/adapt_command",
            "/leap/adaptation_result",
            "/leap/adapt",
            "/leap/wrench",
            "/ft_sensor/wrench",
        ],
        WINDOW_S,
        None,
        &main_weights,
    );
    let main = spawn_node(dir.path(), "main", &cfg, &main_log);
    let stop = Arc::new(AtomicBool::new(false));
    let (tx, rx) = mpsc::channel();
    let obs = observer(stop.clone(), tx);
    match rx.recv_timeout(WAIT + Duration::from_secs(1)) {
        Ok(Seen::Ready) => {}
        _ => panic!(
            "the observer never matched the node's writers; node log:\n{}",
            tail(&main_log)
        ),
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let pool = SyntheticProblem::poses(5000, &mut rng);
    let uniform = TrustedWeights::plain(uniform_weights(&model).unwrap());
    let mut s = Soak {
        dir: dir.path().to_path_buf(),
        victim_weights: dir.path().join("victim_weights.json"),
        model,
        problem,
        rng,
        pool,
        inj: Some(Injector::new(0)),
        generation: 0,
        rx,
        main,
        main_log,
        main_weights,
        t0,
        next_tick: Instant::now(),
        tick_at: Instant::now(),
        last_rss: Instant::now(),
        n: 0,
        region_ns: 1_000 * 1_000_000_000,
        jumps: 0,
        ft: Ft::Good,
        damage: 0,
        frozen: None,
        probing: false,
        phase: "start",
        sent: HashMap::new(),
        invalid: HashSet::new(),
        received: Vec::new(),
        weights: vec![uniform],
        weights_bytes: None,
        pending: false,
        window_results: Vec::new(),
        refusals: 0,
        counts: BTreeMap::new(),
        nonfinite_predictions: 0,
        rss_kb: Vec::new(),
        hwm_kb: 0,
        victim: None,
        victim_life: 0,
        victim_feed: false,
        victim_n: 0,
        victim_sent: HashMap::new(),
        victim_life_weights: Vec::new(),
        victim_cmd_at: Vec::new(),
        victim_received: Vec::new(),
        victim_results: Vec::new(),
        kills: Vec::new(),
        kill_delay_cal: VICTIM_WINDOW_S + 0.05,
    };
    s.probe();
    eprintln!(
        "soak: node answering after {:.1} s",
        t0.elapsed().as_secs_f64()
    );

    let start = Instant::now();
    let mut cycles = 0;
    type Phase = fn(&mut Soak);
    let phases: [(&'static str, Phase); 9] = [
        ("clean", |s| s.clean(1.0)),
        ("good window", |s| s.good_window()),
        ("dropout window + reconnect", |s| s.dropout_window()),
        ("non-finite window", |s| s.nonfinite_window()),
        ("clock-offset window", |s| s.shifted_window()),
        ("frozen-pose window", |s| s.frozen_window()),
        ("pose faults", |s| s.pose_faults(3.0)),
        ("malformed CDR", |s| s.malformed(2.0)),
        ("publisher restart", |s| s.restart_publisher()),
    ];
    // The node's RSS change over each kind of phase, summed over the cycles: where
    // memory grows, if it does.
    let mut rss_by_phase: BTreeMap<&str, i64> = BTreeMap::new();
    let node_pid = s.main.0.id();
    let rss_now = || rss(node_pid).map_or(0, |r| r.0 as i64);
    'soak: loop {
        for (name, phase) in &phases {
            let t = Instant::now();
            s.phase = *name;
            let r0 = rss_now();
            phase(&mut s);
            *rss_by_phase.entry(name).or_default() += rss_now() - r0;
            eprintln!(
                "cycle {cycles} {name}: {:.2} s (soak {:.1} s)",
                t.elapsed().as_secs_f64(),
                start.elapsed().as_secs_f64()
            );
            if cycles > 0 && start.elapsed().as_secs_f64() >= secs {
                break 'soak;
            }
        }
        let t = Instant::now();
        s.phase = "kills";
        let r0 = rss_now();
        s.kill_phase(3);
        *rss_by_phase.entry("kills").or_default() += rss_now() - r0;
        eprintln!("cycle {cycles} kills: {:.2} s", t.elapsed().as_secs_f64());
        cycles += 1;
        if start.elapsed().as_secs_f64() >= secs {
            break;
        }
    }
    // A window may be open only if its result is awaited; none is at this point.
    assert!(!s.pending);
    s.phase = "end";
    s.clean(0.5);
    s.idle(1.0);
    let udp = udp_counters();

    // Stop the node: it must exit cleanly and report its counters.
    let pid = s.main.0.id().to_string();
    assert!(Command::new("kill")
        .args(["-TERM", &pid])
        .status()
        .unwrap()
        .success());
    let deadline = Instant::now() + Duration::from_secs(10);
    let status = loop {
        if let Some(st) = s.main.0.try_wait().unwrap() {
            break st;
        }
        assert!(
            Instant::now() < deadline,
            "node did not stop within 10 s of SIGTERM"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    stop.store(true, Ordering::Relaxed);
    obs.join().unwrap();
    let log = std::fs::read_to_string(&s.main_log).unwrap();
    assert!(
        status.success(),
        "node exit {status}; log tail:\n{}",
        tail(&s.main_log)
    );
    let summary: serde_json::Value = log
        .lines()
        .rev()
        .find_map(|l| l.strip_prefix("summary: "))
        .and_then(|l| serde_json::from_str(l).ok())
        .expect("the node printed its summary");

    // Every wrench: finite, for a pose sent, equal to the library's prediction.
    let mut predictors: HashMap<usize, AdaptedPredictor> = HashMap::new();
    let mut got: HashMap<Key, u32> = HashMap::new();
    let mut latency = Vec::new();
    for (t, m) in &s.received {
        let w = m.wrench.to_array();
        assert!(
            w.iter().all(|v| v.is_finite()),
            "non-finite wrench published: {m:?}"
        );
        let k = key(m.header.stamp);
        assert!(
            !s.invalid.contains(&k),
            "a wrench for an invalid pose at {k:?}"
        );
        let sp = s
            .sent
            .get(&k)
            .unwrap_or_else(|| panic!("a wrench for a stamp never sent: {k:?}"));
        let c = got.entry(k).or_default();
        *c += 1;
        assert!(*c <= sp.copies, "more wrenches than poses at {k:?}");
        if *c == 1 {
            latency.push((*t - sp.sent).as_secs_f64());
        }
        let mut candidates = vec![sp.epoch];
        if sp.pending {
            candidates.push(sp.epoch + 1);
        }
        let ok = candidates.iter().any(|&e| {
            let p = predictors.entry(e).or_insert_with(|| {
                AdaptedPredictor::with_trusted(&s.model, &s.weights[e]).unwrap()
            });
            close(&w, &p.predict(&sp.pose, None).unwrap())
        });
        assert!(
            ok,
            "stamp {k:?}: node {w:?} matches no weights of epochs {candidates:?}"
        );
    }
    // Every valid pose (not a probe) answered once per copy, unless the library
    // itself predicts a non-finite wrench for it (then the node must stay silent).
    let mut expected = 0u64;
    let mut missing = Vec::new();
    for (k, sp) in &s.sent {
        let p = predictors.entry(sp.epoch).or_insert_with(|| {
            AdaptedPredictor::with_trusted(&s.model, &s.weights[sp.epoch]).unwrap()
        });
        let finite = p
            .predict(&sp.pose, None)
            .unwrap()
            .iter()
            .all(|v| v.is_finite());
        let n = got.get(k).copied().unwrap_or(0);
        if !finite {
            s.nonfinite_predictions += 1;
            assert_eq!(n, 0, "a wrench for a pose whose prediction is not finite");
            continue;
        }
        if sp.probe {
            continue;
        }
        expected += sp.copies as u64;
        if n != sp.copies {
            missing.push((*k, sp.copies, n, sp.phase));
        }
    }
    let answered: u64 = got.values().map(|&n| n as u64).sum();
    latency.sort_by(f64::total_cmp);
    let (p50, p99, pmax) = (
        percentile(&latency, 0.5),
        percentile(&latency, 0.99),
        percentile(&latency, 1.0),
    );

    // The victim: every wrench finite; the first answers of each life use the
    // weights file that life started from.
    let mut vpred: HashMap<u32, AdaptedPredictor> = HashMap::new();
    let mut victim_checked = 0;
    for (_, m) in &s.victim_received {
        let w = m.wrench.to_array();
        assert!(
            w.iter().all(|v| v.is_finite()),
            "victim published non-finite {m:?}"
        );
        let Some((pose, life, sent)) = s.victim_sent.get(&key(m.header.stamp)) else {
            panic!("victim wrench for a stamp never sent");
        };
        let i = *life as usize - 1;
        if s.victim_cmd_at[i].is_some_and(|t| *sent >= t) {
            continue;
        }
        let p = vpred.entry(*life).or_insert_with(|| {
            AdaptedPredictor::with_trusted(&s.model, &s.victim_life_weights[i]).unwrap()
        });
        let expect = p.predict(pose, None).unwrap();
        assert!(
            close(&w, &expect),
            "victim life {life} did not start from its weights file: {w:?} vs {expect:?}"
        );
        victim_checked += 1;
    }
    let kills_n = s.kills.len();
    let count_of = |o: KillOutcome| s.kills.iter().filter(|k| k.0 == o).count();
    let mid_save = s.kills.iter().filter(|k| k.1).count();

    // Memory: the last third's peak against the first third's.
    let third = s.rss_kb.last().map(|r| r.0 / 3.0).unwrap_or(0.0);
    let peak = |lo: f64, hi: f64| {
        s.rss_kb
            .iter()
            .filter(|r| r.0 >= lo && r.0 < hi)
            .map(|r| r.1)
            .max()
            .unwrap_or(0)
    };
    let (first, last) = (peak(0.0, third), peak(2.0 * third, f64::INFINITY));

    let report = serde_json::json!({
        "duration_s": start.elapsed().as_secs_f64(),
        "seed": seed,
        "cycles": cycles,
        "sent": s.counts,
        "wrenches_received": answered,
        "wrenches_expected": expected,
        "missing": missing.len(),
        "missing_examples": missing.iter().take(10).map(|(k, c, n, ph)| format!("{}.{:09} s: {n} of {c} ({ph})", k.0, k.1)).collect::<Vec<_>>(),
        "latency_ms": {"p50": p50 * 1e3, "p99": p99 * 1e3, "max": pmax * 1e3, "bound": LATENCY_BOUND_S * 1e3},
        "refusals_received": s.refusals,
        "windows": s.window_results.len(),
        "nonfinite_predictions": s.nonfinite_predictions,
        "rss_kb": {"first_third_peak": first, "last_third_peak": last, "hwm": s.hwm_kb,
                   "growth_by_phase": rss_by_phase,
                   "trace": (0..=10).filter_map(|i| s.rss_kb.get((s.rss_kb.len().saturating_sub(1)) * i / 10))
                       .map(|(t, r)| format!("{t:.0} s: {r} kB")).collect::<Vec<_>>()},
        "kills": {"total": kills_n, "old": count_of(KillOutcome::Old),
                  "new_before_result": count_of(KillOutcome::NewNoResult),
                  "new_after_result": count_of(KillOutcome::NewAfterResult),
                  "left_temp_file": mid_save},
        "victim_wrenches_on_start_weights": victim_checked,
        "node_summary": summary,
        "udp_kernel": udp,
    });
    eprintln!(
        "SOAK REPORT {}",
        serde_json::to_string_pretty(&report).unwrap()
    );

    assert!(
        pmax <= LATENCY_BOUND_S,
        "latency max {:.1} ms over the bound {:.0} ms (p50 {:.2} ms, p99 {:.2} ms)",
        pmax * 1e3,
        LATENCY_BOUND_S * 1e3,
        p50 * 1e3,
        p99 * 1e3
    );
    let bursts = s
        .counts
        .get("adapt_request_during_window")
        .copied()
        .unwrap_or(0);
    assert_eq!(
        s.refusals, bursts,
        "every request inside a window is refused, once"
    );
    // The node's counters against the ledger.
    let c = |k: &str| s.counts.get(k).copied().unwrap_or(0);
    let malformed = c("malformed_tf") + c("malformed_ft") + c("malformed_command");
    assert_eq!(
        summary["read_errors"], malformed,
        "read errors vs malformed messages sent (kernel UDP counters {udp:?})"
    );
    let invalid = c("nan_pose") + c("inf_pose") + c("zero_quaternion") + c("tiny_quaternion");
    assert_eq!(
        summary["dropped_nonfinite"],
        invalid + c("ft_nonfinite") + s.nonfinite_predictions,
        "dropped messages vs invalid ones sent (kernel UDP counters {udp:?})"
    );
    assert_eq!(
        summary["wrenches_out"], answered,
        "wrenches published vs received"
    );
    assert_eq!(
        summary["poses_in"],
        answered + s.nonfinite_predictions,
        "poses read vs answered"
    );
    assert_eq!(summary["adaptations_ok"], c("window_good"));
    let faulty = c("window_ft_dropout")
        + c("window_ft_only_nonfinite")
        + c("window_ft_clock_offset")
        + c("window_frozen_pose");
    assert_eq!(summary["adaptations_failed"], faulty);
    // Kills: each left the old file or a whole new one (checked at the kill); the
    // restarted victim predicted with it.
    assert!(kills_n >= 3, "only {kills_n} kills");
    assert!(
        victim_checked > 0,
        "no victim wrench matched its start weights"
    );
    assert!(
        last as f64 <= first as f64 * 1.25 + 4096.0,
        "RSS grew: first third peak {first} kB, last third peak {last} kB"
    );
    // Every valid pose answered, as often as sent. The node's counters above say
    // it answered every pose it read; a pose it never read was lost in transport,
    // which on loopback with the injector's deep writer histories does not happen
    // unless the kernel drops a datagram: its UDP counters for the namespace are
    // in the report and in this message.
    assert!(
        missing.is_empty(),
        "{} of {expected} valid poses not answered as often as sent, e.g. {:?}; \
         kernel UDP counters {udp:?}",
        missing.len(),
        &missing[..missing.len().min(10)]
    );
}
