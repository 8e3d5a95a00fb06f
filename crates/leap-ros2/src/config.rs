//! Node parameters, read from a TOML file (see the crate docs for an example).
//!
//! One node serves either a list of independent actuators (each with its own pose
//! source, output topic and weights; with more than one, their wrenches are also
//! summed in a common frame using each base's fixed transform), or, with `[wrist]`,
//! one parallel mechanism whose HSAs share a base F/T frame and one set of
//! per-actuator weights ([`WristConfig`], served by [`crate::wrist`]).

use crate::error::NodeError;
use crate::names;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Everything `leap ros2` needs besides the model bundle.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NodeConfig {
    #[serde(default = "default_node_name")]
    pub node_name: String,
    /// ROS namespace of the node, e.g. "/" or "/wrist".
    #[serde(default = "default_namespace")]
    pub namespace: String,
    /// ROS_DOMAIN_ID (0..=232).
    #[serde(default)]
    pub domain_id: u16,
    /// Advertise and join multicast only on loopback (as ROS 2's
    /// ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST). See the crate docs for its limits.
    #[serde(default)]
    pub localhost_only: bool,
    /// Keep-last depth of the sensor-data subscriptions and publishers.
    #[serde(default = "default_depth")]
    pub qos_depth: usize,
    /// QoS of the published wrenches: "reliable" (the default: matched by every
    /// subscriber, including rclcpp's default reliable ones and `ros2 topic echo`)
    /// or "sensor_data" (best effort: only best-effort subscribers match).
    #[serde(default)]
    pub output_qos: OutputQos,
    #[serde(default)]
    pub adaptation: AdaptationConfig,
    /// Summed wrench of all actuators (published only with more than one).
    #[serde(default)]
    pub total: Option<TotalConfig>,
    /// Online mode (see `crate::online`): weights tracked continuously from each
    /// actuator's reference topic, damage events published.
    #[serde(default)]
    pub online: Option<crate::online::OnlineNodeConfig>,
    /// Independent HSAs, each with its own pose, output and weights. Empty in wrist mode.
    #[serde(default)]
    pub actuators: Vec<ActuatorConfig>,
    /// Wrist mode: one mechanism of several HSAs on one base F/T frame ([`crate::wrist`]).
    #[serde(default)]
    pub wrist: Option<WristConfig>,
}

/// Reliability of the wrench publishers. A reliable writer matches reliable and
/// best-effort readers alike, so it is the default; best effort saves the
/// resends on a lossy link but is invisible to reliable subscribers.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OutputQos {
    #[default]
    Reliable,
    SensorData,
}

/// How an adaptation window is requested, collected and reported.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdaptationConfig {
    /// Length of the window of (pose, reference wrench) pairs (s).
    pub window_s: f64,
    /// Abort when the reference F/T topic is silent this long during a window (s).
    pub reference_timeout_s: f64,
    /// A pose and a reference wrench are paired when their stamps differ by at most this (s).
    pub align_tolerance_s: f64,
    /// Cap on buffered samples per stream and window (memory bound at any input rate).
    pub max_samples: usize,
    /// std_srvs/srv/Trigger service that starts a window (answered when it ends).
    pub service: Option<String>,
    /// std_msgs/msg/String topic that starts a window; the data may name one actuator.
    pub command_topic: Option<String>,
    /// std_msgs/msg/String topic with one JSON result per adaptation.
    pub result_topic: String,
    /// How service requests and replies carry their request id on DDS; it must
    /// match the RMW of the calling ROS 2 nodes (see docs/ros2.md).
    pub service_mapping: ServiceMappingConfig,
}

/// The DDS request/reply mapping of the adaptation service.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ServiceMappingConfig {
    /// rmw_cyclonedds_cpp: a 16-byte header {client id (8 bytes), sequence number (i64)}
    /// before the payload. The default: Cyclone DDS is what the interop test checks.
    #[default]
    Cyclone,
    /// The "enhanced" RPC-over-DDS mapping (the request id in inline QoS; rmw_fastrtps_cpp,
    /// rmw_connextdds with RMW_CONNEXT_REQUEST_REPLY_MAPPING=extended).
    Enhanced,
    /// The "basic" RPC-over-DDS mapping (a request header in the payload).
    Basic,
}

impl Default for AdaptationConfig {
    fn default() -> Self {
        AdaptationConfig {
            window_s: 30.0,
            reference_timeout_s: 1.0,
            align_tolerance_s: 0.005,
            max_samples: 20_000,
            service: Some("leap/adapt".into()),
            command_topic: Some("leap/adapt_command".into()),
            result_topic: "leap/adaptation_result".into(),
            service_mapping: ServiceMappingConfig::default(),
        }
    }
}

/// Output of the summed wrench.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TotalConfig {
    pub topic: String,
    pub frame_id: String,
}

/// Where an actuator's top pose in its base frame comes from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum PoseSource {
    /// A transform on /tf or /tf_static from `parent` (the base) to `child` (the top);
    /// the inverse direction is also accepted and inverted.
    Tf { parent: String, child: String },
    /// geometry_msgs/msg/PoseStamped of the top in the base frame.
    PoseStamped { topic: String },
}

/// The servo angle input (for models trained with one).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServoConfig {
    /// sensor_msgs/msg/JointState topic.
    pub topic: String,
    /// Entry of `name` whose `position` (rad) is the servo angle.
    pub joint: String,
    /// Added to this stream's stamps to bring them onto the common clock (s).
    #[serde(default)]
    pub clock_offset_s: f64,
}

/// A fixed rigid transform: translation (m) and unit quaternion `[w, x, y, z]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FixedTransform {
    pub translation_m: [f64; 3],
    pub rotation_wxyz: [f64; 4],
}

impl Default for FixedTransform {
    fn default() -> Self {
        FixedTransform {
            translation_m: [0.0; 3],
            rotation_wxyz: [1.0, 0.0, 0.0, 0.0],
        }
    }
}

impl FixedTransform {
    pub fn isometry(&self) -> Isometry3<f64> {
        let [w, x, y, z] = self.rotation_wxyz;
        let t = self.translation_m;
        Isometry3::from_parts(
            Translation3::new(t[0], t[1], t[2]),
            UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
        )
    }
}

/// One HSA served by the node.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActuatorConfig {
    pub name: String,
    pub pose: PoseSource,
    #[serde(default)]
    pub servo: Option<ServoConfig>,
    /// geometry_msgs/msg/WrenchStamped output.
    pub output_topic: String,
    /// geometry_msgs/msg/WrenchStamped holding the predictive standard deviation
    /// of each output component (N, N m), published beside every output while the
    /// weights carry a posterior (from a guarded adaptation). Default:
    /// `<output_topic>_std`.
    #[serde(default)]
    pub std_topic: Option<String>,
    /// frame_id of the output (the base frame the wrench is expressed in).
    pub frame_id: String,
    /// geometry_msgs/msg/WrenchStamped reference (F/T sensor under the base) for adaptation.
    #[serde(default)]
    pub reference_topic: Option<String>,
    /// Initial ensemble weights (JSON); uniform weights (the ensemble mean) when absent.
    #[serde(default)]
    pub weights: Option<PathBuf>,
    /// Where adapted weights are saved (atomically).
    pub weights_out: PathBuf,
    /// Transform of this actuator's base in the common frame of the total.
    #[serde(default)]
    pub base_in_common: FixedTransform,
    /// Added to the pose stamps to bring them onto the common clock (s); the
    /// output wrench carries the corrected stamp.
    #[serde(default)]
    pub pose_clock_offset_s: f64,
    /// Added to the reference F/T stamps before they are paired with poses (s):
    /// for an F/T driver that stamps with its own clock or a known latency.
    #[serde(default)]
    pub reference_clock_offset_s: f64,
}

impl ActuatorConfig {
    /// The topic of the output's standard deviation: `std_topic`, else `<output_topic>_std`.
    pub fn std_topic_name(&self) -> String {
        self.std_topic
            .clone()
            .unwrap_or_else(|| format!("{}_std", self.output_topic))
    }
}

/// Wrist mode: the HSAs of one parallel mechanism (the paper's 6-DoF wrist) on one
/// F/T frame under its base. The node derives every HSA's LEAP input from the
/// platform pose and the servo angles through the mechanism file, exactly as
/// `leap wrist adapt|predict` do, and publishes the predicted total base wrench.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WristConfig {
    /// Mechanism file (TOML, crates/leap-mechanism/examples/); the paper's wrist when absent.
    #[serde(default)]
    pub mechanism: Option<PathBuf>,
    /// Where the platform pose in the base frame comes from.
    pub pose: PlatformPoseSource,
    /// The servo angles, one joint per mechanism slot.
    pub servo: WristServoConfig,
    /// geometry_msgs/msg/WrenchStamped: the predicted total wrench on the base F/T frame.
    #[serde(default = "default_wrist_output")]
    pub output_topic: String,
    /// frame_id of the outputs: the base (F/T sensor) frame of the mechanism.
    #[serde(default = "default_wrist_frame")]
    pub frame_id: String,
    /// When set, each HSA's share of the total (in the base F/T frame) is also
    /// published, on `<prefix><slot>` (e.g. `leap/wrist/hsa0` .. `hsa5`).
    #[serde(default)]
    pub actuator_topic_prefix: Option<String>,
    /// geometry_msgs/msg/WrenchStamped of the F/T sensor under the base, for adaptation.
    #[serde(default)]
    pub reference_topic: Option<String>,
    /// Initial weights: a multi-actuator weights file as `leap wrist adapt` writes it;
    /// every HSA at its ensemble mean when absent.
    #[serde(default)]
    pub weights: Option<PathBuf>,
    /// Where adapted weights are saved (atomically), in the same format.
    pub weights_out: PathBuf,
    /// Added to the pose stamps (s); the outputs carry the corrected stamp.
    #[serde(default)]
    pub pose_clock_offset_s: f64,
    /// Added to the reference F/T stamps before pairing (s).
    #[serde(default)]
    pub reference_clock_offset_s: f64,
    /// Known payloads for adaptation without an F/T sensor, each with its own Trigger service.
    #[serde(default)]
    pub payloads: Vec<PayloadConfig>,
}

/// The platform pose source of the wrist.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum PlatformPoseSource {
    /// `T_base_platform` through any chain of /tf and /tf_static edges.
    Tf { parent: String, child: String },
    /// An AprilTag detection `T_camera_tag` on tf (e.g. apriltag_ros), turned into the
    /// platform pose with the mechanism file's `camera_in_base` and `tag_in_platform`.
    Tag { camera: String, tag: String },
}

/// One sensor_msgs/msg/JointState topic carrying every servo of the mechanism.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WristServoConfig {
    pub topic: String,
    /// Joint name of each mechanism slot, in slot order (six for the paper's wrist).
    pub joints: Vec<String>,
    /// Added to this stream's stamps (s).
    #[serde(default)]
    pub clock_offset_s: f64,
}

/// A known payload the wrist can hold for adaptation (issue 7, part 4): the same
/// reference as `leap wrist adapt --reference payload.toml`, with gravity taken
/// from tf instead of time intervals.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PayloadConfig {
    /// Names the payload in requests and in the default service name.
    pub name: String,
    pub payload: leap_method::reference::PointMass,
    /// The platform's own mass; the mechanism file's platform when absent.
    #[serde(default)]
    pub platform: Option<leap_method::reference::PointMass>,
    /// Smallest spread of gravity directions over the window (rad); 0.2 when absent.
    #[serde(default)]
    pub min_orientation_change_rad: Option<f64>,
    /// A tf frame whose -z is gravity (REP 103, e.g. `world` or the arm's base):
    /// gravity in the wrist base is looked up from `wrist.frame_id` to it per sample.
    pub gravity_frame: String,
    /// std_srvs/srv/Trigger that adapts with this payload; `leap/adapt_payload/<name>` when absent.
    #[serde(default)]
    pub service: Option<String>,
}

impl PayloadConfig {
    pub fn service_name(&self) -> String {
        self.service
            .clone()
            .unwrap_or_else(|| format!("leap/adapt_payload/{}", self.name))
    }
}

impl WristConfig {
    /// The mechanism file, or the paper's wrist.
    pub fn load_mechanism(
        &self,
    ) -> Result<leap_mechanism::Mechanism, leap_mechanism::MechanismError> {
        match &self.mechanism {
            Some(p) => leap_mechanism::Mechanism::load(p),
            None => Ok(leap_mechanism::Mechanism::paper_wrist()),
        }
    }
}

fn default_wrist_output() -> String {
    "leap/wrist/wrench".into()
}
fn default_wrist_frame() -> String {
    "wrist_base".into()
}

fn default_node_name() -> String {
    "leap_wrench".into()
}
fn default_namespace() -> String {
    "/".into()
}
fn default_depth() -> usize {
    5
}

impl NodeConfig {
    /// The fully qualified ROS name of `name` for this node (see [`names`]).
    pub fn resolve(&self, name: &str) -> Result<String, names::NameError> {
        names::expand_topic_name(name, &self.node_name, &self.namespace)
    }

    /// Every topic and service name of the configuration, with its TOML key.
    pub fn topic_names(&self) -> Vec<(String, String)> {
        let mut out: Vec<(String, String)> = Vec::new();
        let mut add = |k: String, v: &str| out.push((k, v.to_string()));
        let a = &self.adaptation;
        if let Some(s) = &a.service {
            add("adaptation.service".into(), s);
        }
        if let Some(c) = &a.command_topic {
            add("adaptation.command_topic".into(), c);
        }
        add("adaptation.result_topic".into(), &a.result_topic);
        if let Some(t) = &self.total {
            add("total.topic".into(), &t.topic);
        }
        if let Some(o) = &self.online {
            add("online.event_topic".into(), &o.event_topic);
        }
        for (i, act) in self.actuators.iter().enumerate() {
            if let PoseSource::PoseStamped { topic } = &act.pose {
                add(format!("actuators[{i}].pose.pose_stamped.topic"), topic);
            }
            if let Some(s) = &act.servo {
                add(format!("actuators[{i}].servo.topic"), &s.topic);
            }
            add(format!("actuators[{i}].output_topic"), &act.output_topic);
            if let Some(t) = &act.std_topic {
                add(format!("actuators[{i}].std_topic"), t);
            }
            if let Some(r) = &act.reference_topic {
                add(format!("actuators[{i}].reference_topic"), r);
            }
        }
        if let Some(w) = &self.wrist {
            add("wrist.servo.topic".into(), &w.servo.topic);
            add("wrist.output_topic".into(), &w.output_topic);
            if let Some(p) = &w.actuator_topic_prefix {
                add("wrist.actuator_topic_prefix".into(), &format!("{p}0"));
            }
            if let Some(r) = &w.reference_topic {
                add("wrist.reference_topic".into(), r);
            }
            for (k, p) in w.payloads.iter().enumerate() {
                add(format!("wrist.payloads[{k}].service"), &p.service_name());
            }
        }
        out
    }

    /// A single-HSA configuration from a tf frame pair: what `leap ros2` uses without `--config`.
    pub fn single_tf(parent: &str, child: &str) -> NodeConfig {
        NodeConfig {
            node_name: default_node_name(),
            namespace: default_namespace(),
            domain_id: 0,
            localhost_only: false,
            qos_depth: default_depth(),
            output_qos: OutputQos::default(),
            adaptation: AdaptationConfig::default(),
            total: None,
            wrist: None,
            online: None,
            actuators: vec![ActuatorConfig {
                name: "hsa".into(),
                pose: PoseSource::Tf {
                    parent: parent.into(),
                    child: child.into(),
                },
                servo: None,
                output_topic: "leap/wrench".into(),
                std_topic: None,
                frame_id: parent.into(),
                reference_topic: Some("ft_sensor/wrench".into()),
                weights: None,
                weights_out: PathBuf::from("leap_weights.json"),
                base_in_common: FixedTransform::default(),
                pose_clock_offset_s: 0.0,
                reference_clock_offset_s: 0.0,
            }],
        }
    }

    pub fn from_toml_str(text: &str, origin: &Path) -> Result<NodeConfig, NodeError> {
        let cfg: NodeConfig = toml::from_str(text).map_err(|e| NodeError::Config {
            path: origin.to_path_buf(),
            msg: e.to_string(),
        })?;
        cfg.validate(origin)?;
        Ok(cfg)
    }

    /// Reads and checks a node TOML file.
    pub fn load(path: &Path) -> Result<NodeConfig, NodeError> {
        let text = leap_data::read_text_capped(path, 16 << 20).map_err(|e| NodeError::Io {
            path: path.to_path_buf(),
            source: e,
        })?;
        NodeConfig::from_toml_str(&text, path)
    }

    /// Rejects values that would fail later, in the middle of a run.
    pub fn validate(&self, origin: &Path) -> Result<(), NodeError> {
        let bad = |msg: String| NodeError::Config {
            path: origin.to_path_buf(),
            msg,
        };
        names::validate_node_name(&self.node_name).map_err(|e| bad(format!("node_name: {e}")))?;
        names::validate_namespace(&self.namespace).map_err(|e| bad(format!("namespace: {e}")))?;
        match (&self.wrist, self.actuators.is_empty()) {
            (None, true) => {
                return Err(bad(
                    "no [[actuators]] and no [wrist]: the node needs at least one actuator".into(),
                ))
            }
            (Some(_), false) => {
                return Err(bad("[wrist] and [[actuators]] together: the wrist mode serves one mechanism; remove one of them".into()))
            }
            (Some(_), true) if self.total.is_some() => {
                return Err(bad("[total] is for [[actuators]]: in wrist mode the total base wrench goes to wrist.output_topic".into()))
            }
            (Some(w), true) => validate_wrist(w, &bad)?,
            (None, false) => {}
        }
        if let Some(o) = &self.online {
            o.validate().map_err(bad)?;
        }
        for (key, topic) in self.topic_names() {
            self.resolve(&topic)
                .map_err(|e| bad(format!("{key}: {e}")))?;
        }
        if self.domain_id > 232 {
            return Err(bad(format!(
                "domain_id = {}: ROS 2 domain ids are 0..=232",
                self.domain_id
            )));
        }
        if self.qos_depth < 1 {
            return Err(bad(format!("qos_depth = {}: must be >= 1", self.qos_depth)));
        }
        let a = &self.adaptation;
        for (name, v) in [
            ("window_s", a.window_s),
            ("reference_timeout_s", a.reference_timeout_s),
            ("align_tolerance_s", a.align_tolerance_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(format!(
                    "adaptation.{name} = {v}: must be a positive number of seconds"
                )));
            }
        }
        if a.max_samples < 2 {
            return Err(bad(format!(
                "adaptation.max_samples = {}: must be >= 2",
                a.max_samples
            )));
        }
        let mut names = std::collections::BTreeSet::new();
        for (i, act) in self.actuators.iter().enumerate() {
            if !names.insert(act.name.as_str()) {
                return Err(bad(format!(
                    "actuators[{i}].name '{}' is used twice",
                    act.name
                )));
            }
            let q = act.base_in_common.rotation_wxyz;
            let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
            if !(n.is_finite() && (n - 1.0).abs() < 1e-3)
                || act
                    .base_in_common
                    .translation_m
                    .iter()
                    .any(|v| !v.is_finite())
            {
                return Err(bad(format!("actuators[{i}] ('{}').base_in_common: rotation_wxyz {q:?} must be a unit quaternion and the translation finite", act.name)));
            }
            for (key, v) in [
                ("pose_clock_offset_s", act.pose_clock_offset_s),
                ("reference_clock_offset_s", act.reference_clock_offset_s),
                (
                    "servo.clock_offset_s",
                    act.servo.as_ref().map_or(0.0, |s| s.clock_offset_s),
                ),
            ] {
                if !v.is_finite() {
                    return Err(bad(format!(
                        "actuators[{i}] ('{}').{key} = {v}: must be a finite number of seconds",
                        act.name
                    )));
                }
            }
            if let PoseSource::Tf { parent, child } = &act.pose {
                if parent.is_empty() || child.is_empty() || parent == child {
                    return Err(bad(format!("actuators[{i}] ('{}').pose.tf: parent '{parent}' and child '{child}' must be two different frames", act.name)));
                }
            }
        }
        Ok(())
    }
}

/// The wrist section: the mechanism loads, one joint per slot, sane frames and payloads.
fn validate_wrist(w: &WristConfig, bad: &dyn Fn(String) -> NodeError) -> Result<(), NodeError> {
    let m = w.load_mechanism().map_err(|e| {
        bad(match &w.mechanism {
            Some(_) => format!("wrist.mechanism: {e}"),
            None => format!("wrist.mechanism (the paper's wrist): {e}"),
        })
    })?;
    let slots = m.actuator_count();
    let j = &w.servo.joints;
    if j.len() != slots {
        return Err(bad(format!(
            "wrist.servo.joints: {} joint names, but the mechanism '{}' has {slots} HSA slots (one joint per slot, in slot order)",
            j.len(),
            m.name()
        )));
    }
    let mut seen = std::collections::BTreeSet::new();
    for (k, n) in j.iter().enumerate() {
        if n.is_empty() || !seen.insert(n.as_str()) {
            return Err(bad(format!(
                "wrist.servo.joints[{k}] '{n}': joint names must be non-empty and distinct"
            )));
        }
    }
    let (key, a, b) = match &w.pose {
        PlatformPoseSource::Tf { parent, child } => ("wrist.pose.tf", parent, child),
        PlatformPoseSource::Tag { camera, tag } => ("wrist.pose.tag", camera, tag),
    };
    if a.is_empty() || b.is_empty() || a == b {
        return Err(bad(format!(
            "{key}: '{a}' and '{b}' must be two different frames"
        )));
    }
    if w.frame_id.is_empty() {
        return Err(bad("wrist.frame_id: the base F/T frame needs a name".into()));
    }
    for (key, v) in [
        ("pose_clock_offset_s", w.pose_clock_offset_s),
        ("reference_clock_offset_s", w.reference_clock_offset_s),
        ("servo.clock_offset_s", w.servo.clock_offset_s),
    ] {
        if !v.is_finite() {
            return Err(bad(format!(
                "wrist.{key} = {v}: must be a finite number of seconds"
            )));
        }
    }
    let mut names = std::collections::BTreeSet::new();
    for (k, p) in w.payloads.iter().enumerate() {
        let key = format!("wrist.payloads[{k}]");
        let ok_name = p
            .name
            .chars()
            .next()
            .is_some_and(|c| c.is_ascii_alphabetic())
            && p.name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_')
            && !p.name.contains("__");
        if !ok_name {
            return Err(bad(format!(
                "{key}.name '{}': letters, digits and single '_', starting with a letter (it becomes part of a service name)",
                p.name
            )));
        }
        if !names.insert(p.name.as_str()) {
            return Err(bad(format!("{key}.name '{}' is used twice", p.name)));
        }
        payload_reference(p, &m)
            .validate(&format!("{key} ('{}')", p.name))
            .map_err(|e| bad(e.to_string()))?;
        if p.gravity_frame.is_empty() {
            return Err(bad(format!(
                "{key} ('{}').gravity_frame: name the tf frame whose -z is gravity",
                p.name
            )));
        }
    }
    Ok(())
}

/// The reference of a configured payload, as `leap wrist adapt --reference` builds it:
/// the payload plus the platform (the mechanism file's when not given).
pub fn payload_reference(
    p: &PayloadConfig,
    m: &leap_mechanism::Mechanism,
) -> leap_method::reference::PayloadReference {
    let c = m.platform_com_m();
    leap_method::reference::PayloadReference {
        payload: p.payload.clone(),
        platform: p
            .platform
            .clone()
            .unwrap_or(leap_method::reference::PointMass {
                mass_kg: m.platform_mass_kg(),
                com_in_platform_m: [c.x, c.y, c.z],
            }),
        min_orientation_change_rad: p.min_orientation_change_rad.unwrap_or(0.2),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn example_config_parses_and_validates() {
        let text = include_str!("../examples/node.toml");
        let cfg = NodeConfig::from_toml_str(text, Path::new("examples/node.toml")).unwrap();
        assert_eq!(cfg.actuators.len(), 1);
        assert_eq!(
            cfg.actuators[0].pose,
            PoseSource::Tf {
                parent: "hsa_base".into(),
                child: "hsa_top".into()
            }
        );
        assert_eq!(cfg.adaptation.window_s, 30.0);
    }

    #[test]
    fn pose_stamped_source_and_defaults() {
        let text = r#"
            [[actuators]]
            name = "a"
            pose = { pose_stamped = { topic = "/hsa/pose" } }
            output_topic = "/w"
            frame_id = "base"
            weights_out = "w.json"
        "#;
        let cfg = NodeConfig::from_toml_str(text, Path::new("t.toml")).unwrap();
        assert_eq!(
            cfg.actuators[0].pose,
            PoseSource::PoseStamped {
                topic: "/hsa/pose".into()
            }
        );
        assert_eq!(cfg.qos_depth, 5);
        assert!(!cfg.localhost_only);
    }

    #[test]
    fn errors_name_the_file_and_the_value() {
        let text = "domain_id = 300\n[[actuators]]\nname='a'\npose={tf={parent='b',child='t'}}\noutput_topic='/w'\nframe_id='b'\nweights_out='w.json'\n";
        let e = NodeConfig::from_toml_str(text, Path::new("node.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("node.toml") && e.contains("300"), "{e}");
        let e = NodeConfig::from_toml_str("actuators = []", Path::new("x.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("at least one"), "{e}");
        let e = NodeConfig::from_toml_str("nonsense = 1\nactuators = []", Path::new("y.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("y.toml") && e.contains("nonsense"), "{e}");
    }

    fn one(extra_top: &str, extra_act: &str) -> String {
        format!("{extra_top}\n[[actuators]]\nname='a'\npose={{tf={{parent='b',child='t'}}}}\noutput_topic='leap/wrench'\nframe_id='b'\nweights_out='w.json'\n{extra_act}\n")
    }

    #[test]
    fn names_resolve_and_bad_names_name_their_key() {
        let cfg =
            NodeConfig::from_toml_str(&one("namespace = '/ns1'", ""), Path::new("n.toml")).unwrap();
        assert_eq!(cfg.resolve("leap/wrench").unwrap(), "/ns1/leap/wrench");
        assert_eq!(cfg.resolve("~/x").unwrap(), "/ns1/leap_wrench/x");
        assert_eq!(
            cfg.adaptation.service_mapping,
            ServiceMappingConfig::Cyclone
        );
        for (top, act, key) in [
            (
                "",
                "reference_topic = 'ft//wrench'",
                "actuators[0].reference_topic",
            ),
            ("namespace = 'ns1'", "", "namespace"),
            ("namespace = '/ns1/'", "", "namespace"),
            ("node_name = '1node'", "", "node_name"),
            (
                "[adaptation]\nservice = 'leap/8adapt'",
                "",
                "adaptation.service",
            ),
        ] {
            let e = NodeConfig::from_toml_str(&one(top, act), Path::new("n.toml"))
                .unwrap_err()
                .to_string();
            assert!(e.contains("n.toml") && e.contains(key), "{key}: {e}");
        }
        let e = NodeConfig::from_toml_str(
            &one("[adaptation]\nservice_mapping = 'fast'", ""),
            Path::new("n.toml"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("fast"), "{e}");
    }

    #[test]
    fn clock_offsets_parse_and_must_be_finite() {
        let cfg = NodeConfig::from_toml_str(
            &one(
                "",
                "pose_clock_offset_s = 0.25\nreference_clock_offset_s = -0.04\nservo = { topic = '/joint_states', joint = 's', clock_offset_s = 0.1 }",
            ),
            Path::new("n.toml"),
        )
        .unwrap();
        let a = &cfg.actuators[0];
        assert_eq!(a.pose_clock_offset_s, 0.25);
        assert_eq!(a.reference_clock_offset_s, -0.04);
        assert_eq!(a.servo.as_ref().unwrap().clock_offset_s, 0.1);
        let e = NodeConfig::from_toml_str(
            &one("", "reference_clock_offset_s = nan"),
            Path::new("n.toml"),
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("reference_clock_offset_s") && e.contains("NaN"),
            "{e}"
        );
    }

    #[test]
    fn wrist_example_parses_with_the_paper_wrist() {
        let text = include_str!("../examples/wrist.toml");
        let cfg = NodeConfig::from_toml_str(text, Path::new("examples/wrist.toml")).unwrap();
        assert!(cfg.actuators.is_empty());
        let w = cfg.wrist.as_ref().unwrap();
        assert_eq!(w.servo.joints.len(), 6);
        assert_eq!(
            w.pose,
            PlatformPoseSource::Tag {
                camera: "wrist_camera".into(),
                tag: "wrist_tag".into()
            }
        );
        assert_eq!(w.load_mechanism().unwrap().actuator_count(), 6);
        assert_eq!(w.payloads[0].service_name(), "leap/adapt_payload/mass_200g");
        assert_eq!(
            cfg.resolve(&w.payloads[0].service_name()).unwrap(),
            "/leap/adapt_payload/mass_200g"
        );
        // The platform defaults to the mechanism file's, as `leap wrist adapt --reference`.
        let m = w.load_mechanism().unwrap();
        let r = payload_reference(&w.payloads[0], &m);
        assert_eq!(r.platform.mass_kg, m.platform_mass_kg());
        assert_eq!(r.min_orientation_change_rad, 0.2);
    }

    fn wrist(extra_wrist: &str, joints: &str, extra_top: &str) -> String {
        format!(
            "{extra_top}\n[wrist]\npose = {{ tf = {{ parent = 'wrist_base', child = 'wrist_platform' }} }}\nservo = {{ topic = '/joint_states', joints = [{joints}] }}\nweights_out = 'w.json'\n{extra_wrist}\n"
        )
    }
    const SIX: &str = "'a','b','c','d','e','f'";

    #[test]
    fn bad_wrist_configs_name_the_field() {
        let ok = NodeConfig::from_toml_str(&wrist("", SIX, ""), Path::new("w.toml")).unwrap();
        assert_eq!(ok.wrist.unwrap().output_topic, "leap/wrist/wrench");
        let payload = "[[wrist.payloads]]\nname = 'm1'\npayload = { mass_kg = 0.2, com_in_platform_m = [0.0, 0.0, 0.03] }\ngravity_frame = 'world'";
        assert!(NodeConfig::from_toml_str(&wrist(payload, SIX, ""), Path::new("w.toml")).is_ok());
        for (w, joints, top, needles) in [
            (
                "mechanism = '/nonexistent/wrist.toml'",
                SIX,
                "",
                vec!["wrist.mechanism", "/nonexistent/wrist.toml"],
            ),
            (
                "",
                "'a','b','c','d','e'",
                "",
                vec!["wrist.servo.joints", "5 joint names", "6 HSA slots"],
            ),
            (
                "",
                "'a','b','c','d','e','a'",
                "",
                vec!["wrist.servo.joints[5]", "distinct"],
            ),
            (
                &payload.replace("0.2", "0.0"),
                SIX,
                "",
                vec!["wrist.payloads[0] ('m1')", "payload.mass_kg"],
            ),
            (
                &payload.replace("'m1'", "'2kg'"),
                SIX,
                "",
                vec!["wrist.payloads[0].name", "2kg"],
            ),
            (
                &payload.replace("'world'", "''"),
                SIX,
                "",
                vec!["gravity_frame"],
            ),
            (
                &format!("{payload}\n{payload}"),
                SIX,
                "",
                vec!["wrist.payloads[1].name 'm1' is used twice"],
            ),
            (
                "pose_clock_offset_s = inf",
                SIX,
                "",
                vec!["wrist.pose_clock_offset_s"],
            ),
            (
                "output_topic = 'leap//w'",
                SIX,
                "",
                vec!["wrist.output_topic"],
            ),
            (
                "",
                SIX,
                "[[actuators]]\nname='a'\npose={tf={parent='b',child='t'}}\noutput_topic='/w'\nframe_id='b'\nweights_out='w.json'",
                vec!["[wrist] and [[actuators]]"],
            ),
        ] {
            let e = NodeConfig::from_toml_str(&wrist(w, joints, top), Path::new("w.toml"))
                .unwrap_err()
                .to_string();
            for n in &needles {
                assert!(e.contains("w.toml") && e.contains(n), "{n}: {e}");
            }
        }
        // A mechanism file with an impossible geometry: the mechanism's own error, under the key.
        let dir = tempfile::tempdir().unwrap();
        let bad = dir.path().join("bad.toml");
        let text = leap_mechanism::Mechanism::paper_wrist()
            .to_toml_string()
            .replace("r_upper_m = 0.029", "r_upper_m = -0.029");
        std::fs::write(&bad, text).unwrap();
        let e = NodeConfig::from_toml_str(
            &wrist(&format!("mechanism = '{}'", bad.display()), SIX, ""),
            Path::new("w.toml"),
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("wrist.mechanism") && e.contains("r_upper_m"),
            "{e}"
        );
    }
}
