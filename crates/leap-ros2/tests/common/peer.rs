//! The test's own DDS participant (ros2-client, loopback only) and the QoS and
//! topics the end-to-end tests use to talk to the node binary.
#![allow(dead_code)]

use ros2_client::dds::rustdds::Topic;
use ros2_client::qos::{History, QosProfile, WhenFull};
use ros2_client::{Name, NodeName, NodeOptions};

/// A plain ros2-client node named `name` in `/` on domain 0, loopback only.
pub fn tester(name: &str) -> ros2_client::dds::Node {
    let ctx = leap_ros2::make_context(0, true).unwrap();
    ctx.new_node(NodeName::new("/", name).unwrap(), NodeOptions::new())
        .unwrap()
}

/// [`tester`] with its spinner running on a thread of its own: ros2-client keeps
/// the matched counts (`Publisher::get_subscription_count`) only while the node
/// spins. Dropping the node stops the spinner; join the handle after that.
pub fn spinning_tester(name: &str) -> (ros2_client::dds::Node, std::thread::JoinHandle<()>) {
    let mut node = tester(name);
    let spinner = node.spinner().unwrap();
    let handle = std::thread::Builder::new()
        .name(format!("{name}-spinner"))
        .spawn(move || {
            if let Err(e) = futures::executor::block_on(spinner.spin()) {
                eprintln!("test node spinner stopped: {e:?}");
            }
        })
        .unwrap();
    (node, handle)
}

/// A subscription that keeps everything a test phase receives.
pub fn deep_qos() -> QosProfile {
    QosProfile::subscription_default().history(History::KeepLast { depth: 2000 })
}

/// Reliable, keep last 10: the node's service, command and result topics.
pub fn reliable_qos() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .history(History::KeepLast { depth: 10 })
}

/// The topic `n` (a fully qualified ROS name) of ROS type `ty`.
pub fn topic(node: &ros2_client::dds::Node, n: &str, ty: &str, q: &QosProfile) -> Topic {
    node.create_topic(
        &Name::parse(n).unwrap(),
        leap_ros2::names::message_type_name(ty).unwrap(),
        q,
    )
    .unwrap()
}

/// A /tf message with the one edge `hsa_base -> hsa_top` that the single-HSA tests drive.
pub fn tf_base_top(
    stamp: leap_ros2::msgs::Time,
    translation: leap_ros2::msgs::Vector3,
    rotation: leap_ros2::msgs::Quaternion,
) -> leap_ros2::msgs::TfMessage {
    use leap_ros2::msgs::{Header, TfMessage, Transform, TransformStamped};
    TfMessage {
        transforms: vec![TransformStamped {
            header: Header {
                stamp,
                frame_id: "hsa_base".into(),
            },
            child_frame_id: "hsa_top".into(),
            transform: Transform {
                translation,
                rotation,
            },
        }],
    }
}

/// [`tf_base_top`] of a pose.
pub fn tf_of_pose(
    stamp: leap_ros2::msgs::Time,
    pose: &leap_method::Pose,
) -> leap_ros2::msgs::TfMessage {
    let (translation, rotation) = leap_ros2::frames::parts_from_pose(pose);
    tf_base_top(stamp, translation, rotation)
}
