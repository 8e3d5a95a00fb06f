//! Wrist mode of the node: the HSAs of one parallel mechanism (the paper's 6-DoF soft
//! wrist) on one force/torque frame under its base, so a lab with a real wrist runs the
//! same model and weights live as `leap wrist adapt|predict` offline.
//!
//! What a real wrist measures is the platform pose (an AprilTag under the platform, seen
//! by the camera in the base, or any tf chain base -> platform) and the six servo angles
//! (one `sensor_msgs/JointState`). The mechanism file turns them into every HSA's LEAP
//! input (top in its servo-turned base, [`Mechanism::actuator_inputs`]) and into the
//! transform that carries each member's predicted wrench into the base F/T frame
//! ([`Mechanism::t_base_actuator`]); the per-HSA, per-member, per-component weights
//! ([`MultiEnsembleWeights`], the file `leap wrist adapt` writes) combine them into the
//! total base wrench, exactly as [`leap_method::multi::predict_multi`] does.
//!
//! Adaptation collects a window in the event loop and solves
//! [`leap_method::multi::adapt_multi`] in a worker thread, against either the F/T
//! sensor's reference topic (the Trigger service `adaptation.service`) or a known payload
//! held in several orientations (one Trigger service per payload declared in the config,
//! `leap/adapt_payload/<name>` by default): the reference is then the payload's and the
//! platform's gravity wrench ([`leap_method::reference::PayloadReference`], as
//! `leap wrist adapt --reference payload.toml`), with gravity in the base frame taken
//! from tf at each sample. There is no guard (held-out check) for the multi-actuator
//! solve in leap-method, so the node applies the solved weights as `leap wrist adapt`
//! does and reports the conditioning and ridge fallback of the solve.

use crate::config::{
    payload_reference, NodeConfig, PayloadConfig, PlatformPoseSource, ServiceMappingConfig,
    WristConfig,
};
use crate::error::NodeError;
use crate::frames::pose_from_parts;
use crate::msgs::{
    self, type_names, Header, JointState, TfMessage, Time, TriggerRequest, TriggerResponse,
    WrenchStamped,
};
use crate::names;
use crate::node::{
    create_topic, offset_ns, reliable_qos, resolve_name, start_node, NodeSummary, StartedNode, TICK,
};
use crate::tf::{strip_frame, TfTree};
use crate::window::nearest_within;
use futures::channel::mpsc;
use futures::stream::{self, Stream, StreamExt};
use leap_mechanism::Mechanism;
use leap_method::multi::{
    adapt_multi, carried_member_outputs, combine_carried, ActuatorInputs, MultiEnsembleWeights,
    MultiWindow,
};
use leap_method::reference::STANDARD_GRAVITY_MPS2;
use leap_method::{AdaptConfig, LeapError, LeapModel, Pose, Wrench};
use nalgebra::Vector3;
use ros2_client::dds::{Publisher, Server, ServiceMapping};
use ros2_client::qos::Durability;
use ros2_client::RmwRequestId;
use serde_json::json;
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::pin::Pin;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;
use tracing::{info, warn};

/// Every HSA's LEAP inputs over a stretch of wrist samples, `[actuator][sample]`: the
/// same derivation as `leap wrist` (crates/leap-cli/src/cmd/wrist.rs).
#[derive(Clone, Debug, Default)]
pub struct WristInputs {
    /// Top in the servo-turned base: what a single-HSA model takes.
    pub poses: Vec<Vec<Pose>>,
    /// The servo-turned base in the wrist base (F/T) frame.
    pub t_base_actuator: Vec<Vec<Pose>>,
}

impl WristInputs {
    /// From platform poses and the servo angles of every slot, per sample.
    pub fn derive(m: &Mechanism, t_base_platform: &[Pose], servo_rad: &[Vec<f64>]) -> WristInputs {
        let na = m.actuator_count();
        let mut out = WristInputs {
            poses: vec![Vec::with_capacity(t_base_platform.len()); na],
            t_base_actuator: vec![Vec::with_capacity(t_base_platform.len()); na],
        };
        for (p, s) in t_base_platform.iter().zip(servo_rad) {
            for (i, x) in m.actuator_inputs(p, s).into_iter().enumerate() {
                out.poses[i].push(x);
                out.t_base_actuator[i].push(m.t_base_actuator(i, s[i]));
            }
        }
        out
    }

    pub fn actuators(&self) -> Vec<ActuatorInputs<'_>> {
        self.poses
            .iter()
            .zip(&self.t_base_actuator)
            .map(|(p, t)| ActuatorInputs {
                poses: p,
                extra: None,
                t_common_base: t,
            })
            .collect()
    }
}

/// The live predictor: mechanism, model and the weights in force.
pub struct WristPredictor {
    pub mechanism: Mechanism,
    pub model: Arc<LeapModel>,
    pub weights: MultiEnsembleWeights,
}

impl WristPredictor {
    /// Checks that the weights fit the model and the mechanism's slot count.
    pub fn new(
        mechanism: Mechanism,
        model: Arc<LeapModel>,
        weights: MultiEnsembleWeights,
    ) -> Result<WristPredictor, LeapError> {
        if model.extra_dim() != 0 {
            return Err(LeapError::InvalidInput {
                what: "wrist mode".into(),
                why: "the model takes an extra input (servo angle); the wrist turns each HSA's base by its servo instead, as `leap wrist` does, so it needs a model trained without one".into(),
            });
        }
        weights.check(&model, mechanism.actuator_count())?;
        Ok(WristPredictor {
            mechanism,
            model,
            weights,
        })
    }

    /// The total wrench on the base F/T frame and each HSA's share of it (same frame,
    /// torque about the base origin; the shares sum to the total).
    pub fn predict(
        &self,
        t_base_platform: &Pose,
        servo_rad: &[f64],
    ) -> Result<(Wrench, Vec<Wrench>), LeapError> {
        let inputs = WristInputs::derive(
            &self.mechanism,
            std::slice::from_ref(t_base_platform),
            &[servo_rad.to_vec()],
        );
        let members = carried_member_outputs(&self.model, &inputs.actuators())?;
        let total = combine_carried(&members, 1, &self.weights)?[0];
        let k = self.weights.actuators[0].members;
        let shares = self
            .weights
            .actuators
            .iter()
            .enumerate()
            .map(|(a, e)| {
                let mut w = [0.0; 6];
                for (i, wi) in e.weights.iter().enumerate() {
                    let m = &members[(a * k + i) * 6..(a * k + i + 1) * 6];
                    for c in 0..6 {
                        w[c] += wi[c] * m[c] as f64;
                    }
                }
                w
            })
            .collect();
        Ok((total, shares))
    }
}

/// One sample of the wrist collected during a window.
#[derive(Clone, Debug)]
pub struct WristSample {
    /// Stamp on the common clock (s).
    pub t_s: f64,
    pub t_base_platform: Pose,
    pub servo_rad: Vec<f64>,
    /// Gravity in the base frame at this sample (payload windows only).
    pub gravity_in_base_mps2: Option<Vector3<f64>>,
}

/// What a window adapts against.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WristReference {
    /// The F/T sensor's reference topic.
    ForceTorque,
    /// The configured payload with this index.
    Payload(usize),
}

/// The result of one solve: new weights (saved) or none, and the JSON report.
pub struct WristOutcome {
    pub weights: Option<MultiEnsembleWeights>,
    pub report: serde_json::Value,
}

/// Builds the reference, solves `adapt_multi`, saves atomically. Pure apart from the
/// file write, so it is tested without DDS.
#[allow(clippy::too_many_arguments)]
pub fn solve_wrist_window(
    model: &LeapModel,
    m: &Mechanism,
    reference: WristReference,
    payloads: &[PayloadConfig],
    mut samples: Vec<WristSample>,
    mut refs: Vec<(f64, Wrench)>,
    tolerance_s: f64,
    weights_out: &Path,
    actuator_names: Vec<String>,
) -> WristOutcome {
    samples.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
    refs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let collected = samples.len();
    let mut base = json!({
        "mode": "wrist",
        "pose_samples": collected,
        "guard": "none: leap-method has no held-out guard for the multi-actuator solve; the weights are applied as `leap wrist adapt` applies them",
    });
    let (label, picked, targets): (String, Vec<WristSample>, Result<Vec<Wrench>, String>) =
        match reference {
            WristReference::ForceTorque => {
                base["reference_samples"] = json!(refs.len());
                let mut picked = Vec::new();
                let mut targets = Vec::new();
                for s in samples {
                    if let Some(j) = nearest_within(&refs, s.t_s, tolerance_s) {
                        targets.push(refs[j].1);
                        picked.push(s);
                    }
                }
                base["unpaired_poses"] = json!(collected - picked.len());
                let t = if picked.is_empty() {
                    Err(format!("no pose had a reference wrench within {tolerance_s} s: check the stamps of both topics"))
                } else {
                    Ok(targets)
                };
                ("force/torque sensor".into(), picked, t)
            }
            WristReference::Payload(k) => {
                let p = &payloads[k];
                let picked: Vec<WristSample> = samples
                    .into_iter()
                    .filter(|s| s.gravity_in_base_mps2.is_some())
                    .collect();
                base["payload"] = json!(p.name);
                base["samples_without_gravity"] = json!(collected - picked.len());
                let what = format!("wrist.payloads[{k}] ('{}')", p.name);
                let t = if picked.is_empty() {
                    Err(format!(
                        "{what}: no pose had gravity: tf from '{}' to the gravity frame '{}' was never resolved",
                        "wrist.frame_id", p.gravity_frame
                    ))
                } else {
                    let poses: Vec<Pose> = picked.iter().map(|s| s.t_base_platform).collect();
                    let g: Vec<Vector3<f64>> = picked
                        .iter()
                        .map(|s| s.gravity_in_base_mps2.expect("filtered"))
                        .collect();
                    if let Some(sp) =
                        (!g.is_empty()).then(|| leap_method::reference::orientation_spread_rad(&g))
                    {
                        base["orientation_spread_rad"] = json!(sp);
                    }
                    payload_reference(p, m)
                        .reference_wrenches(&poses, &g, &what)
                        .map_err(|e| e.to_string())
                };
                (format!("payload '{}'", p.name), picked, t)
            }
        };
    base["reference"] = json!(label);
    base["samples"] = json!(picked.len());
    let fail = |mut r: serde_json::Value, msg: String| {
        r["ok"] = json!(false);
        r["error"] = json!(msg);
        WristOutcome {
            weights: None,
            report: r,
        }
    };
    let targets = match targets {
        Ok(t) => t,
        Err(msg) => return fail(base, msg),
    };
    let platform: Vec<Pose> = picked.iter().map(|s| s.t_base_platform).collect();
    let servo: Vec<Vec<f64>> = picked.iter().map(|s| s.servo_rad.clone()).collect();
    let inputs = WristInputs::derive(m, &platform, &servo);
    let acts = inputs.actuators();
    let res = match adapt_multi(
        model,
        &MultiWindow {
            actuators: &acts,
            wrenches: &targets,
        },
        &AdaptConfig::default(),
    ) {
        Ok(r) => r,
        Err(e) => {
            return fail(
                base,
                format!("adaptation failed: {e}; the previous weights stay"),
            )
        }
    };
    let mut weights = res.weights;
    weights.actuator_names = actuator_names;
    if let Err(e) = weights.save(weights_out) {
        return fail(
            base,
            format!("weights not saved ({e}): the previous weights stay in use"),
        );
    }
    let mut r = base;
    r["ok"] = json!(true);
    r["residual_rms"] = json!(res.residual_rms);
    r["condition_number"] = json!(res.condition_number);
    r["ridge_lambda"] = json!(res.ridge_lambda);
    r["solve_s"] = json!(res.timings.total_s);
    r["weights_path"] = json!(weights_out.display().to_string());
    r["notes"] = json!(res.notes);
    WristOutcome {
        weights: Some(weights),
        report: r,
    }
}

/// Initial weights: `--weights` (CLI) over `wrist.weights`, else every HSA at its
/// ensemble mean.
fn initial_weights(
    model: &LeapModel,
    w: &WristConfig,
    slots: usize,
    cli: Option<&Path>,
) -> Result<MultiEnsembleWeights, NodeError> {
    match cli.or(w.weights.as_deref()) {
        Some(p) => {
            let weights = MultiEnsembleWeights::load(p)?;
            weights.check(model, slots).map_err(|e| NodeError::Config {
                path: p.to_path_buf(),
                msg: format!("wrist weights do not fit the model and mechanism: {e}"),
            })?;
            Ok(weights)
        }
        None => {
            warn!("no initial wrist weights given: every HSA at its ensemble mean until adapted");
            Ok(MultiEnsembleWeights::uniform(model, slots)?)
        }
    }
}

/// Servo samples kept to pick the one in force at a pose's stamp.
const SERVO_HISTORY: usize = 64;

enum Ev {
    Tf(TfMessage, bool),
    Joint(JointState),
    Reference(WrenchStamped),
    Command(String),
    /// A Trigger request on server `usize`.
    Service(usize, RmwRequestId),
    Done(WristOutcome),
    Tick,
    ReadError(String),
}

struct Collecting {
    reference: WristReference,
    started: Instant,
    samples: Vec<WristSample>,
    refs: Vec<(f64, Wrench)>,
    /// Last sample of the stream the window waits on (F/T references, or poses).
    last_input: Instant,
    dropped_over_cap: usize,
    requests: Vec<(usize, RmwRequestId)>,
}

enum AdaptState {
    Idle,
    Collecting(Collecting),
    Solving {
        started: Instant,
        requests: Vec<(usize, RmwRequestId)>,
    },
}

type BoxStream<'a> = Pin<Box<dyn Stream<Item = Ev> + Send + 'a>>;

/// Runs the wrist node until `stop` is set (called by [`crate::run_model_node`]).
pub(crate) fn run_wrist_node(
    config: &NodeConfig,
    w: &WristConfig,
    model: Arc<LeapModel>,
    cli_weights: Option<&Path>,
    stop: Arc<AtomicBool>,
) -> Result<NodeSummary, NodeError> {
    let mech = w.load_mechanism().map_err(|e| NodeError::Config {
        path: PathBuf::from("<node config>"),
        msg: format!("wrist.mechanism: {e}"),
    })?;
    let slots = mech.actuator_count();
    let weights = initial_weights(&model, w, slots, cli_weights)?;
    let actuator_names = if weights.actuator_names.is_empty() {
        w.servo.joints.clone()
    } else {
        weights.actuator_names.clone()
    };
    let mut predictor = WristPredictor::new(mech.clone(), model.clone(), weights)?;

    let StartedNode {
        context,
        mut node,
        sensor,
        output_qos,
    } = start_node(config)?;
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

    let t = topic!("/tf", type_names::TF_MESSAGE, &sensor);
    let static_qos = reliable_qos(100).durability(Durability::TransientLocal);
    let ts = topic!("/tf_static", type_names::TF_MESSAGE, &static_qos);
    let tf_sub = sub!(TfMessage, t, sensor.clone());
    let tf_static_sub = sub!(TfMessage, ts, static_qos);
    let t = topic!(&w.servo.topic, type_names::JOINT_STATE, &sensor);
    let joint_sub = sub!(JointState, t, sensor.clone());
    let ref_sub = match &w.reference_topic {
        Some(r) => {
            let t = topic!(r, type_names::WRENCH_STAMPED, &sensor);
            Some(sub!(WrenchStamped, t, sensor.clone()))
        }
        None => None,
    };
    let t = topic!(&w.output_topic, type_names::WRENCH_STAMPED, &output_qos);
    let total_pub: Publisher<WrenchStamped> = publ!(WrenchStamped, t, output_qos.clone());
    let mut share_pubs: Vec<Publisher<WrenchStamped>> = Vec::new();
    if let Some(prefix) = &w.actuator_topic_prefix {
        for i in 0..slots {
            let t = topic!(
                &format!("{prefix}{i}"),
                type_names::WRENCH_STAMPED,
                &output_qos
            );
            share_pubs.push(publ!(WrenchStamped, t, output_qos.clone()));
        }
    }
    let ad = config.adaptation.clone();
    let cmd_qos = reliable_qos(10);
    let cmd_sub = match &ad.command_topic {
        Some(c) => {
            let t = topic!(c, type_names::STRING, &cmd_qos);
            Some(sub!(String, t, cmd_qos.clone()))
        }
        None => None,
    };
    let result_t = topic!(&ad.result_topic, type_names::STRING, &cmd_qos);
    let result_pub: Publisher<String> = publ!(String, result_t, cmd_qos.clone());

    // Trigger services: the F/T adaptation, then one per payload.
    let mut services: Vec<(String, WristReference)> = Vec::new();
    if let Some(s) = &ad.service {
        services.push((s.clone(), WristReference::ForceTorque));
    }
    for (k, p) in w.payloads.iter().enumerate() {
        services.push((p.service_name(), WristReference::Payload(k)));
    }
    let mapping = match ad.service_mapping {
        ServiceMappingConfig::Cyclone => ServiceMapping::Cyclone,
        ServiceMappingConfig::Enhanced => ServiceMapping::Enhanced,
        ServiceMappingConfig::Basic => ServiceMapping::Basic,
    };
    let mut servers: Vec<(Server<TriggerRequest, TriggerResponse>, WristReference)> = Vec::new();
    for (s, r) in &services {
        let q = reliable_qos(10);
        let fq = resolve_name(config, s)?;
        let n = names::absolute_client_name(&fq)
            .map_err(|e| NodeError::ros(format!("service '{fq}'"), e))?;
        let ty = names::service_type_name(type_names::TRIGGER)
            .map_err(|e| NodeError::ros(format!("service '{fq}'"), e))?;
        let (rq, rr) = names::service_dds_names(&fq);
        info!(ros_name = %fq, request_topic = %rq, reply_topic = %rr, mapping = ?ad.service_mapping, reference = ?r, "service");
        servers.push((
            node.create_server(mapping, &n, &ty, q.clone(), q)
                .map_err(|e| NodeError::ros(format!("service '{fq}'"), format!("{e:?}")))?,
            *r,
        ));
    }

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
    let (done_tx, done_rx) = mpsc::unbounded::<WristOutcome>();

    let rd = |what: &'static str| {
        move |e: ros2_client::ReadError| Ev::ReadError(format!("{what}: {e:?}"))
    };
    let mut streams: Vec<BoxStream> = vec![
        Box::pin(
            tf_sub
                .async_stream()
                .map(move |r| r.map(|(m, _)| Ev::Tf(m, false)).unwrap_or_else(rd("/tf"))),
        ),
        Box::pin(tf_static_sub.async_stream().map(move |r| {
            r.map(|(m, _)| Ev::Tf(m, true))
                .unwrap_or_else(rd("/tf_static"))
        })),
        Box::pin(joint_sub.async_stream().map(move |r| {
            r.map(|(m, _)| Ev::Joint(m))
                .unwrap_or_else(rd("joint state"))
        })),
    ];
    if let Some(s) = &ref_sub {
        streams.push(Box::pin(s.async_stream().map(move |r| {
            r.map(|(m, _)| Ev::Reference(m))
                .unwrap_or_else(rd("reference wrench"))
        })));
    }
    if let Some(c) = &cmd_sub {
        streams.push(Box::pin(c.async_stream().map(move |r| {
            r.map(|(m, _)| Ev::Command(m))
                .unwrap_or_else(rd("adapt command"))
        })));
    }
    for (k, (srv, _)) in servers.iter().enumerate() {
        streams.push(Box::pin(srv.receive_request_stream().map(
            move |r| match r {
                Ok((id, _)) => Ev::Service(k, id),
                Err(e) => Ev::ReadError(format!("adapt service: {e:?}")),
            },
        )));
    }
    streams.push(Box::pin(tick_rx.map(|_| Ev::Tick)));
    streams.push(Box::pin(done_rx.map(Ev::Done)));
    let mut events = stream::select_all(streams);

    info!(node = %config.node_name, mechanism = %mech.name(), slots, payloads = w.payloads.len(), localhost_only = config.localhost_only, domain = config.domain_id, "LEAP wrist node running");
    let mut s = NodeSummary::default();
    let mut tf = TfTree::new();
    let mut state = AdaptState::Idle;
    let mut tf_warned = false;
    // Latest angle per joint, and complete servo vectors by stamp (oldest first).
    let mut joint_now: Vec<Option<f64>> = vec![None; slots];
    let mut servo_hist: VecDeque<(i64, Vec<f64>)> = VecDeque::with_capacity(SERVO_HISTORY);
    let (pose_chain_parent, pose_chain_child) = match &w.pose {
        PlatformPoseSource::Tf { parent, child } => (parent.clone(), child.clone()),
        PlatformPoseSource::Tag { camera, tag } => (camera.clone(), tag.clone()),
    };
    let is_tag = matches!(w.pose, PlatformPoseSource::Tag { .. });

    let reply = |ids: &[(usize, RmwRequestId)], success: bool, message: &str| {
        for (k, id) in ids {
            if let Err(e) = servers[*k].0.send_response(
                *id,
                TriggerResponse {
                    success,
                    message: message.into(),
                },
            ) {
                warn!("adapt service reply failed: {e:?}");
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
    let wrench_msg = |stamp: Time, w_: Wrench| WrenchStamped {
        header: Header {
            stamp,
            frame_id: w.frame_id.clone(),
        },
        wrench: msgs::Wrench::from_array(w_),
    };
    let start = |state: &mut AdaptState,
                 reference: WristReference,
                 request: Option<(usize, RmwRequestId)>|
     -> Result<(), String> {
        match state {
            AdaptState::Idle => {}
            AdaptState::Collecting(c) if c.reference == reference && request.is_some() => {
                c.requests.extend(request);
                return Ok(());
            }
            _ => return Err("an adaptation is already running".into()),
        }
        if reference == WristReference::ForceTorque && w.reference_topic.is_none() {
            return Err("wrist.reference_topic is not set: no F/T sensor to adapt against (adapt with a payload instead)".into());
        }
        let now = Instant::now();
        info!(?reference, "wrist adaptation window started");
        *state = AdaptState::Collecting(Collecting {
            reference,
            started: now,
            samples: Vec::new(),
            refs: Vec::new(),
            last_input: now,
            dropped_over_cap: 0,
            requests: request.into_iter().collect(),
        });
        Ok(())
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
                    let chain = match tf.lookup(&pose_chain_parent, &pose_chain_child) {
                        Ok(c) => c,
                        Err(e) => {
                            let touches = updated.iter().any(|f| {
                                *f == strip_frame(&pose_chain_parent)
                                    || *f == strip_frame(&pose_chain_child)
                            });
                            if touches && !tf_warned {
                                tf_warned = true;
                                warn!("no platform pose yet from tf: {e} (logged once)");
                            }
                            continue;
                        }
                    };
                    if !chain.edges.iter().any(|e| updated.contains(&e.as_str()))
                        || (from_static && !chain.all_static)
                    {
                        continue;
                    }
                    s.poses_in += 1;
                    let t_base_platform = if is_tag {
                        mech.platform_from_tag(&chain.t_parent_child)
                    } else {
                        chain.t_parent_child
                    };
                    let stamp_ns = chain.newest_stamp_ns + offset_ns(w.pose_clock_offset_s);
                    let Some(servo) = servo_hist
                        .iter()
                        .rev()
                        .find(|(t, _)| *t <= stamp_ns)
                        .or(servo_hist.back())
                        .map(|(_, v)| v.clone())
                    else {
                        s.dropped_no_servo += 1;
                        continue;
                    };
                    let stamp = Time::from_nanos(stamp_ns);
                    match predictor.predict(&t_base_platform, &servo) {
                        Ok((total, shares)) if total.iter().all(|v| v.is_finite()) => {
                            if let Err(e) = total_pub.publish(wrench_msg(stamp, total)) {
                                warn!("publish failed: {e:?}");
                            } else {
                                s.wrenches_out += 1;
                            }
                            for (p, sh) in share_pubs.iter().zip(shares) {
                                if p.publish(wrench_msg(stamp, sh)).is_ok() {
                                    s.actuator_shares_out += 1;
                                }
                            }
                        }
                        Ok(total) => {
                            warn!("non-finite wrist prediction {:?} not published", total.0);
                            s.dropped_nonfinite += 1;
                        }
                        Err(e) => {
                            warn!("wrist prediction failed: {e}");
                            s.dropped_nonfinite += 1;
                        }
                    }
                    if let AdaptState::Collecting(c) = &mut state {
                        if c.samples.len() >= ad.max_samples {
                            c.dropped_over_cap += 1;
                            continue;
                        }
                        let gravity = match c.reference {
                            WristReference::Payload(k) => tf
                                .lookup(&w.frame_id, &w.payloads[k].gravity_frame)
                                .ok()
                                .map(|g| {
                                    g.t_parent_child.rotation
                                        * Vector3::new(0.0, 0.0, -STANDARD_GRAVITY_MPS2)
                                }),
                            WristReference::ForceTorque => None,
                        };
                        if matches!(c.reference, WristReference::Payload(_)) {
                            c.last_input = Instant::now();
                        }
                        c.samples.push(WristSample {
                            t_s: stamp.as_secs_f64(),
                            t_base_platform,
                            servo_rad: servo,
                            gravity_in_base_mps2: gravity,
                        });
                    }
                }
                Ev::Joint(m) => {
                    let t_ns = m.header.stamp.as_nanos() + offset_ns(w.servo.clock_offset_s);
                    let mut any = false;
                    for (slot, joint) in w.servo.joints.iter().enumerate() {
                        if let Some(k) = m.name.iter().position(|n| n == joint) {
                            match m.position.get(k) {
                                Some(v) if v.is_finite() => {
                                    joint_now[slot] = Some(*v);
                                    any = true;
                                }
                                _ => s.dropped_nonfinite += 1,
                            }
                        }
                    }
                    if any && joint_now.iter().all(|v| v.is_some()) {
                        if servo_hist.len() == SERVO_HISTORY {
                            servo_hist.pop_front();
                        }
                        servo_hist
                            .push_back((t_ns, joint_now.iter().map(|v| v.unwrap()).collect()));
                    }
                }
                Ev::Reference(m) => {
                    let wr = m.wrench.to_array();
                    if wr.iter().any(|v| !v.is_finite()) {
                        s.dropped_nonfinite += 1;
                        continue;
                    }
                    if let AdaptState::Collecting(c) = &mut state {
                        if c.reference == WristReference::ForceTorque {
                            if c.refs.len() >= ad.max_samples {
                                c.dropped_over_cap += 1;
                                continue;
                            }
                            let t = Time::from_nanos(
                                m.header.stamp.as_nanos() + offset_ns(w.reference_clock_offset_s),
                            );
                            c.refs.push((t.as_secs_f64(), wr));
                            c.last_input = Instant::now();
                        }
                    }
                }
                Ev::Command(text) => {
                    let t = text.trim();
                    let which = match t {
                        "" | "adapt" | "all" | "ft" => Ok(WristReference::ForceTorque),
                        _ => {
                            let name = t.strip_prefix("payload").map(str::trim).unwrap_or(t);
                            w.payloads
                                .iter()
                                .position(|p| p.name == name)
                                .map(WristReference::Payload)
                                .ok_or_else(|| {
                                    format!(
                                        "no payload named '{name}' (known: {}); send an empty string or 'ft' for the F/T sensor",
                                        w.payloads.iter().map(|p| p.name.as_str()).collect::<Vec<_>>().join(", ")
                                    )
                                })
                        }
                    };
                    if let Err(msg) = which.and_then(|r| start(&mut state, r, None)) {
                        warn!("adaptation request '{t}' refused: {msg}");
                        report(json!({"ok": false, "mode": "wrist", "error": msg}));
                    }
                }
                Ev::Service(k, id) => {
                    if let Err(msg) = start(&mut state, servers[k].1, Some((k, id))) {
                        warn!("adaptation service request refused: {msg}");
                        reply(&[(k, id)], false, &msg);
                    }
                }
                Ev::Tick => {
                    if stop.load(Ordering::Relaxed) {
                        break;
                    }
                    let AdaptState::Collecting(c) = &state else {
                        continue;
                    };
                    let silent = c.last_input.elapsed().as_secs_f64();
                    let abort = (silent > ad.reference_timeout_s).then(|| {
                        let what = match c.reference {
                            WristReference::ForceTorque => format!(
                                "reference topic '{}'",
                                w.reference_topic.as_deref().unwrap_or("?")
                            ),
                            WristReference::Payload(k) => {
                                format!("platform pose (payload '{}')", w.payloads[k].name)
                            }
                        };
                        format!("{what} silent for {silent:.2} s (reference_timeout_s = {}): adaptation aborted, the previous weights stay", ad.reference_timeout_s)
                    });
                    let finish = c.started.elapsed().as_secs_f64() >= ad.window_s;
                    if abort.is_none() && !finish {
                        continue;
                    }
                    let AdaptState::Collecting(c) = std::mem::replace(&mut state, AdaptState::Idle)
                    else {
                        unreachable!()
                    };
                    if let Some(msg) = abort {
                        warn!("{msg}");
                        s.adaptations_failed += 1;
                        report(
                            json!({"ok": false, "mode": "wrist", "error": msg, "collected_s": c.started.elapsed().as_secs_f64()}),
                        );
                        reply(&c.requests, false, &msg);
                        continue;
                    }
                    let (m, mc, tx) = (model.clone(), mech.clone(), done_tx.clone());
                    let (payloads, out, names_) = (
                        w.payloads.clone(),
                        w.weights_out.clone(),
                        actuator_names.clone(),
                    );
                    let (tol, over_cap) = (ad.align_tolerance_s, c.dropped_over_cap);
                    let (reference, samples, refs) = (c.reference, c.samples, c.refs);
                    let spawned = std::thread::Builder::new()
                        .name("leap-ros2-wrist-adapt".into())
                        .spawn(move || {
                            let mut o = solve_wrist_window(
                                &m, &mc, reference, &payloads, samples, refs, tol, &out, names_,
                            );
                            o.report["dropped_over_cap"] = json!(over_cap);
                            let _ = tx.unbounded_send(o);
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
                            s.adaptations_failed += 1;
                            report(json!({"ok": false, "mode": "wrist", "error": msg}));
                            reply(&c.requests, false, &msg);
                        }
                    }
                }
                Ev::Done(o) => {
                    let (started, requests) = match std::mem::replace(&mut state, AdaptState::Idle)
                    {
                        AdaptState::Solving { started, requests } => (started, requests),
                        _ => (Instant::now(), Vec::new()),
                    };
                    let ok = o.weights.is_some();
                    if let Some(nw) = o.weights {
                        predictor.weights = nw;
                        s.adaptations_ok += 1;
                    } else {
                        s.adaptations_failed += 1;
                    }
                    let mut doc = o.report;
                    doc["window_s"] = json!(ad.window_s);
                    doc["duration_s"] = json!(started.elapsed().as_secs_f64());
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
    info!(?s, "LEAP wrist node stopped");
    Ok(s)
}
