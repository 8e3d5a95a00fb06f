//! CDR (XCDR1, "classic" OMG CDR) encoding and decoding of the handful of standard ROS 2
//! messages LEAP needs, as rosbag2 stores them in MCAP files.
//!
//! Why by hand: the messages are few and fixed, and a generic dynamic decoder would cost a
//! schema parser and allocations per field. Layout rules followed here (the ones rmw and
//! rosbag2 use):
//! - a 4-byte encapsulation header: `00 01` little-endian (`CDR_LE`) or `00 00` big-endian
//!   (`CDR_BE`), then two option bytes that are ignored;
//! - every primitive aligned to its own size (at most 8), the offset counted from the first
//!   byte after the encapsulation header;
//! - strings as `uint32` length including the NUL terminator, the bytes, then the NUL;
//! - sequences as `uint32` element count, then the elements.
//!
//! The message structs also derive serde in the field order of their `.msg` definitions: the
//! live node (leap-ros2, whose DDS library serialises serde types as the same CDR) uses them
//! as they are, so each ROS message LEAP reads or writes is defined once, here.
//!
//! Every read checks bounds: a truncated or corrupt payload gives a [`CdrError`], never a panic,
//! and a sequence length larger than the bytes left is rejected before anything is allocated.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// What is wrong with a CDR payload; `offset` counts bytes from the start of the payload
/// (encapsulation header included), so it can be found with a hex dump of the message.
#[derive(Debug, Error, Clone, PartialEq, Eq)]
pub enum CdrError {
    #[error("payload ends at byte {len} but {need} more bytes are needed at byte {offset}")]
    Truncated {
        offset: usize,
        need: usize,
        len: usize,
    },
    #[error("payload is {len} bytes, shorter than the 4-byte CDR encapsulation header")]
    NoHeader { len: usize },
    #[error(
        "unsupported CDR encapsulation {0:#04x} {1:#04x} (expected 00 00 CDR_BE or 00 01 CDR_LE)"
    )]
    Encapsulation(u8, u8),
    #[error("string at byte {offset} has length 0 (a CDR string includes its NUL terminator)")]
    EmptyString { offset: usize },
    #[error("string at byte {offset} is not NUL-terminated or not UTF-8")]
    BadString { offset: usize },
    #[error("sequence at byte {offset} claims {count} elements but only {left} bytes are left")]
    SequenceTooLong {
        offset: usize,
        count: usize,
        left: usize,
    },
}

const HEADER_LEN: usize = 4;

/// Reads primitives from one CDR payload.
pub struct CdrReader<'a> {
    buf: &'a [u8],
    /// Absolute position in `buf` (encapsulation header included).
    pos: usize,
    big_endian: bool,
}

impl<'a> CdrReader<'a> {
    /// Checks the encapsulation header and positions the reader at the payload start.
    pub fn new(buf: &'a [u8]) -> Result<Self, CdrError> {
        if buf.len() < HEADER_LEN {
            return Err(CdrError::NoHeader { len: buf.len() });
        }
        let big_endian = match (buf[0], buf[1]) {
            (0x00, 0x00) => true,
            (0x00, 0x01) => false,
            (a, b) => return Err(CdrError::Encapsulation(a, b)),
        };
        Ok(Self {
            buf,
            pos: HEADER_LEN,
            big_endian,
        })
    }

    fn left(&self) -> usize {
        self.buf.len() - self.pos
    }

    fn align(&mut self, n: usize) -> Result<(), CdrError> {
        let rel = self.pos - HEADER_LEN;
        let pad = (n - rel % n) % n;
        self.take(pad).map(|_| ())
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], CdrError> {
        if self.left() < n {
            return Err(CdrError::Truncated {
                offset: self.pos,
                need: n,
                len: self.buf.len(),
            });
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N], CdrError> {
        self.align(N)?;
        let mut a = [0u8; N];
        a.copy_from_slice(self.take(N)?);
        Ok(a)
    }

    pub fn u32(&mut self) -> Result<u32, CdrError> {
        let a = self.array::<4>()?;
        Ok(if self.big_endian {
            u32::from_be_bytes(a)
        } else {
            u32::from_le_bytes(a)
        })
    }

    pub fn i32(&mut self) -> Result<i32, CdrError> {
        Ok(self.u32()? as i32)
    }

    pub fn f64(&mut self) -> Result<f64, CdrError> {
        let a = self.array::<8>()?;
        Ok(if self.big_endian {
            f64::from_be_bytes(a)
        } else {
            f64::from_le_bytes(a)
        })
    }

    pub fn string(&mut self) -> Result<String, CdrError> {
        let offset = self.pos;
        let len = self.u32()? as usize;
        if len == 0 {
            return Err(CdrError::EmptyString { offset });
        }
        let bytes = self.take(len)?;
        match bytes.split_last() {
            Some((0, body)) => std::str::from_utf8(body)
                .map(str::to_owned)
                .map_err(|_| CdrError::BadString { offset }),
            _ => Err(CdrError::BadString { offset }),
        }
    }

    /// Reads a sequence length and rejects it when even `min_elem_bytes` per element cannot fit.
    pub fn seq_len(&mut self, min_elem_bytes: usize) -> Result<usize, CdrError> {
        let offset = self.pos;
        let count = self.u32()? as usize;
        if count.saturating_mul(min_elem_bytes.max(1)) > self.left() {
            return Err(CdrError::SequenceTooLong {
                offset,
                count,
                left: self.left(),
            });
        }
        Ok(count)
    }

    pub fn f64_seq(&mut self) -> Result<Vec<f64>, CdrError> {
        let n = self.seq_len(8)?;
        (0..n).map(|_| self.f64()).collect()
    }
}

/// Writes one little-endian CDR payload (what rmw produces on x86 and ARM).
pub struct CdrWriter {
    buf: Vec<u8>,
}

impl Default for CdrWriter {
    fn default() -> Self {
        Self::new()
    }
}

impl CdrWriter {
    pub fn new() -> Self {
        Self {
            buf: vec![0x00, 0x01, 0x00, 0x00],
        }
    }

    fn align(&mut self, n: usize) {
        let rel = self.buf.len() - HEADER_LEN;
        let pad = (n - rel % n) % n;
        self.buf.extend(std::iter::repeat_n(0u8, pad));
    }

    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    pub fn i32(&mut self, v: i32) {
        self.u32(v as u32);
    }

    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    pub fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }

    pub fn f64_seq(&mut self, v: &[f64]) {
        self.u32(v.len() as u32);
        for &x in v {
            self.f64(x);
        }
    }

    pub fn into_bytes(self) -> Vec<u8> {
        self.buf
    }
}

/// A message type with a fixed CDR layout and a ROS 2 type name.
pub trait CdrMessage: Sized {
    /// The name rosbag2 stores as the MCAP schema name, e.g. `geometry_msgs/msg/WrenchStamped`.
    const TYPE_NAME: &'static str;
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError>;
    fn write(&self, w: &mut CdrWriter);
}

/// Decodes one whole serialized message (encapsulation header first).
pub fn decode<T: CdrMessage>(payload: &[u8]) -> Result<T, CdrError> {
    let mut r = CdrReader::new(payload)?;
    // Bytes after the message are not checked: rmw implementations pad differently, and the
    // schema name (checked by the importer) already says which type this is.
    T::read(&mut r)
}

/// Serializes one message, little-endian, with its encapsulation header.
pub fn encode<T: CdrMessage>(msg: &T) -> Vec<u8> {
    let mut w = CdrWriter::new();
    msg.write(&mut w);
    w.into_bytes()
}

/// builtin_interfaces/msg/Time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time {
    /// Nanoseconds since the epoch of the clock that stamped it.
    pub fn as_nanos(&self) -> i64 {
        self.sec as i64 * 1_000_000_000 + self.nanosec as i64
    }

    /// Splits nanoseconds the way rclcpp does (nanosec always in 0..1e9).
    pub fn from_nanos(ns: i64) -> Self {
        Self {
            sec: ns.div_euclid(1_000_000_000) as i32,
            nanosec: ns.rem_euclid(1_000_000_000) as u32,
        }
    }

    /// Seconds as `f64` (what the adaptation window pairs stamps with).
    pub fn as_secs_f64(&self) -> f64 {
        self.sec as f64 + self.nanosec as f64 * 1e-9
    }

    /// Rounded to the nearest nanosecond, split as [`Time::from_nanos`] does.
    pub fn from_secs_f64(t: f64) -> Self {
        Self::from_nanos((t * 1e9).round() as i64)
    }
}

impl CdrMessage for Time {
    const TYPE_NAME: &'static str = "builtin_interfaces/msg/Time";
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            sec: r.i32()?,
            nanosec: r.u32()?,
        })
    }
    fn write(&self, w: &mut CdrWriter) {
        w.i32(self.sec);
        w.u32(self.nanosec);
    }
}

/// std_msgs/msg/Header.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

impl CdrMessage for Header {
    const TYPE_NAME: &'static str = "std_msgs/msg/Header";
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            stamp: Time::read(r)?,
            frame_id: r.string()?,
        })
    }
    fn write(&self, w: &mut CdrWriter) {
        self.stamp.write(w);
        w.string(&self.frame_id);
    }
}

/// geometry_msgs/msg/Vector3 (also the layout of Point).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

impl Vector3 {
    pub fn to_array(self) -> [f64; 3] {
        [self.x, self.y, self.z]
    }
    pub fn from_array(a: [f64; 3]) -> Self {
        Self {
            x: a[0],
            y: a[1],
            z: a[2],
        }
    }
}

impl CdrMessage for Vector3 {
    const TYPE_NAME: &'static str = "geometry_msgs/msg/Vector3";
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            x: r.f64()?,
            y: r.f64()?,
            z: r.f64()?,
        })
    }
    fn write(&self, w: &mut CdrWriter) {
        w.f64(self.x);
        w.f64(self.y);
        w.f64(self.z);
    }
}

/// geometry_msgs/msg/Point: same layout as Vector3, a different meaning (a position).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Point(pub Vector3);

impl CdrMessage for Point {
    const TYPE_NAME: &'static str = "geometry_msgs/msg/Point";
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Vector3::read(r).map(Point)
    }
    fn write(&self, w: &mut CdrWriter) {
        self.0.write(w);
    }
}

/// geometry_msgs/msg/Quaternion, in ROS field order x, y, z, w.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

impl CdrMessage for Quaternion {
    const TYPE_NAME: &'static str = "geometry_msgs/msg/Quaternion";
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            x: r.f64()?,
            y: r.f64()?,
            z: r.f64()?,
            w: r.f64()?,
        })
    }
    fn write(&self, w: &mut CdrWriter) {
        w.f64(self.x);
        w.f64(self.y);
        w.f64(self.z);
        w.f64(self.w);
    }
}

/// geometry_msgs/msg/Pose.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose {
    pub position: Point,
    pub orientation: Quaternion,
}

impl CdrMessage for Pose {
    const TYPE_NAME: &'static str = "geometry_msgs/msg/Pose";
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            position: Point::read(r)?,
            orientation: Quaternion::read(r)?,
        })
    }
    fn write(&self, w: &mut CdrWriter) {
        self.position.write(w);
        self.orientation.write(w);
    }
}

/// geometry_msgs/msg/Transform.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Transform {
    pub translation: Vector3,
    pub rotation: Quaternion,
}

impl CdrMessage for Transform {
    const TYPE_NAME: &'static str = "geometry_msgs/msg/Transform";
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            translation: Vector3::read(r)?,
            rotation: Quaternion::read(r)?,
        })
    }
    fn write(&self, w: &mut CdrWriter) {
        self.translation.write(w);
        self.rotation.write(w);
    }
}

/// geometry_msgs/msg/TransformStamped: `child_frame_id` expressed in `header.frame_id`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TransformStamped {
    pub header: Header,
    pub child_frame_id: String,
    pub transform: Transform,
}

impl CdrMessage for TransformStamped {
    const TYPE_NAME: &'static str = "geometry_msgs/msg/TransformStamped";
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            child_frame_id: r.string()?,
            transform: Transform::read(r)?,
        })
    }
    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.string(&self.child_frame_id);
        self.transform.write(w);
    }
}

/// geometry_msgs/msg/PoseStamped.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PoseStamped {
    pub header: Header,
    pub pose: Pose,
}

impl CdrMessage for PoseStamped {
    const TYPE_NAME: &'static str = "geometry_msgs/msg/PoseStamped";
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            pose: Pose::read(r)?,
        })
    }
    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        self.pose.write(w);
    }
}

/// geometry_msgs/msg/Wrench.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Wrench {
    pub force: Vector3,
    pub torque: Vector3,
}

impl Wrench {
    /// The project's component order `[fx, fy, fz, tx, ty, tz]`.
    pub fn to_array(self) -> [f64; 6] {
        let f = self.force;
        let t = self.torque;
        [f.x, f.y, f.z, t.x, t.y, t.z]
    }
    pub fn from_array(a: [f64; 6]) -> Self {
        Self {
            force: Vector3::from_array([a[0], a[1], a[2]]),
            torque: Vector3::from_array([a[3], a[4], a[5]]),
        }
    }
}

impl CdrMessage for Wrench {
    const TYPE_NAME: &'static str = "geometry_msgs/msg/Wrench";
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            force: Vector3::read(r)?,
            torque: Vector3::read(r)?,
        })
    }
    fn write(&self, w: &mut CdrWriter) {
        self.force.write(w);
        self.torque.write(w);
    }
}

/// geometry_msgs/msg/WrenchStamped.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct WrenchStamped {
    pub header: Header,
    pub wrench: Wrench,
}

impl CdrMessage for WrenchStamped {
    const TYPE_NAME: &'static str = "geometry_msgs/msg/WrenchStamped";
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            wrench: Wrench::read(r)?,
        })
    }
    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        self.wrench.write(w);
    }
}

/// tf2_msgs/msg/TFMessage.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TfMessage {
    pub transforms: Vec<TransformStamped>,
}

impl CdrMessage for TfMessage {
    const TYPE_NAME: &'static str = "tf2_msgs/msg/TFMessage";
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        // Smallest TransformStamped: 8 (stamp) + 5 + 5 (two empty strings) + 56 (transform).
        let n = r.seq_len(74)?;
        let transforms = (0..n)
            .map(|_| TransformStamped::read(r))
            .collect::<Result<_, _>>()?;
        Ok(Self { transforms })
    }
    fn write(&self, w: &mut CdrWriter) {
        w.u32(self.transforms.len() as u32);
        for t in &self.transforms {
            t.write(w);
        }
    }
}

/// sensor_msgs/msg/JointState.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct JointState {
    pub header: Header,
    pub name: Vec<String>,
    pub position: Vec<f64>,
    pub velocity: Vec<f64>,
    pub effort: Vec<f64>,
}

impl CdrMessage for JointState {
    const TYPE_NAME: &'static str = "sensor_msgs/msg/JointState";
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let header = Header::read(r)?;
        let n = r.seq_len(5)?;
        let name = (0..n).map(|_| r.string()).collect::<Result<_, _>>()?;
        Ok(Self {
            header,
            name,
            position: r.f64_seq()?,
            velocity: r.f64_seq()?,
            effort: r.f64_seq()?,
        })
    }
    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.u32(self.name.len() as u32);
        for n in &self.name {
            w.string(n);
        }
        w.f64_seq(&self.position);
        w.f64_seq(&self.velocity);
        w.f64_seq(&self.effort);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn header(sec: i32, ns: u32, frame: &str) -> Header {
        Header {
            stamp: Time { sec, nanosec: ns },
            frame_id: frame.into(),
        }
    }

    /// Bytes of a WrenchStamped written out by hand from the XCDR1 rules, to catch an encoder
    /// and decoder that agree with each other but not with the standard.
    #[test]
    fn wrench_stamped_layout_matches_hand_encoding() {
        let msg = WrenchStamped {
            header: header(7, 9, "ab"),
            wrench: Wrench::from_array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]),
        };
        let mut expect = vec![0, 1, 0, 0];
        expect.extend(7i32.to_le_bytes());
        expect.extend(9u32.to_le_bytes());
        expect.extend(3u32.to_le_bytes());
        expect.extend(b"ab\0");
        // payload offset now 15: pad to 16 for the first float64
        expect.push(0);
        for v in 1..=6 {
            expect.extend((v as f64).to_le_bytes());
        }
        assert_eq!(encode(&msg), expect);
        assert_eq!(decode::<WrenchStamped>(&expect).unwrap(), msg);
    }

    #[test]
    fn big_endian_decodes() {
        // PoseStamped, header frame "" -> len 1, "\0"
        let mut b = vec![0, 0, 0, 0];
        b.extend(5i32.to_be_bytes());
        b.extend(6u32.to_be_bytes());
        b.extend(1u32.to_be_bytes());
        b.push(0);
        b.extend([0u8; 3]); // payload offset 13 -> 16
        for v in [0.1, 0.2, 0.3, 0.0, 0.0, 0.0, 1.0] {
            b.extend(f64::to_be_bytes(v));
        }
        let m = decode::<PoseStamped>(&b).unwrap();
        assert_eq!(m.header.stamp, Time { sec: 5, nanosec: 6 });
        assert_eq!(m.pose.position.0.to_array(), [0.1, 0.2, 0.3]);
        assert_eq!(m.pose.orientation.w, 1.0);
    }

    #[test]
    fn tf_and_joint_state_round_trip() {
        let tf = TfMessage {
            transforms: vec![
                TransformStamped {
                    header: header(1, 2, "world"),
                    child_frame_id: "hsa_top".into(),
                    transform: Transform {
                        translation: Vector3::from_array([1.0, 2.0, 3.0]),
                        rotation: Quaternion {
                            x: 0.0,
                            y: 0.6,
                            z: 0.0,
                            w: 0.8,
                        },
                    },
                },
                TransformStamped::default(),
            ],
        };
        assert_eq!(decode::<TfMessage>(&encode(&tf)).unwrap(), tf);
        let js = JointState {
            header: header(3, 4, ""),
            name: vec!["a".into(), "servo".into()],
            position: vec![0.5, -1.0],
            velocity: vec![],
            effort: vec![1.0],
        };
        assert_eq!(decode::<JointState>(&encode(&js)).unwrap(), js);
    }

    #[test]
    fn bad_encapsulation_is_an_error() {
        assert!(matches!(
            decode::<Time>(&[0, 1]),
            Err(CdrError::NoHeader { .. })
        ));
        assert!(matches!(
            decode::<Time>(&[0, 7, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]),
            Err(CdrError::Encapsulation(0, 7))
        ));
    }

    #[test]
    fn huge_sequence_count_is_rejected_before_allocating() {
        let mut b = vec![0, 1, 0, 0];
        b.extend(u32::MAX.to_le_bytes());
        assert!(matches!(
            decode::<TfMessage>(&b),
            Err(CdrError::SequenceTooLong { .. })
        ));
    }

    fn sample_tf() -> Vec<u8> {
        encode(&TfMessage {
            transforms: vec![TransformStamped {
                header: header(1, 2, "hsa_base"),
                child_frame_id: "hsa_top".into(),
                transform: Transform::default(),
            }],
        })
    }

    #[test]
    fn every_truncation_is_an_error() {
        let full = sample_tf();
        for cut in 0..full.len() {
            assert!(decode::<TfMessage>(&full[..cut]).is_err(), "cut at {cut}");
        }
        let js = encode(&JointState {
            name: vec!["servo".into()],
            position: vec![1.0],
            ..Default::default()
        });
        for cut in 0..js.len() {
            assert!(decode::<JointState>(&js[..cut]).is_err(), "cut at {cut}");
        }
    }

    proptest! {
        #[test]
        fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
            let _ = decode::<TfMessage>(&bytes);
            let _ = decode::<JointState>(&bytes);
            let _ = decode::<WrenchStamped>(&bytes);
            let _ = decode::<PoseStamped>(&bytes);
        }

        #[test]
        fn corrupted_valid_messages_never_panic(idx in 0usize..200, val in any::<u8>(), cut in 0usize..200) {
            let mut b = sample_tf();
            let i = idx % b.len();
            b[i] = val;
            b.truncate(cut.min(b.len()));
            let _ = decode::<TfMessage>(&b);
        }

        #[test]
        fn wrench_round_trips(v in proptest::array::uniform6(-1e6f64..1e6), sec in any::<i32>(), ns in 0u32..1_000_000_000, frame in "[a-z_/]{0,20}") {
            let m = WrenchStamped { header: header(sec, ns, &frame), wrench: Wrench::from_array(v) };
            prop_assert_eq!(decode::<WrenchStamped>(&encode(&m)).unwrap(), m);
        }
    }
}
