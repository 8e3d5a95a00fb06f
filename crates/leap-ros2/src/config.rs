//! Node parameters, read from a TOML file (see the crate docs for an example).
//!
//! One node serves a list of actuators so that a mechanism of several HSAs (a
//! six-HSA wrist) runs in one process: each actuator has its own pose source,
//! output topic and weights; with more than one, their wrenches are also summed
//! in a common frame using each base's fixed transform.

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
    pub actuators: Vec<ActuatorConfig>,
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
    pub fn topic_names(&self) -> Vec<(String, &str)> {
        let mut out = Vec::new();
        let a = &self.adaptation;
        if let Some(s) = &a.service {
            out.push(("adaptation.service".to_string(), s.as_str()));
        }
        if let Some(c) = &a.command_topic {
            out.push(("adaptation.command_topic".to_string(), c.as_str()));
        }
        out.push((
            "adaptation.result_topic".to_string(),
            a.result_topic.as_str(),
        ));
        if let Some(t) = &self.total {
            out.push(("total.topic".to_string(), t.topic.as_str()));
        }
        if let Some(o) = &self.online {
            out.push(("online.event_topic".to_string(), o.event_topic.as_str()));
        }
        for (i, act) in self.actuators.iter().enumerate() {
            if let PoseSource::PoseStamped { topic } = &act.pose {
                out.push((
                    format!("actuators[{i}].pose.pose_stamped.topic"),
                    topic.as_str(),
                ));
            }
            if let Some(s) = &act.servo {
                out.push((format!("actuators[{i}].servo.topic"), s.topic.as_str()));
            }
            out.push((
                format!("actuators[{i}].output_topic"),
                act.output_topic.as_str(),
            ));
            if let Some(r) = &act.reference_topic {
                out.push((format!("actuators[{i}].reference_topic"), r.as_str()));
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
            online: None,
            actuators: vec![ActuatorConfig {
                name: "hsa".into(),
                pose: PoseSource::Tf {
                    parent: parent.into(),
                    child: child.into(),
                },
                servo: None,
                output_topic: "leap/wrench".into(),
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
        let text = std::fs::read_to_string(path).map_err(|e| NodeError::Io {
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
        if let Some(o) = &self.online {
            o.validate().map_err(bad)?;
        }
        for (key, topic) in self.topic_names() {
            self.resolve(topic)
                .map_err(|e| bad(format!("{key}: {e}")))?;
        }
        if self.actuators.is_empty() {
            return Err(bad("no [[actuators]]: the node needs at least one".into()));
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
}
