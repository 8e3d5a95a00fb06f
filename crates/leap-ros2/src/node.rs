//! The live node: subscriptions, the prediction path, adaptation windows and shutdown.
//!
//! One thread runs an event loop over every input stream (select over futures
//! streams), predicts each pose with the actuator's [`AdaptedPredictor`] (no
//! allocation per sample) and publishes at once, so the output rate is the
//! input rate. An adaptation collects its window in that loop (bounded
//! buffers) and solves in a worker thread; the worker builds a complete new
//! predictor and hands it back through a channel, and the loop swaps it in
//! between two messages: no message waits for a solve and none is skipped.

use crate::config::{ActuatorConfig, NodeConfig, PoseSource, ServiceMappingConfig};
use crate::error::NodeError;
use crate::frames::{pose_from_parts, wrench_in_frame};
use crate::msgs::{
    self, type_names, Header, JointState, PoseStamped, TfMessage, Time, TriggerRequest,
    TriggerResponse, WrenchStamped,
};
use crate::names;
use crate::online::OnlineTracker;
use crate::tf::{strip_frame, TfTree};
use crate::window::WindowBuffer;
use futures::channel::mpsc;
use futures::stream::{self, Stream, StreamExt};
use leap_method::adapt::WEIGHTS_FORMAT_VERSION;
use leap_method::{
    adapt_guarded, AdaptedPredictor, EnsembleWeights, GuardConfig, LeapModel, Pose, TrustedWeights,
    Wrench,
};
use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::dds::{Context, ContextOptions, Publisher, Server, ServiceMapping};
use ros2_client::qos::{Durability, History, QosProfile, WhenFull};
use ros2_client::{NodeName, NodeOptions, RmwRequestId};
use serde_json::json;
use std::collections::VecDeque;
use std::net::{IpAddr, Ipv4Addr};
use std::path::{Path, PathBuf};
use std::pin::Pin;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tracing::{info, warn};

/// How often the loop checks the shutdown flag and the adaptation timers.
pub(crate) const TICK: Duration = Duration::from_millis(20);

/// Counts of one run, returned at shutdown (and logged).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct NodeSummary {
    pub poses_in: u64,
    pub wrenches_out: u64,
    pub totals_out: u64,
    /// Wrist mode: per-HSA shares of the total published (`wrist.actuator_topic_prefix`).
    pub actuator_shares_out: u64,
    /// Pose, reference or servo messages with a NaN/inf value, dropped.
    pub dropped_nonfinite: u64,
    /// Poses dropped because the model needs a servo angle and none was received yet.
    pub dropped_no_servo: u64,
    pub read_errors: u64,
    pub adaptations_ok: u64,
    pub adaptations_failed: u64,
    /// Standard-deviation messages published (weights with a posterior only).
    pub stds_out: u64,
}

/// Runs the node until SIGINT or SIGTERM. `weights`, when given, replaces the
/// initial weights of every actuator (the single-HSA case of `leap ros2 --weights`).
pub fn run_node(
    config: NodeConfig,
    model_dir: &Path,
    weights: Option<&Path>,
) -> Result<NodeSummary, NodeError> {
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, stop.clone()).map_err(NodeError::Signal)?;
    }
    run_node_until(config, model_dir, weights, stop)
}

/// Loads the model and runs [`run_model_node`].
pub fn run_node_until(
    config: NodeConfig,
    model_dir: &Path,
    weights: Option<&Path>,
    stop: Arc<AtomicBool>,
) -> Result<NodeSummary, NodeError> {
    let model = LeapModel::load(model_dir)?;
    run_model_node(config, Arc::new(model), weights, stop)
}

/// Uniform weights `1/K`: the ensemble mean, the prediction before any adaptation.
pub fn uniform_weights(model: &LeapModel) -> Result<EnsembleWeights, NodeError> {
    let ens = model.ensemble().ok_or(leap_method::LeapError::NoEnsemble)?;
    Ok(EnsembleWeights {
        format_version: WEIGHTS_FORMAT_VERSION,
        scheme_name: model.scheme().name.clone(),
        scheme_dim: model.scheme().dim,
        model_fingerprint: model.fingerprint(),
        members: ens.k,
        weights: vec![[1.0 / ens.k as f64; 6]; ens.k],
    })
}

fn initial_weights(
    model: &LeapModel,
    act: &ActuatorConfig,
    cli: Option<&Path>,
) -> Result<TrustedWeights, NodeError> {
    match cli.or(act.weights.as_deref()) {
        Some(p) => {
            // Plain weights files read too (no verdict, no posterior: then no std).
            let w = TrustedWeights::load(p)?;
            w.weights
                .check_model(model)
                .map_err(|e| NodeError::Config {
                    path: p.to_path_buf(),
                    msg: format!(
                        "weights for actuator '{}' do not fit the model: {e}",
                        act.name
                    ),
                })?;
            Ok(w)
        }
        None => {
            warn!(actuator = %act.name, "no initial weights given: using the uniform ensemble mean until adapted");
            Ok(TrustedWeights::plain(uniform_weights(model)?))
        }
    }
}

/// Servo samples kept per actuator to pick the one in force at a pose's stamp.
const SERVO_HISTORY: usize = 64;

/// A running ROS 2 node: the participant, the node (its spinner on its own
/// thread) and the QoS of the inputs and of the outputs. Shared by the
/// single-HSA and the wrist mode.
pub(crate) struct StartedNode {
    pub context: Context,
    pub node: ros2_client::Node,
    /// rclcpp's sensor-data profile at `qos_depth` (inputs).
    pub sensor: QosProfile,
    /// `output_qos` at `qos_depth` (wrench outputs).
    pub output_qos: QosProfile,
}

pub(crate) fn start_node(config: &NodeConfig) -> Result<StartedNode, NodeError> {
    let context = make_context(config.domain_id, config.localhost_only)?;
    let node_name = NodeName::new(&config.namespace, &config.node_name).map_err(|e| {
        NodeError::ros(
            format!("node name '{}' in '{}'", config.node_name, config.namespace),
            format!("{e:?}"),
        )
    })?;
    let mut node = context
        .new_node(node_name, NodeOptions::new().enable_rosout(true))
        .map_err(|e| NodeError::ros("ROS 2 node", format!("{e:?}")))?;
    let spinner = node
        .spinner()
        .map_err(|e| NodeError::ros("node spinner", format!("{e:?}")))?;
    std::thread::Builder::new()
        .name("leap-ros2-spinner".into())
        .spawn(move || {
            if let Err(e) = futures::executor::block_on(spinner.spin()) {
                warn!("ROS 2 spinner stopped: {e:?}");
            }
        })
        .map_err(|e| NodeError::ros("spinner thread", e))?;
    let depth = config.qos_depth;
    let sensor = sensor_qos(depth);
    let output_qos = match config.output_qos {
        crate::config::OutputQos::Reliable => reliable_qos(depth),
        crate::config::OutputQos::SensorData => sensor.clone(),
    };
    Ok(StartedNode {
        context,
        node,
        sensor,
        output_qos,
    })
}

/// The fully qualified ROS name of a topic or service of the configuration.
pub(crate) fn resolve_name(config: &NodeConfig, name: &str) -> Result<String, NodeError> {
    config
        .resolve(name)
        .map_err(|e| NodeError::ros(format!("name '{name}'"), e))
}

/// A topic under the DDS name of its fully qualified ROS name (names.rs), not
/// through ros2-client's Name, which doubles the slash of a relative name in the
/// root namespace.
pub(crate) fn create_topic(
    context: &Context,
    config: &NodeConfig,
    name: &str,
    ros_type: &str,
    qos: &QosProfile,
) -> Result<ros2_client::dds::rustdds::Topic, NodeError> {
    let fq = resolve_name(config, name)?;
    let dds = names::topic_dds_name(&fq);
    let ty = names::message_type_name(ros_type)
        .map_err(|e| NodeError::ros(format!("topic '{fq}'"), e))?;
    info!(ros_name = %fq, dds_topic = %dds, dds_type = %ty.dds_msg_type(), "topic");
    context
        .create_topic(dds, ty, qos)
        .map_err(|e| NodeError::ros(format!("topic '{fq}'"), format!("{e:?}")))
}

/// Seconds to whole nanoseconds, so a zero offset leaves a stamp bit for bit.
pub(crate) fn offset_ns(s: f64) -> i64 {
    (s * 1e9).round() as i64
}

/// Best effort, volatile, keep last `depth`: rclcpp's sensor-data profile.
pub fn sensor_qos(depth: usize) -> QosProfile {
    QosProfile::subscription_default().history(History::KeepLast { depth })
}

pub(crate) fn reliable_qos(depth: usize) -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .history(History::KeepLast { depth })
}

/// A DDS context, restricted to loopback when `localhost_only`.
pub fn make_context(domain_id: u16, localhost_only: bool) -> Result<Context, NodeError> {
    if localhost_only {
        let dp = DomainParticipantBuilder::new(domain_id)
            .with_only_networks([IpAddr::V4(Ipv4Addr::LOCALHOST)])
            .same_host_loopback(true)
            .build()
            .map_err(|e| NodeError::ros("DDS participant (localhost only)", format!("{e:?}")))?;
        Context::from_domain_participant(dp)
            .map_err(|e| NodeError::ros("ROS 2 context", format!("{e:?}")))
    } else {
        Context::with_options(ContextOptions::new().domain_id(domain_id))
            .map_err(|e| NodeError::ros("ROS 2 context", format!("{e:?}")))
    }
}

enum Ev {
    /// A tf message; `true` when it came on /tf_static.
    Tf(TfMessage, bool),
    PoseSt(usize, PoseStamped),
    Joint(usize, JointState),
    Reference(usize, WrenchStamped),
    Command(String),
    Service(RmwRequestId),
    Done(Vec<Outcome>),
    Tick,
    ReadError(String),
}

/// Result of one actuator's solve in the worker.
struct Outcome {
    actuator: usize,
    /// The weights now in use and their predictor (None: the solve failed or the
    /// window was refused, and the weights in use stay).
    predictor: Option<(TrustedWeights, AdaptedPredictor)>,
    report: serde_json::Value,
}

struct Actuator {
    cfg: ActuatorConfig,
    /// The weights in use: the guarded adaptation judges new weights against them.
    weights: TrustedWeights,
    predictor: AdaptedPredictor,
    servo_stream: Option<usize>,
    /// Recent servo samples (stamp on the common clock in ns, angle in rad), oldest first.
    servo: VecDeque<(i64, f64)>,
    last: Option<Wrench>,
    /// A failed tf lookup was logged (once per actuator).
    tf_warned: bool,
    /// Online mode: continuous tracking against the reference topic.
    online: Option<OnlineTracker>,
}

impl Actuator {
    /// The servo angle in force at `t_ns`: the newest sample not after it, else
    /// the newest one (a servo stream stamped ahead of the poses).
    fn servo_at(&self, t_ns: i64) -> Option<f64> {
        self.servo
            .iter()
            .rev()
            .find(|(ts, _)| *ts <= t_ns)
            .or(self.servo.back())
            .map(|(_, v)| *v)
    }
}

struct Collecting {
    started: Instant,
    targets: Vec<usize>,
    buffers: Vec<WindowBuffer>,
    last_reference: Vec<Instant>,
    requests: Vec<RmwRequestId>,
}

enum AdaptState {
    Idle,
    Collecting(Collecting),
    Solving {
        started: Instant,
        requests: Vec<RmwRequestId>,
    },
}

type BoxStream<'a> = Pin<Box<dyn Stream<Item = Ev> + Send + 'a>>;

/// Runs a node with an already loaded model until `stop` is set.
pub fn run_model_node(
    config: NodeConfig,
    model: Arc<LeapModel>,
    weights: Option<&Path>,
    stop: Arc<AtomicBool>,
) -> Result<NodeSummary, NodeError> {
    config.validate(Path::new("<node config>"))?;
    if let Some(w) = &config.wrist {
        return crate::wrist::run_wrist_node(&config, w, model, weights, stop);
    }
    let mut acts = Vec::new();
    let mut servo_topics: Vec<String> = Vec::new();
    for a in &config.actuators {
        let w = initial_weights(&model, a, weights)?;
        let servo_stream =
            a.servo
                .as_ref()
                .map(|s| match servo_topics.iter().position(|t| *t == s.topic) {
                    Some(i) => i,
                    None => {
                        servo_topics.push(s.topic.clone());
                        servo_topics.len() - 1
                    }
                });
        let online = crate::online::tracker_for(&config, a, &model, &w.weights)?;
        acts.push(Actuator {
            cfg: a.clone(),
            predictor: AdaptedPredictor::with_trusted(&model, &w)?,
            weights: w,
            servo_stream,
            servo: VecDeque::with_capacity(SERVO_HISTORY),
            last: None,
            tf_warned: false,
            online,
        });
    }
    if model.extra_dim() == 1 {
        if let Some(a) = acts.iter().find(|a| a.servo_stream.is_none()) {
            return Err(NodeError::Config {
                path: PathBuf::from("<node config>"),
                msg: format!("the model takes a servo angle but actuator '{}' has no servo = {{ topic, joint }}", a.cfg.name),
            });
        }
    }

    let StartedNode {
        context,
        mut node,
        sensor,
        output_qos,
    } = start_node(&config)?;
    macro_rules! topic {
        ($t:expr, $ty:expr, $qos:expr) => {
            create_topic(&context, &config, $t, $ty, $qos)?
        };
    }
    macro_rules! sub {
        ($ty:ty, $topic:expr, $qos:expr) => {
            node.create_subscription::<$ty>(&$topic, Some($qos))
                .map_err(|e| NodeError::ros("subscription", format!("{e:?}")))?
        };
    }
    macro_rules! publ {
        ($ty:ty, $topic:expr, $qos:expr) => {
            node.create_publisher::<$ty>(&$topic, Some($qos))
                .map_err(|e| NodeError::ros("publisher", format!("{e:?}")))?
        };
    }

    let uses_tf = acts
        .iter()
        .any(|a| matches!(a.cfg.pose, PoseSource::Tf { .. }));
    let tf_subs = if uses_tf {
        let t = topic!("/tf", type_names::TF_MESSAGE, &sensor);
        // /tf_static is latched: reliable + transient local, as tf2 publishes it.
        let static_qos = reliable_qos(100).durability(Durability::TransientLocal);
        let ts = topic!("/tf_static", type_names::TF_MESSAGE, &static_qos);
        Some((
            sub!(TfMessage, t, sensor.clone()),
            sub!(TfMessage, ts, static_qos),
        ))
    } else {
        None
    };
    let mut pose_subs = Vec::new();
    let mut ref_subs = Vec::new();
    let mut wrench_pubs: Vec<Publisher<WrenchStamped>> = Vec::new();
    let mut std_pubs: Vec<Publisher<WrenchStamped>> = Vec::new();
    for (i, a) in acts.iter().enumerate() {
        if let PoseSource::PoseStamped { topic } = &a.cfg.pose {
            let t = topic!(topic, type_names::POSE_STAMPED, &sensor);
            pose_subs.push((i, sub!(PoseStamped, t, sensor.clone())));
        }
        if let Some(r) = &a.cfg.reference_topic {
            let t = topic!(r, type_names::WRENCH_STAMPED, &sensor);
            ref_subs.push((i, sub!(WrenchStamped, t, sensor.clone())));
        }
        let t = topic!(&a.cfg.output_topic, type_names::WRENCH_STAMPED, &output_qos);
        wrench_pubs.push(publ!(WrenchStamped, t, output_qos.clone()));
        let t = topic!(
            &a.cfg.std_topic_name(),
            type_names::WRENCH_STAMPED,
            &output_qos
        );
        std_pubs.push(publ!(WrenchStamped, t, output_qos.clone()));
    }
    let mut servo_subs = Vec::new();
    for (j, s) in servo_topics.iter().enumerate() {
        let t = topic!(s, type_names::JOINT_STATE, &sensor);
        servo_subs.push((j, sub!(JointState, t, sensor.clone())));
    }
    let total_pub = match (&config.total, acts.len() > 1) {
        (Some(tc), true) => {
            let t = topic!(&tc.topic, type_names::WRENCH_STAMPED, &output_qos);
            Some((
                publ!(WrenchStamped, t, output_qos.clone()),
                tc.frame_id.clone(),
            ))
        }
        _ => None,
    };
    let ad = config.adaptation.clone();
    let cmd_qos = reliable_qos(10);
    let cmd_sub = match &ad.command_topic {
        Some(c) => {
            let t = topic!(c, type_names::STRING, &cmd_qos);
            Some(sub!(String, t, cmd_qos.clone()))
        }
        None => None,
    };
    let event_pub: Option<Publisher<String>> = match &config.online {
        Some(o) => {
            let t = topic!(&o.event_topic, type_names::STRING, &cmd_qos);
            Some(publ!(String, t, cmd_qos.clone()))
        }
        None => None,
    };
    let result_t = topic!(&ad.result_topic, type_names::STRING, &cmd_qos);
    let result_pub: Publisher<String> = publ!(String, result_t, cmd_qos.clone());
    let server: Option<Server<TriggerRequest, TriggerResponse>> = match &ad.service {
        Some(s) => {
            // rclcpp's services default QoS: reliable, volatile, keep last 10.
            let q = reliable_qos(10);
            let fq = resolve_name(&config, s)?;
            let n = names::absolute_client_name(&fq)
                .map_err(|e| NodeError::ros(format!("service '{fq}'"), e))?;
            let ty = names::service_type_name(type_names::TRIGGER)
                .map_err(|e| NodeError::ros(format!("service '{fq}'"), e))?;
            let (rq, rr) = names::service_dds_names(&fq);
            let mapping = match ad.service_mapping {
                ServiceMappingConfig::Cyclone => ServiceMapping::Cyclone,
                ServiceMappingConfig::Enhanced => ServiceMapping::Enhanced,
                ServiceMappingConfig::Basic => ServiceMapping::Basic,
            };
            info!(ros_name = %fq, request_topic = %rq, reply_topic = %rr, mapping = ?ad.service_mapping, "service");
            Some(
                node.create_server(mapping, &n, &ty, q.clone(), q)
                    .map_err(|e| NodeError::ros(format!("service '{fq}'"), format!("{e:?}")))?,
            )
        }
        None => None,
    };

    // Ticks (shutdown flag, window timers) and solved adaptations come through channels.
    let (mut tick_tx, tick_rx) = mpsc::channel::<()>(1);
    std::thread::Builder::new()
        .name("leap-ros2-tick".into())
        .spawn(move || loop {
            std::thread::sleep(TICK);
            match tick_tx.try_send(()) {
                Err(e) if e.is_disconnected() => break,
                _ => {}
            }
        })
        .map_err(|e| NodeError::ros("tick thread", e))?;
    let (done_tx, done_rx) = mpsc::unbounded::<Vec<Outcome>>();

    let mut streams: Vec<BoxStream> = Vec::new();
    let rd = |what: &'static str| {
        move |e: ros2_client::ReadError| Ev::ReadError(format!("{what}: {e:?}"))
    };
    if let Some((t, ts)) = &tf_subs {
        streams.push(Box::pin(t.async_stream().map(move |r| {
            r.map(|(m, _)| Ev::Tf(m, false)).unwrap_or_else(rd("/tf"))
        })));
        streams.push(Box::pin(ts.async_stream().map(move |r| {
            r.map(|(m, _)| Ev::Tf(m, true))
                .unwrap_or_else(rd("/tf_static"))
        })));
    }
    for (i, s) in &pose_subs {
        let i = *i;
        streams.push(Box::pin(s.async_stream().map(move |r| {
            r.map(|(m, _)| Ev::PoseSt(i, m)).unwrap_or_else(rd("pose"))
        })));
    }
    for (i, s) in &ref_subs {
        let i = *i;
        streams.push(Box::pin(s.async_stream().map(move |r| {
            r.map(|(m, _)| Ev::Reference(i, m))
                .unwrap_or_else(rd("reference wrench"))
        })));
    }
    for (j, s) in &servo_subs {
        let j = *j;
        streams.push(Box::pin(s.async_stream().map(move |r| {
            r.map(|(m, _)| Ev::Joint(j, m))
                .unwrap_or_else(rd("joint state"))
        })));
    }
    if let Some(c) = &cmd_sub {
        streams.push(Box::pin(c.async_stream().map(move |r| {
            r.map(|(m, _)| Ev::Command(m))
                .unwrap_or_else(rd("adapt command"))
        })));
    }
    if let Some(s) = &server {
        streams.push(Box::pin(s.receive_request_stream().map(|r| match r {
            Ok((id, _)) => Ev::Service(id),
            Err(e) => Ev::ReadError(format!("adapt service: {e:?}")),
        })));
    }
    streams.push(Box::pin(tick_rx.map(|_| Ev::Tick)));
    streams.push(Box::pin(done_rx.map(Ev::Done)));
    let mut events = stream::select_all(streams);

    info!(node = %config.node_name, actuators = acts.len(), localhost_only = config.localhost_only, domain = config.domain_id, "LEAP node running");
    let mut s = NodeSummary::default();
    let mut tf = TfTree::new();
    let mut state = AdaptState::Idle;
    let multi = total_pub.is_some();

    let publish = |acts: &mut [Actuator],
                   i: usize,
                   stamp: Time,
                   pose: Pose,
                   s: &mut NodeSummary,
                   state: &mut AdaptState| {
        s.poses_in += 1;
        let a = &mut acts[i];
        let extra = match (model.extra_dim(), a.servo_at(stamp.as_nanos())) {
            (0, _) => None,
            (_, Some(v)) => Some(v),
            (_, None) => {
                s.dropped_no_servo += 1;
                return;
            }
        };
        match a.predictor.predict_with_std(&pose, extra) {
            Ok((w, sd)) if w.iter().all(|v| v.is_finite()) => {
                let header = Header {
                    stamp,
                    frame_id: a.cfg.frame_id.clone(),
                };
                if let Some(sd) = sd.filter(|sd| sd.iter().all(|v| v.is_finite())) {
                    let msg = WrenchStamped {
                        header: header.clone(),
                        wrench: msgs::Wrench::from_array(sd),
                    };
                    if std_pubs[i].publish(msg).is_ok() {
                        s.stds_out += 1;
                    }
                }
                let msg = WrenchStamped {
                    header,
                    wrench: msgs::Wrench::from_array(w),
                };
                if let Err(e) = wrench_pubs[i].publish(msg) {
                    warn!(actuator = %a.cfg.name, "publish failed: {e:?}");
                } else {
                    s.wrenches_out += 1;
                }
                a.last = Some(w);
            }
            Ok((w, _)) => {
                warn!(actuator = %a.cfg.name, "non-finite prediction {w:?} not published");
                s.dropped_nonfinite += 1;
            }
            Err(e) => {
                warn!(actuator = %a.cfg.name, "prediction failed: {e}");
                s.dropped_nonfinite += 1;
            }
        }
        crate::online::on_pose(
            &model,
            &mut a.online,
            &mut a.predictor,
            &a.cfg.name,
            stamp.as_secs_f64(),
            &pose,
            extra,
            event_pub.as_ref(),
        );
        if let AdaptState::Collecting(c) = state {
            if let Some(k) = c.targets.iter().position(|&t| t == i) {
                c.buffers[k].push_pose(stamp.as_secs_f64(), pose, extra);
            }
        }
    };
    let publish_total = |acts: &[Actuator], stamp: Time, s: &mut NodeSummary| {
        let Some((p, frame)) = &total_pub else { return };
        let mut total = [0.0; 6];
        for a in acts {
            let Some(w) = &a.last else { return };
            let wc = wrench_in_frame(&a.cfg.base_in_common.isometry(), w);
            for c in 0..6 {
                total[c] += wc[c];
            }
        }
        let msg = WrenchStamped {
            header: Header {
                stamp,
                frame_id: frame.clone(),
            },
            wrench: msgs::Wrench::from_array(total),
        };
        if p.publish(msg).is_ok() {
            s.totals_out += 1;
        }
    };
    let reply = |ids: &[RmwRequestId], success: bool, message: &str| {
        if let Some(srv) = &server {
            for id in ids {
                if let Err(e) = srv.send_response(
                    *id,
                    TriggerResponse {
                        success,
                        message: message.into(),
                    },
                ) {
                    warn!("adapt service reply failed: {e:?}");
                }
            }
        }
    };
    let report = |v: serde_json::Value| {
        let text = v.to_string();
        info!(target: "leap_ros2::adaptation", "{text}");
        if let Err(e) = result_pub.publish(text) {
            warn!("adaptation result publish failed: {e:?}");
        }
    };

    let run = async {
        while let Some(ev) = events.next().await {
            match ev {
                Ev::Tf(m, from_static) => {
                    let mut updated: Vec<&str> = Vec::with_capacity(m.transforms.len());
                    for tr in &m.transforms {
                        match pose_from_parts(&tr.transform.translation, &tr.transform.rotation) {
                            Some(pose) => {
                                tf.set(
                                    &tr.header.frame_id,
                                    &tr.child_frame_id,
                                    pose,
                                    tr.header.stamp.as_nanos(),
                                    from_static,
                                );
                                updated.push(strip_frame(&tr.child_frame_id));
                            }
                            None => s.dropped_nonfinite += 1,
                        }
                    }
                    let mut any = None;
                    for i in 0..acts.len() {
                        let PoseSource::Tf { parent, child } = &acts[i].cfg.pose else {
                            continue;
                        };
                        match tf.lookup(parent, child) {
                            Ok(chain) => {
                                if !chain.edges.iter().any(|e| updated.contains(&e.as_str())) {
                                    continue;
                                }
                                // A static edge arriving late does not repeat a dynamic stamp.
                                if from_static && !chain.all_static {
                                    continue;
                                }
                                let stamp = Time::from_nanos(
                                    chain.newest_stamp_ns
                                        + offset_ns(acts[i].cfg.pose_clock_offset_s),
                                );
                                publish(
                                    &mut acts,
                                    i,
                                    stamp,
                                    chain.t_parent_child,
                                    &mut s,
                                    &mut state,
                                );
                                any = Some(stamp);
                            }
                            Err(e) => {
                                let touches = updated
                                    .iter()
                                    .any(|f| *f == strip_frame(parent) || *f == strip_frame(child));
                                if touches && !acts[i].tf_warned {
                                    acts[i].tf_warned = true;
                                    warn!(actuator = %acts[i].cfg.name, "no pose yet from tf: {e} (logged once)");
                                }
                            }
                        }
                    }
                    if let (Some(t), true) = (any, multi) {
                        publish_total(&acts, t, &mut s);
                    }
                }
                Ev::PoseSt(i, m) => {
                    match pose_from_parts(&m.pose.position.0, &m.pose.orientation) {
                        Some(pose) => {
                            let stamp = Time::from_nanos(
                                m.header.stamp.as_nanos()
                                    + offset_ns(acts[i].cfg.pose_clock_offset_s),
                            );
                            publish(&mut acts, i, stamp, pose, &mut s, &mut state);
                            if multi {
                                publish_total(&acts, stamp, &mut s);
                            }
                        }
                        None => s.dropped_nonfinite += 1,
                    }
                }
                Ev::Joint(j, m) => {
                    for a in acts.iter_mut().filter(|a| a.servo_stream == Some(j)) {
                        let servo = a
                            .cfg
                            .servo
                            .as_ref()
                            .expect("servo stream implies servo config");
                        let t_ns = m.header.stamp.as_nanos() + offset_ns(servo.clock_offset_s);
                        if let Some(k) = m.name.iter().position(|n| *n == servo.joint) {
                            match m.position.get(k) {
                                Some(v) if v.is_finite() => {
                                    if a.servo.len() == SERVO_HISTORY {
                                        a.servo.pop_front();
                                    }
                                    a.servo.push_back((t_ns, *v));
                                }
                                _ => s.dropped_nonfinite += 1,
                            }
                        }
                    }
                }
                Ev::Reference(i, m) => {
                    let w = m.wrench.to_array();
                    let t_ref =
                        m.header.stamp.as_nanos() + offset_ns(acts[i].cfg.reference_clock_offset_s);
                    let name = acts[i].cfg.name.clone();
                    crate::online::on_reference(
                        &mut acts[i].online,
                        &name,
                        Time::from_nanos(t_ref).as_secs_f64(),
                        &w,
                        event_pub.as_ref(),
                    );
                    if w.iter().any(|v| !v.is_finite()) {
                        s.dropped_nonfinite += 1;
                        continue;
                    }
                    if let AdaptState::Collecting(c) = &mut state {
                        if let Some(k) = c.targets.iter().position(|&t| t == i) {
                            let t = Time::from_nanos(
                                m.header.stamp.as_nanos()
                                    + offset_ns(acts[i].cfg.reference_clock_offset_s),
                            );
                            c.buffers[k].push_reference(t.as_secs_f64(), w);
                            c.last_reference[k] = Instant::now();
                        }
                    }
                }
                Ev::Command(text) => {
                    let t = text.trim();
                    let which = if t.is_empty() || t == "adapt" || t == "all" {
                        None
                    } else {
                        Some(t.to_string())
                    };
                    if let Err(msg) =
                        start_window(&acts, &mut state, which.as_deref(), None, ad.max_samples)
                    {
                        warn!("adaptation request '{t}' refused: {msg}");
                        report(json!({"ok": false, "error": msg}));
                    }
                }
                Ev::Service(id) => {
                    if let Err(msg) =
                        start_window(&acts, &mut state, None, Some(id), ad.max_samples)
                    {
                        warn!("adaptation service request refused: {msg}");
                        reply(&[id], false, &msg);
                    }
                }
                Ev::Tick => {
                    if stop.load(Ordering::Relaxed) {
                        break;
                    }
                    let mut abort = None;
                    let mut finish = false;
                    if let AdaptState::Collecting(c) = &state {
                        for (k, t) in c.last_reference.iter().enumerate() {
                            let silent = t.elapsed().as_secs_f64();
                            if silent > ad.reference_timeout_s {
                                let a = &acts[c.targets[k]].cfg;
                                abort = Some(format!(
                                    "reference topic '{}' of actuator '{}' silent for {silent:.2} s (reference_timeout_s = {}): adaptation aborted, the previous weights stay",
                                    a.reference_topic.as_deref().unwrap_or("?"),
                                    a.name,
                                    ad.reference_timeout_s
                                ));
                            }
                        }
                        finish = c.started.elapsed().as_secs_f64() >= ad.window_s;
                    }
                    if let Some(msg) = abort {
                        let AdaptState::Collecting(c) =
                            std::mem::replace(&mut state, AdaptState::Idle)
                        else {
                            unreachable!()
                        };
                        warn!("{msg}");
                        s.adaptations_failed += 1;
                        report(
                            json!({"ok": false, "error": msg, "collected_s": c.started.elapsed().as_secs_f64()}),
                        );
                        reply(&c.requests, false, &msg);
                    } else if finish {
                        let AdaptState::Collecting(c) =
                            std::mem::replace(&mut state, AdaptState::Idle)
                        else {
                            unreachable!()
                        };
                        let jobs: Vec<AdaptJob> = c
                            .targets
                            .iter()
                            .zip(c.buffers)
                            .map(|(&i, b)| AdaptJob {
                                actuator: i,
                                buffer: b,
                                weights_out: acts[i].cfg.weights_out.clone(),
                                name: acts[i].cfg.name.clone(),
                                previous: acts[i].weights.clone(),
                            })
                            .collect();
                        let (m, tx, tol) = (model.clone(), done_tx.clone(), ad.align_tolerance_s);
                        let spawned = std::thread::Builder::new()
                            .name("leap-ros2-adapt".into())
                            .spawn(move || {
                                let out = jobs
                                    .into_iter()
                                    .map(|j| {
                                        solve(
                                            &m,
                                            j.actuator,
                                            &j.name,
                                            &j.previous,
                                            j.buffer,
                                            &j.weights_out,
                                            tol,
                                        )
                                    })
                                    .collect();
                                let _ = tx.unbounded_send(out);
                            });
                        match spawned {
                            Ok(_) => {
                                state = AdaptState::Solving {
                                    started: c.started,
                                    requests: c.requests,
                                }
                            }
                            Err(e) => {
                                let msg = format!("cannot start the adaptation worker: {e}");
                                report(json!({"ok": false, "error": msg}));
                                reply(&c.requests, false, &msg);
                            }
                        }
                    }
                }
                Ev::Done(outcomes) => {
                    let (started, requests) = match std::mem::replace(&mut state, AdaptState::Idle)
                    {
                        AdaptState::Solving { started, requests } => (started, requests),
                        _ => (Instant::now(), Vec::new()),
                    };
                    let mut ok = true;
                    let mut reports = Vec::new();
                    for o in outcomes {
                        match o.predictor {
                            Some((w, p)) => {
                                let a = &mut acts[o.actuator];
                                // An accepted batch adaptation becomes the online
                                // tracker's prior, so the two never pull apart.
                                if let Some(t) = a.online.as_mut() {
                                    if let Err(e) = t.set_prior(&w.weights) {
                                        warn!(actuator = %a.cfg.name, "online prior not updated: {e}");
                                    }
                                }
                                a.predictor = p;
                                a.weights = w;
                            }
                            None => ok = false,
                        }
                        reports.push(o.report);
                    }
                    if ok {
                        s.adaptations_ok += 1;
                    } else {
                        s.adaptations_failed += 1;
                    }
                    let doc = json!({
                        "ok": ok,
                        "window_s": ad.window_s,
                        "duration_s": started.elapsed().as_secs_f64(),
                        "actuators": reports,
                    });
                    let text = doc.to_string();
                    report(doc);
                    reply(&requests, ok, &text);
                }
                Ev::ReadError(e) => {
                    s.read_errors += 1;
                    warn!("read error (message dropped): {e}");
                }
            }
        }
    };
    futures::executor::block_on(run);
    node.stop_spinner();
    info!(?s, "LEAP node stopped");
    Ok(s)
}

/// Starts a window for `which` (or every actuator with a reference topic).
fn start_window(
    acts: &[Actuator],
    state: &mut AdaptState,
    which: Option<&str>,
    request: Option<RmwRequestId>,
    cap: usize,
) -> Result<(), String> {
    match state {
        AdaptState::Idle => {}
        AdaptState::Collecting(c) if which.is_none() && request.is_some() => {
            // A second service call during the same window joins it.
            c.requests.extend(request);
            return Ok(());
        }
        _ => return Err("an adaptation is already running".into()),
    }
    let targets: Vec<usize> = match which {
        None => (0..acts.len())
            .filter(|&i| acts[i].cfg.reference_topic.is_some())
            .collect(),
        Some(n) => match acts.iter().position(|a| a.cfg.name == n) {
            Some(i) if acts[i].cfg.reference_topic.is_some() => vec![i],
            Some(_) => return Err(format!("actuator '{n}' has no reference_topic")),
            None => {
                return Err(format!(
                    "no actuator named '{n}' (known: {})",
                    acts.iter()
                        .map(|a| a.cfg.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ))
            }
        },
    };
    if targets.is_empty() {
        return Err("no actuator has a reference_topic to adapt against".into());
    }
    let now = Instant::now();
    info!(actuators = ?targets.iter().map(|&i| &acts[i].cfg.name).collect::<Vec<_>>(), "adaptation window started");
    *state = AdaptState::Collecting(Collecting {
        started: now,
        buffers: targets.iter().map(|_| WindowBuffer::new(cap)).collect(),
        last_reference: vec![now; targets.len()],
        targets,
        requests: request.into_iter().collect(),
    });
    Ok(())
}

/// One actuator's window, handed to the adaptation worker.
struct AdaptJob {
    actuator: usize,
    buffer: WindowBuffer,
    weights_out: PathBuf,
    name: String,
    previous: TrustedWeights,
}

/// Aligns, adapts (guarded against the weights in use), saves the weights
/// atomically and builds the new predictor.
fn solve(
    model: &LeapModel,
    actuator: usize,
    name: &str,
    previous: &TrustedWeights,
    buffer: WindowBuffer,
    weights_out: &Path,
    tolerance: f64,
) -> Outcome {
    let (n_pose, n_ref, over_cap) = (
        buffer.poses.len(),
        buffer.references.len(),
        buffer.dropped_over_cap,
    );
    let al = buffer.align(tolerance);
    let base = json!({
        "actuator": name,
        "pose_samples": n_pose,
        "reference_samples": n_ref,
        "unpaired_poses": al.unpaired_poses,
        "dropped_over_cap": over_cap,
        "samples": al.poses.len(),
    });
    let fail = |msg: String| {
        let mut r = base.clone();
        r["ok"] = json!(false);
        r["error"] = json!(msg);
        Outcome {
            actuator,
            predictor: None,
            report: r,
        }
    };
    if al.poses.is_empty() {
        return fail(format!(
            "no pose had a reference wrench within {tolerance} s: check the stamps of both topics"
        ));
    }
    let window = leap_method::Window {
        poses: &al.poses,
        extra: al.extra.as_deref(),
        wrenches: &al.wrenches,
    };
    // Judged against the weights in use on the window alone, as `leap adapt
    // --previous` does: a refused window or worse new weights keep them.
    let g = match adapt_guarded(model, &window, &GuardConfig::default(), Some(previous)) {
        Ok(g) => g,
        Err(e) => return fail(format!("adaptation failed: {e}")),
    };
    let j = &g.judgement;
    let mut judged = base.clone();
    judged["verdict"] = json!(j.verdict.as_str());
    judged["reasons"] = json!(j.reasons);
    judged["effective_samples"] = json!(j.window.effective_samples);
    judged["condition_number"] = json!(j.window.condition_number);
    judged["components_accepted"] =
        json!(j.components.iter().map(|c| c.accepted).collect::<Vec<_>>());
    judged["heldout_mse_new"] = json!(j
        .components
        .iter()
        .map(|c| c.heldout_mse_new)
        .collect::<Vec<_>>());
    judged["heldout_mse_previous"] = json!(j
        .components
        .iter()
        .map(|c| c.heldout_mse_previous)
        .collect::<Vec<_>>());
    judged["solve_s"] = json!(g.timings.total_s);
    if j.verdict.is_refusal() {
        judged["ok"] = json!(false);
        judged["error"] = json!(format!(
            "verdict {}: the window cannot support new ensemble weights; the weights in use stay",
            j.verdict
        ));
        return Outcome {
            actuator,
            predictor: None,
            report: judged,
        };
    }
    let predictor = match AdaptedPredictor::with_trusted(model, &g.weights) {
        Ok(p) => p,
        Err(e) => return fail(format!("adapted weights unusable: {e}")),
    };
    if let Err(e) = g.weights.save(weights_out) {
        return fail(format!(
            "weights not saved ({e}): the previous weights stay in use"
        ));
    }
    let mut r = judged;
    r["ok"] = json!(true);
    r["weights_path"] = json!(weights_out.display().to_string());
    Outcome {
        actuator,
        predictor: Some((g.weights, predictor)),
        report: r,
    }
}
