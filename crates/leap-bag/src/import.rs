//! `leap import`: a ROS 2 bag (MCAP storage) to LEAP dataset rows.
//!
//! The bag's topics are mapped by TOPICS.toml ([`crate::config`]): the pose of the HSA top in
//! its base comes from a tf frame pair (looked up through any chain of `/tf` and `/tf_static`
//! edges, as tf2 would) or from a PoseStamped topic; the wrench from a WrenchStamped topic; the
//! optional servo angle from one joint of a JointState topic. Topics are recognised by channel
//! topic name and checked against the channel's schema name (ros2msg), so a mapped topic of the
//! wrong type is an error that names it rather than a stream of decode failures.
//!
//! Messages that cannot be used are skipped and counted by reason (CDR decode failure,
//! non-finite values, quaternion far from unit norm, joint missing): a real bag has a few, and
//! the [`ImportReport`] says how many and why. The streams are then resampled onto the common
//! grid by [`crate::align`], which splits the output at gaps and reports them.

use std::collections::{BTreeMap, HashMap};
use std::fmt;
use std::path::{Path, PathBuf};

use leap_data::{create_writer, Format, MemorySink, Row, RowSink, Segment};
use nalgebra::{Isometry3, Quaternion as NaQuaternion, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};

use crate::align::{align, AlignInput, Gap, PoseFactor, Series, StreamStats};
use crate::cdr::{
    self, CdrMessage, JointState, PoseStamped, TfMessage, TransformStamped, WrenchStamped,
};
use crate::config::{PoseSource, StampSource, TopicsConfig};
use crate::error::BagError;
use crate::mcap_read::{read_messages, read_messages_from_bytes, ChannelInfo, ReadSummary};

/// How far a quaternion's norm may be from 1 before the message is rejected as corrupt rather
/// than renormalised (mocap and tf publishers leave rounding of order 1e-6).
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-2;

/// What a mapped topic is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TopicRole {
    Tf,
    TfStatic,
    Pose,
    Wrench,
    Servo,
}

impl TopicRole {
    fn name(self) -> &'static str {
        match self {
            TopicRole::Tf => "pose tf",
            TopicRole::TfStatic => "pose tf_static",
            TopicRole::Pose => "pose",
            TopicRole::Wrench => "wrench",
            TopicRole::Servo => "servo",
        }
    }

    fn accepted_types(self) -> &'static [&'static str] {
        match self {
            TopicRole::Tf | TopicRole::TfStatic => &[TfMessage::TYPE_NAME],
            TopicRole::Pose => &[PoseStamped::TYPE_NAME, TransformStamped::TYPE_NAME],
            TopicRole::Wrench => &[WrenchStamped::TYPE_NAME],
            TopicRole::Servo => &[JointState::TYPE_NAME],
        }
    }
}

/// Accepts `pkg/msg/Type` and the older `pkg/Type` spelling some writers use.
fn type_matches(schema_name: &str, full: &str) -> bool {
    schema_name == full || schema_name == full.replace("/msg/", "/")
}

/// Counts for one mapped topic.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct TopicReport {
    pub topic: String,
    pub role: Option<TopicRole>,
    pub type_name: String,
    pub messages: u64,
    /// Samples taken from the topic (a TFMessage can carry several transforms).
    pub samples: u64,
    /// Skipped messages or transforms by reason.
    pub skipped: BTreeMap<String, u64>,
    /// The first decode error seen, verbatim, to find the bad bytes.
    pub first_decode_error: Option<String>,
    /// header.frame_id values seen on the topic.
    pub frame_ids: Vec<String>,
}

impl TopicReport {
    fn skip(&mut self, reason: &str) {
        *self.skipped.entry(reason.to_string()).or_default() += 1;
    }
}

/// One contiguous output run.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct RunSpan {
    pub from_s: f64,
    pub to_s: f64,
    pub rows: u64,
}

/// Everything `leap import` prints: what was read, what was skipped and why, where the gaps are.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct ImportReport {
    pub bag: PathBuf,
    pub read: ReadSummary,
    pub topics: Vec<TopicReport>,
    /// Topics in the bag that TOPICS.toml does not map: (topic, type, messages).
    pub unmapped_topics: Vec<(String, String, u64)>,
    pub streams: Vec<StreamStats>,
    pub gaps: Vec<Gap>,
    pub runs: Vec<RunSpan>,
    pub rows: u64,
    pub grid_hz: f64,
    pub stamps: Option<StampSource>,
    /// Time on the bag's clock (ns since its epoch, after clock offsets) of output `t_s = 0`.
    pub t0_ns: i64,
    pub grid_instants_in_gaps: u64,
    pub short_runs_dropped: u64,
    pub wrench_frame_note: Option<String>,
    pub warnings: Vec<String>,
}

impl ImportReport {
    /// Seconds of output covered by rows.
    pub fn duration_s(&self) -> f64 {
        self.runs.iter().map(|r| r.to_s - r.from_s).sum()
    }
}

impl fmt::Display for ImportReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "bag {}", self.bag.display())?;
        let r = &self.read;
        if r.complete {
            writeln!(
                f,
                "  read: complete, {} messages, {} bytes",
                r.messages, r.file_bytes
            )?;
        } else if let Some(why) = &r.stopped_by {
            writeln!(
                f,
                "  read: INCOMPLETE, recovered {} messages from the first {} of {} bytes; stopped: {}",
                r.messages, r.bytes_read, r.file_bytes, why
            )?;
        } else {
            writeln!(
                f,
                "  read: DAMAGED, recovered {} messages of {} bytes, {} bytes skipped",
                r.messages,
                r.file_bytes,
                r.skipped_bytes()
            )?;
        }
        for s in &r.skipped {
            writeln!(
                f,
                "  skipped {} bytes at byte {}: {}",
                s.bytes, s.offset, s.reason
            )?;
        }
        if r.messages_on_unknown_channels > 0 {
            writeln!(
                f,
                "  {} messages on undeclared channels skipped",
                r.messages_on_unknown_channels
            )?;
        }
        for t in &self.topics {
            write!(
                f,
                "  {} [{}] {}: {} messages, {} samples",
                t.topic,
                t.role.map_or("?", |r| r.name()),
                t.type_name,
                t.messages,
                t.samples
            )?;
            for (reason, n) in &t.skipped {
                write!(f, "; skipped {n} ({reason})")?;
            }
            writeln!(f)?;
            if let Some(e) = &t.first_decode_error {
                writeln!(f, "    first decode error: {e}")?;
            }
        }
        for (topic, ty, n) in &self.unmapped_topics {
            writeln!(f, "  unmapped {topic} ({ty}): {n} messages")?;
        }
        for s in &self.streams {
            write!(
                f,
                "  stream {}: {} samples, median period {:.2} ms, max gap {:.2} ms",
                s.name,
                s.samples,
                s.median_period_s * 1e3,
                s.max_gap_s * 1e3
            )?;
            if s.out_of_order > 0 {
                write!(f, ", {} out of order", s.out_of_order)?;
            }
            if s.dropped_out_of_order > 0 {
                write!(f, " ({} dropped)", s.dropped_out_of_order)?;
            }
            if s.duplicate_stamps > 0 {
                write!(f, ", {} duplicate stamps dropped", s.duplicate_stamps)?;
            }
            writeln!(f)?;
        }
        for g in &self.gaps {
            writeln!(
                f,
                "  GAP in {}: no samples from {:.4} s to {:.4} s ({:.1} ms); output split",
                g.stream,
                g.from_s,
                g.to_s,
                (g.to_s - g.from_s) * 1e3
            )?;
        }
        writeln!(
            f,
            "  output: {} rows at {} Hz in {} run(s), {:.3} s; t_s = 0 at {} ns ({:?} stamps)",
            self.rows,
            self.grid_hz,
            self.runs.len(),
            self.duration_s(),
            self.t0_ns,
            self.stamps.unwrap_or_default()
        )?;
        if self.short_runs_dropped > 0 {
            writeln!(
                f,
                "  {} runs too short to keep were dropped",
                self.short_runs_dropped
            )?;
        }
        for w in &self.warnings {
            writeln!(f, "  warning: {w}")?;
        }
        Ok(())
    }
}

/// Decoded streams of one bag, before alignment.
struct Collected {
    report_topics: HashMap<String, TopicReport>,
    unmapped: BTreeMap<String, (String, u64)>,
    /// tf edges (parent, child) -> samples; static edges keep their samples too.
    tf_dynamic: HashMap<(String, String), Series<Isometry3<f64>>>,
    tf_static: HashMap<(String, String), Isometry3<f64>>,
    pose: Series<Isometry3<f64>>,
    wrench: Series<[f64; 6]>,
    servo: Series<f64>,
    servo_names_seen: Vec<String>,
}

fn pose_from_ros(t: [f64; 3], q: &cdr::Quaternion) -> Result<Isometry3<f64>, &'static str> {
    let v = [t[0], t[1], t[2], q.w, q.x, q.y, q.z];
    if v.iter().any(|x| !x.is_finite()) {
        return Err("non-finite value");
    }
    let raw = NaQuaternion::new(q.w, q.x, q.y, q.z);
    if (raw.norm() - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
        return Err("quaternion norm far from 1");
    }
    Ok(Isometry3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        UnitQuaternion::from_quaternion(raw),
    ))
}

fn frame(s: &str) -> String {
    s.trim_start_matches('/').to_string()
}

fn list<I: IntoIterator<Item = S>, S: AsRef<str>>(items: I) -> String {
    let v: Vec<String> = items.into_iter().map(|s| s.as_ref().to_string()).collect();
    if v.is_empty() {
        "none".into()
    } else {
        v.join(", ")
    }
}

/// `bytes`: the bag's content when it is already in memory; `bag` then only names it.
fn collect(
    bag: &Path,
    bytes: Option<&[u8]>,
    cfg: &TopicsConfig,
) -> Result<(Collected, ReadSummary), BagError> {
    let mut roles: HashMap<String, TopicRole> = HashMap::new();
    let pose_source = cfg.pose.source().map_err(|message| BagError::Config {
        path: bag.to_path_buf(),
        message,
    })?;
    match pose_source {
        PoseSource::Tf { .. } => {
            for t in &cfg.pose.tf_topics {
                roles.insert(t.clone(), TopicRole::Tf);
            }
            for t in &cfg.pose.tf_static_topics {
                roles.insert(t.clone(), TopicRole::TfStatic);
            }
        }
        PoseSource::Topic(t) => {
            roles.insert(t.to_string(), TopicRole::Pose);
        }
    }
    roles.insert(cfg.wrench.topic.clone(), TopicRole::Wrench);
    if let Some(s) = &cfg.servo {
        roles.insert(s.topic.clone(), TopicRole::Servo);
    }
    let offset_ns = |s: f64| (s * 1e9).round() as i64;
    let pose_off = offset_ns(cfg.pose.clock_offset_s);
    let wrench_off = offset_ns(cfg.wrench.clock_offset_s);
    let servo_off = offset_ns(cfg.servo.as_ref().map_or(0.0, |s| s.clock_offset_s));
    let use_log = cfg.time.stamps == StampSource::Log;
    let stamp = |h: &cdr::Header, log: u64| -> i64 {
        if use_log {
            log as i64
        } else {
            h.stamp.as_nanos()
        }
    };

    let mut c = Collected {
        report_topics: HashMap::new(),
        unmapped: BTreeMap::new(),
        tf_dynamic: HashMap::new(),
        tf_static: HashMap::new(),
        pose: Series::new(match pose_source {
            PoseSource::Topic(t) => t.to_string(),
            PoseSource::Tf { .. } => String::new(),
        }),
        wrench: Series::new(cfg.wrench.topic.clone()),
        servo: Series::new(
            cfg.servo
                .as_ref()
                .map(|s| format!("{} [{}]", s.topic, s.joint))
                .unwrap_or_default(),
        ),
        servo_names_seen: Vec::new(),
    };
    let servo_joint = cfg.servo.as_ref().map(|s| s.joint.as_str());
    // Channel checks are done once per topic+type, not per message.
    let mut checked: std::collections::HashSet<(String, String)> = Default::default();

    let on_message = |ch: &ChannelInfo, log_time, data: &[u8]| {
        let Some(&role) = roles.get(&ch.topic) else {
            let e = c
                .unmapped
                .entry(ch.topic.clone())
                .or_insert_with(|| (ch.schema_name.clone(), 0));
            e.1 += 1;
            return Ok(());
        };
        let key = (ch.topic.clone(), ch.schema_name.clone());
        if !checked.contains(&key) {
            if ch.message_encoding != "cdr" {
                return Err(BagError::WrongEncoding {
                    bag: bag.to_path_buf(),
                    topic: ch.topic.clone(),
                    encoding: ch.message_encoding.clone(),
                });
            }
            if !role
                .accepted_types()
                .iter()
                .any(|t| type_matches(&ch.schema_name, t))
            {
                return Err(BagError::WrongType {
                    bag: bag.to_path_buf(),
                    topic: ch.topic.clone(),
                    role: role.name(),
                    expected: role.accepted_types().join(" or "),
                    found: format!("`{}` (encoding `{}`)", ch.schema_name, ch.schema_encoding),
                });
            }
            checked.insert(key);
        }
        let rep = c
            .report_topics
            .entry(ch.topic.clone())
            .or_insert_with(|| TopicReport {
                topic: ch.topic.clone(),
                role: Some(role),
                type_name: ch.schema_name.clone(),
                ..Default::default()
            });
        rep.messages += 1;
        let note_frame = |rep: &mut TopicReport, f: &str| {
            if rep.frame_ids.len() < 8 && !rep.frame_ids.iter().any(|x| x == f) {
                rep.frame_ids.push(f.to_string());
            }
        };
        macro_rules! decode_or_skip {
            ($t:ty) => {
                match cdr::decode::<$t>(data) {
                    Ok(m) => m,
                    Err(e) => {
                        rep.skip("CDR decode failed");
                        rep.first_decode_error.get_or_insert_with(|| {
                            format!("message at log time {log_time} ns: {e}")
                        });
                        return Ok(());
                    }
                }
            };
        }
        match role {
            TopicRole::Tf | TopicRole::TfStatic => {
                let msg = decode_or_skip!(TfMessage);
                for ts in msg.transforms {
                    let p = match pose_from_ros(
                        ts.transform.translation.to_array(),
                        &ts.transform.rotation,
                    ) {
                        Ok(p) => p,
                        Err(reason) => {
                            rep.skip(reason);
                            continue;
                        }
                    };
                    rep.samples += 1;
                    let edge = (frame(&ts.header.frame_id), frame(&ts.child_frame_id));
                    if role == TopicRole::TfStatic {
                        c.tf_static.insert(edge, p);
                    } else {
                        let name = format!("tf {}->{}", edge.0, edge.1);
                        c.tf_dynamic
                            .entry(edge)
                            .or_insert_with(|| Series::new(name))
                            .push(stamp(&ts.header, log_time) + pose_off, p);
                    }
                }
            }
            TopicRole::Pose => {
                let (header, t, q) = if type_matches(&ch.schema_name, PoseStamped::TYPE_NAME) {
                    let m = decode_or_skip!(PoseStamped);
                    (m.header, m.pose.position.0.to_array(), m.pose.orientation)
                } else {
                    let m = decode_or_skip!(TransformStamped);
                    (
                        m.header,
                        m.transform.translation.to_array(),
                        m.transform.rotation,
                    )
                };
                note_frame(rep, &header.frame_id);
                match pose_from_ros(t, &q) {
                    Ok(p) => {
                        rep.samples += 1;
                        c.pose.push(stamp(&header, log_time) + pose_off, p);
                    }
                    Err(reason) => rep.skip(reason),
                }
            }
            TopicRole::Wrench => {
                let m = decode_or_skip!(WrenchStamped);
                note_frame(rep, &m.header.frame_id);
                let w = m.wrench.to_array();
                if w.iter().any(|x| !x.is_finite()) {
                    rep.skip("non-finite value");
                } else {
                    rep.samples += 1;
                    c.wrench.push(stamp(&m.header, log_time) + wrench_off, w);
                }
            }
            TopicRole::Servo => {
                let m = decode_or_skip!(JointState);
                let joint = servo_joint.unwrap_or_default();
                let Some(i) = m.name.iter().position(|n| n == joint) else {
                    for n in &m.name {
                        if c.servo_names_seen.len() < 32 && !c.servo_names_seen.contains(n) {
                            c.servo_names_seen.push(n.clone());
                        }
                    }
                    rep.skip("servo joint not in message");
                    return Ok(());
                };
                match m.position.get(i) {
                    Some(v) if v.is_finite() => {
                        rep.samples += 1;
                        c.servo.push(stamp(&m.header, log_time) + servo_off, *v);
                    }
                    Some(_) => rep.skip("non-finite value"),
                    None => rep.skip("position array shorter than name array"),
                }
            }
        }
        Ok(())
    };
    let summary = match bytes {
        Some(b) => read_messages_from_bytes(b, bag, on_message)?,
        None => read_messages(bag, on_message)?,
    };
    Ok((c, summary))
}

/// Walks up the tf tree from `frame`: the frames from `frame` to its root, inclusive.
fn ancestors(
    bag: &Path,
    frame: &str,
    parents: &HashMap<String, Vec<String>>,
) -> Result<Vec<String>, BagError> {
    let mut path = vec![frame.to_string()];
    let mut cur = frame.to_string();
    while let Some(ps) = parents.get(&cur) {
        if ps.len() > 1 {
            return Err(BagError::TfConflict {
                bag: bag.to_path_buf(),
                frame: cur,
                parents: list(ps),
            });
        }
        let p = ps[0].clone();
        if path.contains(&p) {
            return Err(BagError::TfConflict {
                bag: bag.to_path_buf(),
                frame: cur,
                parents: format!("{p} (a cycle)"),
            });
        }
        path.push(p.clone());
        cur = p;
    }
    Ok(path)
}

/// The dynamic edges used, the factors over them, and warnings.
type TfChain = (Vec<Series<Isometry3<f64>>>, Vec<PoseFactor>, Vec<String>);

/// The pose chain parent -> child through the tf tree, as factors over the dynamic edges.
fn tf_chain(
    bag: &Path,
    cfg: &TopicsConfig,
    parent: &str,
    child: &str,
    c: &mut Collected,
) -> Result<TfChain, BagError> {
    let mut warnings = Vec::new();
    let mut parents: HashMap<String, Vec<String>> = HashMap::new();
    let mut frames: Vec<String> = Vec::new();
    for (p, ch) in c.tf_dynamic.keys().chain(c.tf_static.keys()) {
        let e = parents.entry(ch.clone()).or_default();
        if !e.contains(p) {
            e.push(p.clone());
        }
        for f in [p, ch] {
            if !frames.contains(f) {
                frames.push(f.clone());
            }
        }
    }
    frames.sort();
    for f in [parent, child] {
        if !frames.iter().any(|x| x == f) {
            return Err(BagError::MissingFrame {
                bag: bag.to_path_buf(),
                frame: f.to_string(),
                topics: list(cfg.pose.tf_topics.iter().chain(&cfg.pose.tf_static_topics)),
                known: list(&frames),
            });
        }
    }
    let up_p = ancestors(bag, parent, &parents)?;
    let up_c = ancestors(bag, child, &parents)?;
    let Some(lca) = up_c.iter().find(|f| up_p.contains(f)).cloned() else {
        return Err(BagError::TfDisconnected {
            bag: bag.to_path_buf(),
            parent: parent.into(),
            child: child.into(),
            parent_root: up_p.last().cloned().unwrap_or_default(),
            child_root: up_c.last().cloned().unwrap_or_default(),
        });
    };
    // Edges as (parent, child, inverse), in product order.
    let mut edges: Vec<(String, String, bool)> = Vec::new();
    for w in up_p
        .iter()
        .take_while(|f| **f != lca)
        .zip(up_p.iter().skip(1))
    {
        edges.push((w.1.clone(), w.0.clone(), true));
    }
    let down: Vec<(String, String, bool)> = up_c
        .iter()
        .take_while(|f| **f != lca)
        .zip(up_c.iter().skip(1))
        .map(|(ch, p)| (p.clone(), ch.clone(), false))
        .collect();
    edges.extend(down.into_iter().rev());

    let mut series = Vec::new();
    let mut factors = Vec::new();
    for (p, ch, inverse) in edges {
        let key = (p.clone(), ch.clone());
        if let Some(s) = c.tf_dynamic.remove(&key) {
            if c.tf_static.contains_key(&key) {
                warnings.push(format!(
                    "tf edge {p}->{ch} is on both tf and tf_static; using the tf samples"
                ));
            }
            factors.push(PoseFactor::Dynamic {
                series: series.len(),
                inverse,
            });
            series.push(s);
        } else if let Some(t) = c.tf_static.get(&key) {
            factors.push(PoseFactor::Static(if inverse { t.inverse() } else { *t }));
        }
    }
    if series.is_empty() {
        warnings.push(format!(
            "{parent}->{child} is static in tf: every row has the same pose"
        ));
    }
    Ok((series, factors, warnings))
}

/// Reads a bag, aligns its mapped streams and pushes the rows into `sink` (not finished: the
/// caller finishes it, so a failed import leaves no output file behind).
pub fn import_to_sink(
    bag: &Path,
    cfg: &TopicsConfig,
    sink: &mut dyn RowSink,
) -> Result<ImportReport, BagError> {
    import_source_to_sink(bag, None, cfg, sink)
}

/// [`import_bag`] of a bag already in memory (a fuzzer's input, a download): the same checks,
/// alignment and report; `name` only names the bag in errors and the report.
pub fn import_bag_bytes(
    bytes: &[u8],
    name: &Path,
    cfg: &TopicsConfig,
) -> Result<ImportedBag, BagError> {
    let mut sink = MemorySink::new();
    let report = import_source_to_sink(name, Some(bytes), cfg, &mut sink)?;
    Ok(ImportedBag {
        segments: sink.take_segments(),
        report,
    })
}

fn import_source_to_sink(
    bag: &Path,
    bytes: Option<&[u8]>,
    cfg: &TopicsConfig,
    sink: &mut dyn RowSink,
) -> Result<ImportReport, BagError> {
    cfg.validate().map_err(|message| BagError::Config {
        path: bag.to_path_buf(),
        message,
    })?;
    let (mut c, read) = collect(bag, bytes, cfg)?;
    let mut report = ImportReport {
        bag: bag.to_path_buf(),
        grid_hz: cfg.time.grid_hz,
        stamps: Some(cfg.time.stamps),
        wrench_frame_note: cfg.wrench.frame.clone(),
        ..Default::default()
    };
    for k in &read.skipped {
        report.warnings.push(format!(
            "bag is damaged: {} bytes at byte {} skipped ({}); reading resumed after them, and \
             rows on either side are separate runs",
            k.bytes, k.offset, k.reason
        ));
    }
    if let Some(why) = &read.stopped_by {
        report.warnings.push(format!(
            "bag is damaged or truncated: {why}; {} messages recovered from the first {} of {} \
             bytes, the rest is skipped",
            read.messages, read.bytes_read, read.file_bytes
        ));
    }
    let present = || {
        list(
            c.report_topics
                .keys()
                .cloned()
                .chain(c.unmapped.keys().cloned())
                .collect::<Vec<_>>(),
        )
    };
    // Every mapped topic must be present (tf_static may be absent when /tf has the whole chain).
    let mut required: Vec<(String, TopicRole)> =
        vec![(cfg.wrench.topic.clone(), TopicRole::Wrench)];
    match cfg.pose.source().map_err(|message| BagError::Config {
        path: bag.to_path_buf(),
        message,
    })? {
        PoseSource::Topic(t) => required.push((t.to_string(), TopicRole::Pose)),
        PoseSource::Tf { .. } => {
            if !cfg
                .pose
                .tf_topics
                .iter()
                .chain(&cfg.pose.tf_static_topics)
                .any(|t| c.report_topics.contains_key(t))
            {
                return Err(BagError::MissingTopic {
                    bag: bag.to_path_buf(),
                    topic: list(cfg.pose.tf_topics.iter().chain(&cfg.pose.tf_static_topics)),
                    role: "pose tf",
                    present: present(),
                });
            }
        }
    }
    if let Some(s) = &cfg.servo {
        required.push((s.topic.clone(), TopicRole::Servo));
    }
    for (t, role) in &required {
        match c.report_topics.get(t) {
            None => {
                return Err(BagError::MissingTopic {
                    bag: bag.to_path_buf(),
                    topic: t.clone(),
                    role: role.name(),
                    present: present(),
                })
            }
            Some(r) if r.samples == 0 => {
                if *role == TopicRole::Servo && !c.servo_names_seen.is_empty() {
                    return Err(BagError::MissingJoint {
                        bag: bag.to_path_buf(),
                        topic: t.clone(),
                        joint: cfg
                            .servo
                            .as_ref()
                            .map(|s| s.joint.clone())
                            .unwrap_or_default(),
                        seen: list(&c.servo_names_seen),
                    });
                }
                return Err(BagError::NothingUsable {
                    bag: bag.to_path_buf(),
                    topic: t.clone(),
                    messages: r.messages,
                    reasons: list(r.skipped.iter().map(|(k, v)| format!("{v} {k}"))),
                });
            }
            Some(_) => {}
        }
    }

    let policy = cfg.time.non_monotonic;
    let (mut pose_series, chain) = match cfg.pose.source().expect("validated above") {
        PoseSource::Tf { parent, child } => {
            let (s, f, w) = tf_chain(bag, cfg, parent, child, &mut c)?;
            report.warnings.extend(w);
            (s, f)
        }
        PoseSource::Topic(_) => (
            vec![std::mem::replace(&mut c.pose, Series::new(""))],
            vec![PoseFactor::Dynamic {
                series: 0,
                inverse: false,
            }],
        ),
    };
    // A static-only chain still needs a time base: use the wrench's.
    let mut streams = Vec::new();
    for s in pose_series.iter_mut() {
        streams.push(s.clean(policy));
    }
    streams.push(c.wrench.clean(policy));
    let servo = cfg.servo.as_ref().map(|_| &mut c.servo);
    let has_servo = servo.is_some();
    if let Some(s) = servo {
        streams.push(s.clean(policy));
    }
    let input = AlignInput {
        pose_series: pose_series.iter().collect(),
        pose_chain: chain,
        wrench: &c.wrench,
        servo: has_servo.then_some(&c.servo),
    };
    let aligned = align(&input, &cfg.time.align_config()).map_err(|source| BagError::Align {
        bag: bag.to_path_buf(),
        source,
    })?;
    for (st, (_, g)) in streams.iter_mut().zip(&aligned.max_gap_ns) {
        st.max_gap_s = *g as f64 / 1e9;
        st.gaps = aligned.gaps.iter().filter(|x| x.stream == st.name).count() as u64;
    }
    let series_periods: Vec<Option<i64>> = pose_series
        .iter()
        .map(|s| s.median_period_ns())
        .chain([c.wrench.median_period_ns()])
        .chain(has_servo.then(|| c.servo.median_period_ns()))
        .collect();
    for (st, p) in streams.iter_mut().zip(series_periods) {
        st.median_period_s = p.unwrap_or(0) as f64 / 1e9;
    }
    if aligned.runs.is_empty() {
        return Err(BagError::NothingAligned {
            bag: bag.to_path_buf(),
            gaps: aligned.gaps.len(),
        });
    }

    for run in &aligned.runs {
        for i in 0..run.t_s.len() {
            let mut row = Row {
                t_s: run.t_s[i],
                p_m: [0.0; 3],
                q_wxyz: [1.0, 0.0, 0.0, 0.0],
                wrench: run.wrenches[i],
                servo_rad: run.servo_rad.as_ref().map(|v| v[i]),
                specimen: cfg.metadata.specimen.clone(),
                damage: cfg.metadata.damage.clone(),
            };
            row.set_pose(&run.poses[i]);
            sink.push(&row)?;
        }
        report.runs.push(RunSpan {
            from_s: run.t_s[0],
            to_s: *run.t_s.last().unwrap_or(&run.t_s[0]),
            rows: run.t_s.len() as u64,
        });
        report.rows += run.t_s.len() as u64;
    }
    if report.runs.len() > 1 {
        report.warnings.push(format!(
            "output has {} runs separated by gaps; t_s jumps across each gap, and dataset \
             readers split a segment at a jump over 5 median sample periods (leap-data)",
            report.runs.len()
        ));
    }
    let mut topics: Vec<TopicReport> = c.report_topics.into_values().collect();
    topics.sort_by(|a, b| a.topic.cmp(&b.topic));
    report.topics = topics;
    report.unmapped_topics = c
        .unmapped
        .into_iter()
        .map(|(t, (ty, n))| (t, ty, n))
        .collect();
    report.streams = streams;
    report.gaps = aligned.gaps;
    report.t0_ns = aligned.t0_ns;
    report.grid_instants_in_gaps = aligned.grid_instants_in_gaps;
    report.short_runs_dropped = aligned.short_runs_dropped;
    report.read = read;
    Ok(report)
}

/// A bag imported into memory.
#[derive(Debug, Clone)]
pub struct ImportedBag {
    pub segments: Vec<Segment>,
    pub report: ImportReport,
}

/// Imports into memory (for tests, and for callers that go straight on to training).
pub fn import_bag(bag: &Path, cfg: &TopicsConfig) -> Result<ImportedBag, BagError> {
    let bag = resolve_bag_path(bag)?;
    let mut sink = MemorySink::new();
    let report = import_to_sink(&bag, cfg, &mut sink)?;
    Ok(ImportedBag {
        segments: sink.take_segments(),
        report,
    })
}

/// `leap import BAG --topics TOPICS.toml --out FILE`: imports and writes the dataset
/// atomically (nothing appears at `out` unless the whole import succeeds).
pub fn import_to_file(
    bag: &Path,
    cfg: &TopicsConfig,
    out: &Path,
    format: Format,
) -> Result<ImportReport, BagError> {
    let bag = resolve_bag_path(bag)?;
    let mut sink = create_writer(out, format)?;
    let report = import_to_sink(&bag, cfg, sink.as_mut())?;
    sink.finish()?;
    Ok(report)
}

/// A rosbag2 bag is often given as its directory (metadata.yaml + one .mcap); accept both.
pub fn resolve_bag_path(bag: &Path) -> Result<PathBuf, BagError> {
    if !bag.is_dir() {
        return Ok(bag.to_path_buf());
    }
    let io_err = |e| BagError::Io {
        path: bag.to_path_buf(),
        source: e,
    };
    let mut mcaps: Vec<PathBuf> = std::fs::read_dir(bag)
        .map_err(io_err)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    mcaps.sort();
    match mcaps.len() {
        1 => Ok(mcaps.remove(0)),
        0 => Err(BagError::NotMcap {
            path: bag.to_path_buf(),
            message: "directory holds no .mcap file (only MCAP storage is supported, not sqlite3)"
                .into(),
        }),
        n => Err(BagError::NotMcap {
            path: bag.to_path_buf(),
            message: format!(
                "directory holds {n} .mcap files (a split bag); import them one at a time: {}",
                list(mcaps.iter().map(|p| p.display().to_string()))
            ),
        }),
    }
}
