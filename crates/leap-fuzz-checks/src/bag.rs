//! Checks for leap-bag's readers: MCAP import end to end, and each CDR message
//! type the import decodes.

use std::path::Path;
use std::sync::OnceLock;

use leap_bag::cdr::{
    decode, encode, CdrMessage, JointState, PoseStamped, TfMessage, TransformStamped, WrenchStamped,
};
use leap_bag::{import_bag_bytes, ImportedBag, TopicsConfig};

use crate::alloc::bounded;
use crate::input_hash;

/// The topic maps a fuzzed bag is imported with: the exporter's tf layout with
/// and without the servo, and a PoseStamped pose topic; the seed bags use them.
pub const TOPICS_TF_SERVO: &str = r#"
[pose]
parent = "hsa_base"
child = "hsa_top"
[wrench]
topic = "/leap/wrench"
[servo]
topic = "/leap/joint_states"
joint = "servo"
[metadata]
specimen = "s1"
damage = "VC A1"
"#;
pub const TOPICS_TF: &str = r#"
[pose]
parent = "hsa_base"
child = "hsa_top"
[wrench]
topic = "/leap/wrench"
"#;
pub const TOPICS_POSE_TOPIC: &str = r#"
[time]
stamps = "log"
[pose]
topic = "/mocap/hsa_top"
[wrench]
topic = "/ft/wrench"
"#;

fn configs() -> &'static [TopicsConfig] {
    static C: OnceLock<Vec<TopicsConfig>> = OnceLock::new();
    C.get_or_init(|| {
        [TOPICS_TF_SERVO, TOPICS_TF, TOPICS_POSE_TOPIC]
            .iter()
            .map(|t| TopicsConfig::from_toml_str(t).expect("the fuzz topic maps are valid"))
            .collect()
    })
}

/// An import may hold the bag's messages decoded and aligned (a few times the
/// bag), plus mcap's chunk buffers: a zstd chunk may declare up to 8 MiB, or
/// 1000 times its compressed size (leap-bag's mcap_read limits).
fn import_limit(len: usize) -> usize {
    (16 << 20) + 1024 * len
}

fn import(data: &[u8], cfg: &TopicsConfig, name: &str) -> Option<ImportedBag> {
    let r = bounded(name, data.len(), import_limit(data.len()), || {
        import_bag_bytes(data, Path::new(name), cfg)
    });
    let bag = r.ok()?;
    let rows: usize = bag.segments.iter().map(|s| s.len()).sum();
    assert_eq!(
        rows as u64, bag.report.rows,
        "{name}: the report counts {} rows, the import holds {rows}",
        bag.report.rows
    );
    for s in &bag.segments {
        let finite = s.poses.iter().all(|p| {
            p.translation.vector.iter().all(|v| v.is_finite())
                && p.rotation.coords.iter().all(|v| v.is_finite())
        }) && s.wrenches.iter().flatten().all(|v| v.is_finite())
            && s.t_s.iter().all(|v| v.is_finite())
            && s.servo_rad.iter().flatten().all(|v| v.is_finite());
        assert!(finite, "{name}: imported a non-finite value");
    }
    Some(bag)
}

/// Any bytes as an MCAP bag, under each fuzz topic map: no panic, bounded
/// allocation, only finite rows, a report that agrees with the rows; and the
/// same bag cut short (at the byte the input's hash picks) says the bag is
/// damaged or truncated, or is refused.
pub fn mcap_import(data: &[u8]) {
    let cut = if data.is_empty() {
        0
    } else {
        (input_hash(data) % data.len() as u64) as usize
    };
    for cfg in configs() {
        if import(data, cfg, "fuzz.mcap").is_some() {
            mcap_cut_is_reported(data, cfg, cut);
        }
    }
}

/// The truncation property of a bag that imported whole, cut at `cut`.
pub fn mcap_cut_is_reported(data: &[u8], cfg: &TopicsConfig, cut: usize) {
    let Some(part) = import(&data[..cut], cfg, "fuzz-cut.mcap") else {
        return;
    };
    // Not checked: that the cut imports no more rows than the whole. The gap
    // threshold is a multiple of each stream's median period over the whole bag,
    // so later (possibly damaged) data can split the earlier part differently;
    // the fuzzer found a damaged bag whose cut gave 12 rows and whole gave 6
    // (fuzz/regressions/mcap_import/cut_imports_more_rows_than_whole.mcap).
    assert!(
        !part.report.read.complete
            && part
                .report
                .warnings
                .iter()
                .any(|w| w.contains("damaged") || w.contains("truncated")),
        "bag cut at byte {cut} of {} imported without a warning that it is cut short: {:?}",
        data.len(),
        part.report.warnings
    );
}

/// Decodes `data` as `T`; what decodes encodes, decodes again and encodes to
/// the same bytes (compared as bytes, so NaN payloads compare too).
fn cdr_round_trip<T: CdrMessage>(data: &[u8]) {
    let Ok(m) = bounded(
        T::TYPE_NAME,
        data.len(),
        (1 << 16) + 16 * data.len(),
        || decode::<T>(data),
    ) else {
        return;
    };
    let once = encode(&m);
    let again = decode::<T>(&once).unwrap_or_else(|e| {
        panic!(
            "{}: decoded, encoded, then not decodable: {e}",
            T::TYPE_NAME
        )
    });
    assert_eq!(
        encode(&again),
        once,
        "{}: encode(decode(encode(m))) differs from encode(m)",
        T::TYPE_NAME
    );
}

pub fn cdr_wrench_stamped(data: &[u8]) {
    cdr_round_trip::<WrenchStamped>(data);
}

pub fn cdr_pose_stamped(data: &[u8]) {
    cdr_round_trip::<PoseStamped>(data);
}

pub fn cdr_transform_stamped(data: &[u8]) {
    cdr_round_trip::<TransformStamped>(data);
}

pub fn cdr_tf_message(data: &[u8]) {
    cdr_round_trip::<TfMessage>(data);
}

pub fn cdr_joint_state(data: &[u8]) {
    cdr_round_trip::<JointState>(data);
}
