//! A live ROS 2 node, in pure Rust (ros2-client over RustDDS, no ROS
//! installation), that publishes LEAP wrench estimates and adapts on request.
//!
//! The node subscribes to each actuator's pose (a tf frame pair on `/tf` and
//! `/tf_static`, or a `geometry_msgs/msg/PoseStamped` topic) and optional servo
//! `sensor_msgs/msg/JointState`, and publishes one
//! `geometry_msgs/msg/WrenchStamped` per input message, stamped with the
//! input's stamp: the wrench the HSA exerts on its base, in the base frame,
//! from the adapted LEAP ensemble. With several actuators it also publishes
//! their sum in a common frame (`[total]`, each base placed by
//! `base_in_common`). Pose and wrench streams use the sensor-data QoS (best
//! effort, volatile, keep last `qos_depth`).
//!
//! Adaptation: a `std_srvs/srv/Trigger` call on `adaptation.service` (answered
//! when the window ends, with the result JSON as its message) or any
//! `std_msgs/msg/String` on `adaptation.command_topic` (empty = every actuator
//! with a `reference_topic`, or one actuator's name) opens a window of
//! `window_s` seconds. Poses and reference wrenches (the F/T sensor under the
//! base) are paired by nearest stamp within `align_tolerance_s`, solved with
//! [`leap_method::adapt()`] in a worker thread, saved atomically to `weights_out`
//! and swapped in between two messages. The result (residual RMS, condition
//! number, samples, solve time, duration) goes to `adaptation.result_topic` as
//! JSON and to the log. When the reference topic is silent for
//! `reference_timeout_s` the window is aborted and the previous weights stay;
//! NaN/inf messages are dropped and counted. Buffers are capped
//! (`max_samples`, DDS keep-last depths), so memory is bounded at any rate.
//! SIGINT/SIGTERM stop the node cleanly ([`run_node`]).
//!
//! # Wrist mode (`[wrist]`, [`wrist`])
//!
//! Instead of independent `[[actuators]]`, a `[wrist]` section serves one parallel
//! mechanism of HSAs (the paper's 6-DoF wrist) on the F/T frame under its base: the
//! platform pose (an AprilTag detection on tf, or a tf chain base -> platform) and one
//! JointState with every servo angle become each HSA's LEAP input through the mechanism
//! file (`leap-mechanism`), the per-HSA weights of `leap wrist adapt` combine the members
//! into the total base wrench, and adaptation solves `adapt_multi` against the F/T
//! sensor (`adaptation.service`) or a known payload (one Trigger service per
//! `[[wrist.payloads]]`). See `examples/wrist.toml` and docs/ros2.md.
//!
//! # Configuration (`leap ros2 --config NODE.toml`)
//!
//! ```toml
//! node_name = "leap_wrench"
//! namespace = "/"
//! domain_id = 0
//! localhost_only = false
//! qos_depth = 5
//!
//! [adaptation]
//! window_s = 30.0
//! reference_timeout_s = 1.0
//! align_tolerance_s = 0.005
//! max_samples = 20000
//! service = "leap/adapt"
//! command_topic = "leap/adapt_command"
//! result_topic = "leap/adaptation_result"
//! service_mapping = "cyclone"      # or "enhanced" (rmw_fastrtps), "basic"
//!
//! # [total]                        # with more than one actuator
//! # topic = "leap/wrench_total"
//! # frame_id = "wrist_base"
//!
//! [[actuators]]
//! name = "hsa0"
//! pose = { tf = { parent = "hsa_base", child = "hsa_top" } }
//! # pose = { pose_stamped = { topic = "/hsa/pose" } }
//! # servo = { topic = "/joint_states", joint = "servo0" }
//! output_topic = "leap/wrench"
//! frame_id = "hsa_base"
//! reference_topic = "ft_sensor/wrench"
//! pose_clock_offset_s = 0.0
//! reference_clock_offset_s = 0.0
//! # weights = "weights.json"       # initial; uniform (ensemble mean) when absent
//! weights_out = "leap_weights_hsa0.json"
//! base_in_common = { translation_m = [0.0, 0.0, 0.0], rotation_wxyz = [1.0, 0.0, 0.0, 0.0] }
//! ```
//!
//! Names resolve as rcl resolves them ([`names`]): `leap/wrench` in namespace
//! `/` is the ROS topic `/leap/wrench` and the DDS topic `rt/leap/wrench`,
//! `/x` is absolute, `~/x` private, `{node}`/`{ns}` are substituted; invalid
//! names are rejected when the configuration is loaded. The tf pose is looked
//! up through any chain of `/tf` and `/tf_static` edges ([`tf`]), composed
//! from the latest transform of each edge whenever one on the chain changes.
//! `pose_clock_offset_s`, `reference_clock_offset_s` and `servo.clock_offset_s`
//! bring each stream's stamps onto one clock; the servo angle used for a pose
//! is the newest one stamped at or before it. The Trigger service speaks
//! rmw_cyclonedds's request header by default (`adaptation.service_mapping`).
//! See docs/ros2.md for running it next to a ROS 2 system.
//!
//! # Localhost-only operation
//!
//! `localhost_only = true` restricts RustDDS to the loopback interface
//! (`DomainParticipantBuilder::with_only_networks([127.0.0.1])`): multicast is
//! joined and sent only on `lo` and only loopback locators are advertised,
//! like ROS 2's `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`. RustDDS still binds
//! its unicast sockets to the wildcard address, so this is not a firewall.
//! To guarantee that nothing leaves the machine (what the tests do), run the
//! node and its peers in a private network namespace with only loopback:
//!
//! ```sh
//! sudo unshare -n -- sh -c 'ip link set lo up && ip link set lo multicast on \
//!   && ip route add 224.0.0.0/4 dev lo && exec "$@"' sh \
//!   leap ros2 --model MODEL_DIR --config node.toml
//! ```
//!
//! Other processes join that namespace with `sudo nsenter --net=/proc/PID/ns/net CMD`.
pub mod config;
pub mod error;
pub mod frames;
pub mod msgs;
pub mod names;
pub mod netns;
pub mod node;
pub mod online;
pub mod tf;
pub mod window;
pub mod wrist;

pub use config::{
    ActuatorConfig, AdaptationConfig, FixedTransform, NodeConfig, PayloadConfig,
    PlatformPoseSource, PoseSource, ServiceMappingConfig, ServoConfig, TotalConfig, WristConfig,
    WristServoConfig,
};
pub use error::NodeError;
pub use node::{
    make_context, run_model_node, run_node, run_node_until, sensor_qos, uniform_weights,
    NodeSummary,
};
