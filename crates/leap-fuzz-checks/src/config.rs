//! Checks for the text inputs people edit by hand: TOPICS.toml (leap-bag), the
//! node configuration (leap-ros2), the mechanism file (leap-mechanism) and the
//! damage notation (leap-hsa).

use std::path::Path;
use std::str::FromStr;

use leap_bag::TopicsConfig;
use leap_hsa::{DamageCoordinate, DamageState, DAMAGE_DIM};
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

/// The node's TOML configuration: no panic; what is accepted round-trips.
pub fn node_config(data: &[u8]) {
    if let Some(t) = text(data) {
        toml_round_trip("node config", t, |s| {
            NodeConfig::from_toml_str(s, Path::new("fuzz-node.toml")).map_err(|e| e.to_string())
        });
    }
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
