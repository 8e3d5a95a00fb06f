//! Checks for the text inputs people edit by hand: TOPICS.toml (leap-bag), the
//! node configuration (leap-ros2), the mechanism file (leap-mechanism) and the
//! damage notation and the HSA catalogue file (leap-hsa).

use std::path::Path;
use std::str::FromStr;

use leap_bag::TopicsConfig;
use leap_hsa::{
    catalogue_from_json_str, catalogue_to_json, DamageCoordinate, DamageState, DAMAGE_DIM,
    MAX_DAMAGES,
};
use leap_mechanism::Mechanism;
use leap_ros2::NodeConfig;

use crate::alloc::bounded;

/// Text parsers hold a parsed tree of a few times the text.
fn text_limit(len: usize) -> usize {
    (1 << 20) + 64 * len
}

fn text(data: &[u8]) -> Option<&str> {
    std::str::from_utf8(data).ok()
}

/// Parse `text`, and if accepted: serialise, parse again (the result must be
/// accepted: a valid value writes a valid file) and serialise to the same text.
fn toml_round_trip<T: serde::Serialize>(
    what: &str,
    text: &str,
    parse: impl Fn(&str) -> Result<T, String>,
) {
    let Ok(v) = bounded(what, text.len(), text_limit(text.len()), || parse(text)) else {
        return;
    };
    let once =
        toml::to_string(&v).unwrap_or_else(|e| panic!("{what}: accepted, not serialisable: {e}"));
    let again = parse(&once)
        .unwrap_or_else(|e| panic!("{what}: accepted, serialised, then refused: {e}\n{once}"));
    let twice = toml::to_string(&again).expect("serialised once already");
    assert_eq!(once, twice, "{what}: parse -> serialise is not stable");
}

/// TOPICS.toml: no panic; what is accepted round-trips.
pub fn topics_toml(data: &[u8]) {
    if let Some(t) = text(data) {
        toml_round_trip("TOPICS.toml", t, TopicsConfig::from_toml_str);
    }
}

/// The node's TOML configuration: no panic; what is accepted round-trips. The
/// seeds hold `[[actuators]]`, `[wrist]` (with payloads) and `[online]`, and a
/// configuration that validates must also resolve every topic name and give the
/// online settings it was validated with, which is what the node does next.
pub fn node_config(data: &[u8]) {
    if let Some(t) = text(data) {
        toml_round_trip("node config", t, |s| {
            NodeConfig::from_toml_str(s, Path::new("fuzz-node.toml")).map_err(|e| e.to_string())
        });
        if let Ok(cfg) = NodeConfig::from_toml_str(t, Path::new("fuzz-node.toml")) {
            for (key, topic) in cfg.topic_names() {
                cfg.resolve(&topic)
                    .unwrap_or_else(|e| panic!("node config: {key} validated, then fails: {e}"));
            }
            if let Some(o) = &cfg.online {
                o.online_config()
                    .validate()
                    .unwrap_or_else(|e| panic!("node config: [online] validated, then fails: {e}"));
            }
            if let Some(w) = &cfg.wrist {
                let m = w.load_mechanism().unwrap_or_else(|e| {
                    panic!("node config: [wrist] validated, then its mechanism fails: {e}")
                });
                assert_eq!(
                    w.servo.joints.len(),
                    m.actuator_count(),
                    "node config: [wrist] accepted with a joint count that is not the slot count"
                );
            }
        }
    }
}

/// The HSA catalogue file (`load_catalogue`: `measurements.json`, `{"rows"}`
/// or a bare array): no panic, bounded allocation; every entry keeps the
/// damage invariants; what is accepted writes back (`catalogue_to_json`, the
/// printed numbering) and reads again to the same entries.
pub fn catalogue_file(data: &[u8]) {
    let Some(t) = text(data) else { return };
    let Ok(entries) = bounded("HSA catalogue", t.len(), text_limit(t.len()), || {
        catalogue_from_json_str(t)
    }) else {
        return;
    };
    for e in &entries {
        assert!(
            e.damages.len() <= MAX_DAMAGES,
            "HSA {}: {} damages",
            e.hsa,
            e.damages.len()
        );
        let v = e.damages.to_vector();
        assert_eq!(
            v.iter().filter(|b| **b).count(),
            e.damages.len(),
            "HSA {}",
            e.hsa
        );
    }
    let written = catalogue_to_json(&entries);
    let back = catalogue_from_json_str(&written).unwrap_or_else(|e| {
        panic!("HSA catalogue: accepted, written, then refused: {e}\n{written}")
    });
    assert_eq!(
        back, entries,
        "HSA catalogue: read -> write -> read differs"
    );
}

/// The mechanism file: no panic; what is accepted writes out
/// (`Mechanism::to_toml_string`) and reads back to the same mechanism.
pub fn mechanism_file(data: &[u8]) {
    let Some(t) = text(data) else { return };
    let Ok(m) = bounded("mechanism file", t.len(), text_limit(t.len()), || {
        Mechanism::from_toml_str(t, "fuzz-mechanism.toml")
    }) else {
        return;
    };
    let once = m.to_toml_string();
    let again = Mechanism::from_toml_str(&once, "fuzz-mechanism-again.toml")
        .unwrap_or_else(|e| panic!("mechanism file: accepted, written, then refused: {e}\n{once}"));
    assert_eq!(
        again.to_toml_string(),
        once,
        "mechanism file: read -> write is not stable"
    );
}

/// The damage notation (canonical and catalogue numbering, lists and single
/// coordinates): no panic; what parses prints in canonical notation and parses
/// back to the same damages in the same order; the damage vector has the
/// scheme's dimension and gives the same damages back.
pub fn damage_notation(data: &[u8]) {
    let Some(t) = text(data) else { return };
    for parsed in [DamageState::parse(t), DamageState::parse_catalogue(t)] {
        let Ok(state) = parsed else { continue };
        let shown = state.to_string();
        let back = DamageState::parse(&shown)
            .unwrap_or_else(|e| panic!("damage {t:?} shows as {shown:?}, which fails: {e}"));
        assert_eq!(
            back, state,
            "damage {t:?} -> {shown:?} -> a different state"
        );
        let v = state.to_vector();
        assert_eq!(v.len(), DAMAGE_DIM, "damage vector length");
        assert_eq!(v.iter().filter(|b| **b).count(), state.len());
        let from_v = DamageState::from_vector(&v)
            .unwrap_or_else(|e| panic!("damage {t:?}: its own vector is refused: {e}"));
        assert!(
            from_v.same_damages(&state),
            "damage {t:?}: vector gives other damages"
        );
    }
    if let Ok(c) = DamageCoordinate::from_str(t) {
        assert!(
            c.index() < DAMAGE_DIM,
            "coordinate {t:?} index {}",
            c.index()
        );
        assert_eq!(DamageCoordinate::from_index(c.index()), Some(c));
        let shown = c.to_string();
        assert_eq!(
            DamageCoordinate::from_str(&shown).ok(),
            Some(c),
            "coordinate {t:?} shows as {shown:?}, which parses differently"
        );
    }
}
