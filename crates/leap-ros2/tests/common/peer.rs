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
