//! The standard ROS 2 message types the node reads and writes.
//!
//! They are leap-bag's CDR structs ([`leap_bag::cdr`]), re-exported: the same
//! definition decodes rosbag2 payloads there and is serialised by RustDDS (serde
//! in `.msg` field order, which is the CDR layout) here, so the two crates
//! cannot drift apart. Only the service types, which bags never hold, are
//! declared here. The test below checks that serde's CDR equals leap-bag's
//! hand-written encoder byte for byte.

use serde::{Deserialize, Serialize};

pub use leap_bag::cdr::{
    CdrMessage, Header, JointState, Point, Pose, PoseStamped, Quaternion, TfMessage, Time,
    Transform, TransformStamped, Vector3, Wrench, WrenchStamped,
};

/// std_srvs/srv/Trigger request. An empty IDL struct carries one dummy byte on
/// the wire (what rosidl generates), so it is declared here.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TriggerRequest {
    pub structure_needs_at_least_one_member: u8,
}

/// std_srvs/srv/Trigger response.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TriggerResponse {
    pub success: bool,
    pub message: String,
}

impl ros2_client::Message for TriggerRequest {}
impl ros2_client::Message for TriggerResponse {}

/// ROS type names (`package/msg/Type`), for topic creation; see [`crate::names`].
pub mod type_names {
    use super::CdrMessage;
    pub const TF_MESSAGE: &str = super::TfMessage::TYPE_NAME;
    pub const POSE_STAMPED: &str = super::PoseStamped::TYPE_NAME;
    pub const WRENCH_STAMPED: &str = super::WrenchStamped::TYPE_NAME;
    pub const JOINT_STATE: &str = super::JointState::TYPE_NAME;
    pub const STRING: &str = "std_msgs/msg/String";
    pub const TRIGGER: &str = "std_srvs/srv/Trigger";
}

#[cfg(test)]
mod tests {
    use super::*;
    use byteorder::LittleEndian;
    use ros2_client::dds::rustdds::cdr_encoding;

    fn header(frame: &str) -> Header {
        Header {
            stamp: Time {
                sec: 1_765_000_000,
                nanosec: 123_456_789,
            },
            frame_id: frame.into(),
        }
    }

    /// serde's CDR (what RustDDS sends) after leap-bag's 4-byte encapsulation header.
    fn same_bytes<
        T: CdrMessage + Serialize + serde::de::DeserializeOwned + PartialEq + std::fmt::Debug,
    >(
        m: &T,
    ) {
        let hand = leap_bag::cdr::encode(m);
        let serde = cdr_encoding::to_vec::<T, LittleEndian>(m).unwrap();
        assert_eq!(&hand[4..], &serde[..], "{}", T::TYPE_NAME);
        let (back, _) = cdr_encoding::from_bytes::<T, LittleEndian>(&hand[4..]).unwrap();
        assert_eq!(&back, m);
    }

    #[test]
    fn serde_cdr_equals_leap_bag_encoding() {
        let tr = TransformStamped {
            header: header("hsa_base"),
            child_frame_id: "mid".into(),
            transform: Transform {
                translation: Vector3::from_array([0.01, -0.02, 0.1]),
                rotation: Quaternion {
                    x: 0.1,
                    y: 0.2,
                    z: 0.3,
                    w: 0.927,
                },
            },
        };
        same_bytes(&TfMessage {
            transforms: vec![tr.clone(), tr],
        });
        same_bytes(&WrenchStamped {
            header: header("ft"),
            wrench: Wrench::from_array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]),
        });
        same_bytes(&PoseStamped {
            header: header("b"),
            pose: Pose {
                position: Point(Vector3::from_array([1.0, 2.0, 3.0])),
                orientation: Quaternion::default(),
            },
        });
        same_bytes(&JointState {
            header: header(""),
            name: vec!["servo0".into(), "s1".into()],
            position: vec![0.5, 0.25],
            velocity: vec![],
            effort: vec![1.0],
        });
    }

    #[test]
    fn time_round_trips_through_seconds() {
        let t = Time {
            sec: 12,
            nanosec: 345_678_901,
        };
        let back = Time::from_secs_f64(t.as_secs_f64());
        assert_eq!(back.sec, 12);
        assert!((back.nanosec as i64 - 345_678_901).abs() <= 1);
    }
}
