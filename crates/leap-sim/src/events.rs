//! Damage events during one recording: an HSA cut, burned or glued while the hand
//! keeps moving it, so that online adaptation and change detection can be tested on
//! the moment of damage itself rather than on recordings of a finished damage.
//!
//! A [`DamageSchedule`] lists events in time order, written
//! `"30s: cut VC A1; 75s: burn B C2; 140s: repair VC A1"` (or as TOML, see
//! [`DamageSchedule`]'s serde form). [`DamageSchedule::stages`] turns it into the
//! sequence of HSA specs the lattice goes through, checking every event against the
//! state it meets (a cut must be a cut coordinate, a repair must find its cut, at most
//! three damages), so a bad schedule fails before any physics runs.
//!
//! What each action does to the running twin (`record::record_with_events`):
//! * **cut**: at once: the link is severed between two physics steps;
//! * **burn**: over [`BURN_RAMP_S`]: the wrench blends linearly from the lattice
//!   before to the lattice after, because heat weakens the struts progressively
//!   (the twin has no partial-burn state, so the blend stands in for it);
//! * **repair**: at once, when the glue has set (the recording does not show the
//!   curing, during which nobody would move the HSA).
//!
//! The motion, the viscoelastic memory and the sensors (noise streams, bias drift)
//! carry across every event; only the lattice changes. The `damage` column switches
//! at the event time.

use leap_hsa::{DamageCoordinate, DamageKind, HsaSpec};
use serde::{Deserialize, Serialize};

use crate::error::SimError;

/// How long a burn takes to weaken the lattice fully (s).
pub const BURN_RAMP_S: f64 = 3.0;

/// What happens to the lattice at an event.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DamageAction {
    Cut,
    Burn,
    Repair,
}

impl DamageAction {
    pub fn as_str(&self) -> &'static str {
        match self {
            DamageAction::Cut => "cut",
            DamageAction::Burn => "burn",
            DamageAction::Repair => "repair",
        }
    }

    /// Seconds over which the lattice goes from before to after.
    pub fn ramp_s(&self) -> f64 {
        match self {
            DamageAction::Burn => BURN_RAMP_S,
            DamageAction::Cut | DamageAction::Repair => 0.0,
        }
    }
}

/// One event: at `t_s` after the start of the recording, `action` at `coordinate`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DamageEvent {
    pub t_s: f64,
    pub action: DamageAction,
    /// Paper notation, e.g. "VC A1".
    pub coordinate: DamageCoordinate,
}

impl std::fmt::Display for DamageEvent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}s: {} {}",
            self.t_s,
            self.action.as_str(),
            self.coordinate
        )
    }
}

/// The events of one recording, in time order. TOML form:
/// ```toml
/// [[event]]
/// t_s = 30.0
/// action = "cut"
/// coordinate = "VC A1"
/// ```
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DamageSchedule {
    #[serde(default, rename = "event")]
    pub events: Vec<DamageEvent>,
}

/// One stretch of the recording with one lattice: from `t_start_s` on the HSA is
/// `hsa`, reached from the previous stage over `ramp_s`.
#[derive(Clone, Debug, PartialEq)]
pub struct Stage {
    pub t_start_s: f64,
    pub ramp_s: f64,
    pub hsa: HsaSpec,
}

fn schedule_error(message: String) -> SimError {
    SimError::InvalidSpec {
        what: "damage schedule".into(),
        message,
    }
}

impl DamageSchedule {
    /// Parses `"30s: cut VC A1; 75s: burn B C2"`: entries separated by `;` (or new
    /// lines), each a time in seconds (the `s` is optional), a colon, an action (cut,
    /// burn, repair) and a coordinate in paper notation. An empty text is no event.
    pub fn parse(text: &str) -> Result<DamageSchedule, SimError> {
        let mut events = Vec::new();
        for (i, entry) in text
            .split([';', '\n'])
            .map(str::trim)
            .filter(|e| !e.is_empty())
            .enumerate()
        {
            let bad = |why: &str| {
                schedule_error(format!(
                    "event {} (`{entry}`): {why}; expected e.g. \"30s: cut VC A1\"",
                    i + 1
                ))
            };
            let (time, rest) = entry.split_once(':').ok_or_else(|| bad("no `:`"))?;
            let time = time.trim();
            let time = time.strip_suffix('s').unwrap_or(time).trim();
            let t_s: f64 = time
                .parse()
                .map_err(|_| bad(&format!("`{time}` is not a time in seconds")))?;
            let rest = rest.trim();
            let (action, coordinate) = rest
                .split_once(char::is_whitespace)
                .ok_or_else(|| bad("missing the action or the coordinate"))?;
            let action = match action.to_ascii_lowercase().as_str() {
                "cut" => DamageAction::Cut,
                "burn" => DamageAction::Burn,
                "repair" | "glue" => DamageAction::Repair,
                other => {
                    return Err(bad(&format!(
                        "unknown action `{other}` (cut, burn, repair)"
                    )))
                }
            };
            let coordinate: DamageCoordinate = coordinate
                .trim()
                .parse()
                .map_err(|e: leap_hsa::DamageError| bad(&e.to_string()))?;
            events.push(DamageEvent {
                t_s,
                action,
                coordinate,
            });
        }
        Ok(DamageSchedule { events })
    }

    pub fn is_empty(&self) -> bool {
        self.events.is_empty()
    }

    /// The lattices the recording goes through, starting from `initial` at t = 0,
    /// one stage per event. Errors name the event and what is wrong with it: times out
    /// of order, negative or not before `seconds`; a cut at a burn coordinate or a burn
    /// at a cut; a repair of a link that is not cut; more than three damages; the same
    /// damage twice.
    pub fn stages(&self, initial: &HsaSpec, seconds: f64) -> Result<Vec<Stage>, SimError> {
        initial
            .validate()
            .map_err(|e| schedule_error(format!("the initial HSA: {e}")))?;
        let mut stages = vec![Stage {
            t_start_s: 0.0,
            ramp_s: 0.0,
            hsa: initial.clone(),
        }];
        let mut prev_t = 0.0f64;
        for (i, ev) in self.events.iter().enumerate() {
            let bad = |why: String| schedule_error(format!("event {} ({ev}): {why}", i + 1));
            if !ev.t_s.is_finite() || ev.t_s <= 0.0 {
                return Err(bad("the time must be a positive number of seconds".into()));
            }
            if ev.t_s >= seconds {
                return Err(bad(format!(
                    "at or past the end of the {seconds} s recording"
                )));
            }
            if i > 0 && ev.t_s <= prev_t {
                return Err(bad(format!(
                    "out of order: events must come in increasing time, the previous one is at {prev_t} s"
                )));
            }
            let last = stages.last().expect("at least the initial stage");
            if ev.t_s < last.t_start_s + last.ramp_s {
                return Err(bad(format!(
                    "starts before the previous burn has finished (it takes {BURN_RAMP_S} s)"
                )));
            }
            let mut hsa = last.hsa.clone();
            let c = ev.coordinate;
            match ev.action {
                DamageAction::Cut => {
                    if c.kind == DamageKind::Burn {
                        return Err(bad(format!(
                            "{c} is a burn coordinate; cut takes VC or HC coordinates"
                        )));
                    }
                    hsa.damage.push(c).map_err(|e| bad(e.to_string()))?;
                }
                DamageAction::Burn => {
                    if c.kind != DamageKind::Burn {
                        return Err(bad(format!(
                            "{c} is a cut coordinate; burn takes B coordinates (e.g. B C2)"
                        )));
                    }
                    hsa.damage.push(c).map_err(|e| bad(e.to_string()))?;
                }
                DamageAction::Repair => {
                    if !hsa.damage.contains(c) || hsa.repairs.contains(&c) {
                        return Err(bad(format!(
                            "{c} is not cut at that time (the HSA is [{}])",
                            hsa.damage.without(&hsa.repairs)
                        )));
                    }
                    hsa.repairs.push(c);
                }
            }
            hsa.validate().map_err(|e| bad(e.to_string()))?;
            stages.push(Stage {
                t_start_s: ev.t_s,
                ramp_s: ev.action.ramp_s(),
                hsa,
            });
            prev_t = ev.t_s;
        }
        Ok(stages)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use leap_hsa::Specimen;

    fn intact() -> HsaSpec {
        HsaSpec::intact(Specimen::Seeded(3))
    }

    #[test]
    fn parses_the_issue_example_into_three_stages_after_intact() {
        let s =
            DamageSchedule::parse("30s: cut VC A1; 75s: burn B C2; 140s: repair VC A1").unwrap();
        assert_eq!(s.events.len(), 3);
        assert_eq!(s.events[1].action, DamageAction::Burn);
        let st = s.stages(&intact(), 200.0).unwrap();
        assert_eq!(st.len(), 4);
        assert_eq!(st[1].hsa.damage.to_string(), "VC A1");
        assert_eq!(st[2].hsa.damage.to_string(), "VC A1, B C2");
        assert_eq!(st[2].ramp_s, BURN_RAMP_S);
        assert_eq!(
            st[3].hsa.damage.without(&st[3].hsa.repairs).to_string(),
            "B C2"
        );
    }

    #[test]
    fn bad_schedules_are_errors_naming_the_event() {
        let cases = [
            ("30s: cut VC Z1", "strut"),
            ("30s: chop VC A1", "unknown action"),
            ("30 cut VC A1", "no `:`"),
            ("40s: cut VC A1; 30s: cut VC A2", "out of order"),
            ("300s: cut VC A1", "past the end"),
            (
                "10s: cut VC A1; 20s: cut VC A2; 30s: cut HC B1; 40s: cut HC B2",
                "at most 3",
            ),
            ("10s: cut B A1", "burn coordinate"),
            ("10s: burn VC A1", "cut coordinate"),
            ("10s: repair VC A1", "not cut"),
            ("10s: burn B A1; 11s: cut VC A1", "previous burn"),
        ];
        for (text, needle) in cases {
            let err = DamageSchedule::parse(text)
                .and_then(|s| s.stages(&intact(), 100.0))
                .expect_err(text)
                .to_string();
            assert!(err.contains(needle), "{text}: {err}");
        }
    }
}
