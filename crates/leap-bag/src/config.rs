//! TOPICS.toml: which topics of a ROS 2 bag become the dataset's pose, wrench, servo angle and
//! labels. A bag is the robot's whole life for an afternoon; this file says which part of it
//! LEAP learns from, so `leap import` needs no script.
//!
//! ```toml
//! [time]
//! stamps = "header"         # "header" (message header stamps, default) or "log" (bag receive time)
//! grid_hz = 100.0           # output rate (default 100)
//! max_gap_factor = 3.0      # a stream silent for longer than 3x its median period is a gap
//! # max_gap_s = 0.05        # or one absolute maximum gap for every stream, seconds
//! min_run_samples = 2       # drop runs between gaps shorter than this many grid instants
//! non_monotonic = "sort"    # "sort" or "drop" samples whose time goes backwards
//!
//! [pose]                    # the pose of the HSA top in the base frame, T_base_top
//! parent = "hsa_base"       # from tf: the transform parent -> child, through any chain of
//! child = "hsa_top"         #   /tf and /tf_static edges (e.g. world->base and world->top)
//! # tf_topics = ["/tf"]                 (defaults)
//! # tf_static_topics = ["/tf_static"]
//! # topic = "/camera/hsa_pose"  # instead of parent/child: a geometry_msgs/msg/PoseStamped
//! #                             # (or TransformStamped) topic already in the base frame
//! clock_offset_s = 0.0      # added to this stream's times to bring them onto the common clock
//!
//! [wrench]                  # geometry_msgs/msg/WrenchStamped, at the base, in the base frame
//! topic = "/ft/wrench"
//! frame = "F/T sensor under the base, axes aligned with hsa_base"   # a note, kept in the report
//! clock_offset_s = 0.0
//!
//! [servo]                   # optional: sensor_msgs/msg/JointState
//! topic = "/servo/joint_states"
//! joint = "servo_joint"
//! clock_offset_s = 0.0
//!
//! [metadata]                # labels written into every row
//! specimen = "hsa-07"
//! damage = "VC A1, HC B3"   # the paper's notation; empty = intact
//! ```
//!
//! Unknown keys are errors, so a typo (`grid_hz` as `grid_rate`) does not silently fall back to
//! a default.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::align::{AlignConfig, NonMonotonic};
use crate::error::BagError;

/// Which clock a sample's time is read from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum StampSource {
    /// `header.stamp`: when the sensor measured (what tf uses).
    #[default]
    Header,
    /// The bag's log time: when the recorder received the message.
    Log,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TimeConfig {
    pub stamps: StampSource,
    pub grid_hz: f64,
    pub max_gap_factor: f64,
    pub max_gap_s: Option<f64>,
    pub min_run_samples: usize,
    pub non_monotonic: NonMonotonic,
}

impl Default for TimeConfig {
    fn default() -> Self {
        let a = AlignConfig::default();
        Self {
            stamps: StampSource::Header,
            grid_hz: a.grid_hz,
            max_gap_factor: a.max_gap_factor,
            max_gap_s: a.max_gap_s,
            min_run_samples: a.min_run_samples,
            non_monotonic: a.non_monotonic,
        }
    }
}

impl TimeConfig {
    pub fn align_config(&self) -> AlignConfig {
        AlignConfig {
            grid_hz: self.grid_hz,
            max_gap_factor: self.max_gap_factor,
            max_gap_s: self.max_gap_s,
            min_run_samples: self.min_run_samples,
            non_monotonic: self.non_monotonic,
        }
    }
}

fn default_tf_topics() -> Vec<String> {
    vec!["/tf".into()]
}

fn default_tf_static_topics() -> Vec<String> {
    vec!["/tf_static".into()]
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseConfig {
    pub parent: Option<String>,
    pub child: Option<String>,
    #[serde(default = "default_tf_topics")]
    pub tf_topics: Vec<String>,
    #[serde(default = "default_tf_static_topics")]
    pub tf_static_topics: Vec<String>,
    pub topic: Option<String>,
    #[serde(default)]
    pub clock_offset_s: f64,
}

/// Where the pose comes from, once the config is checked.
#[derive(Debug, Clone, PartialEq)]
pub enum PoseSource<'a> {
    Tf { parent: &'a str, child: &'a str },
    Topic(&'a str),
}

impl PoseConfig {
    pub fn source(&self) -> Result<PoseSource<'_>, String> {
        match (&self.parent, &self.child, &self.topic) {
            (Some(p), Some(c), None) => Ok(PoseSource::Tf {
                parent: p.trim_start_matches('/'),
                child: c.trim_start_matches('/'),
            }),
            (None, None, Some(t)) => Ok(PoseSource::Topic(t)),
            (_, _, Some(_)) => {
                Err("[pose]: give either `topic` or `parent` and `child`, not both".into())
            }
            _ => {
                Err("[pose]: give `parent` and `child` (tf frames) or `topic` (PoseStamped)".into())
            }
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WrenchConfig {
    pub topic: String,
    /// What frame the wrench is in; a note for the report, not a transform.
    pub frame: Option<String>,
    #[serde(default)]
    pub clock_offset_s: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServoConfig {
    pub topic: String,
    pub joint: String,
    #[serde(default)]
    pub clock_offset_s: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct MetadataConfig {
    pub specimen: String,
    pub damage: String,
}

/// The whole TOPICS.toml; see the module doc for the format.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TopicsConfig {
    #[serde(default)]
    pub time: TimeConfig,
    pub pose: PoseConfig,
    pub wrench: WrenchConfig,
    pub servo: Option<ServoConfig>,
    #[serde(default)]
    pub metadata: MetadataConfig,
}

impl TopicsConfig {
    /// Reads and checks a TOPICS.toml file.
    pub fn load(path: &Path) -> Result<Self, BagError> {
        let text = leap_data::read_text_capped(path, 16 << 20).map_err(|e| BagError::Io {
            path: path.to_path_buf(),
            source: e,
        })?;
        Self::from_toml_str(&text).map_err(|message| BagError::Config {
            path: path.to_path_buf(),
            message,
        })
    }

    /// Parses and checks TOML text; the error says what is wrong (with line and column for
    /// syntax errors).
    pub fn from_toml_str(text: &str) -> Result<Self, String> {
        let cfg: TopicsConfig = toml::from_str(text).map_err(|e| e.to_string())?;
        cfg.validate()?;
        Ok(cfg)
    }

    pub fn validate(&self) -> Result<(), String> {
        self.pose.source()?;
        let t = &self.time;
        if !(t.grid_hz.is_finite() && t.grid_hz > 0.0) {
            return Err(format!(
                "[time] grid_hz = {} must be a positive number",
                t.grid_hz
            ));
        }
        if !(t.max_gap_factor.is_finite() && t.max_gap_factor >= 1.0) {
            return Err(format!(
                "[time] max_gap_factor = {} must be at least 1 (a multiple of the median period)",
                t.max_gap_factor
            ));
        }
        if let Some(g) = t.max_gap_s {
            if !(g.is_finite() && g > 0.0) {
                return Err(format!(
                    "[time] max_gap_s = {g} must be a positive number of seconds"
                ));
            }
        }
        let offsets = [
            ("pose", self.pose.clock_offset_s),
            ("wrench", self.wrench.clock_offset_s),
            (
                "servo",
                self.servo.as_ref().map_or(0.0, |s| s.clock_offset_s),
            ),
        ];
        for (name, o) in offsets {
            if !o.is_finite() {
                return Err(format!(
                    "[{name}] clock_offset_s = {o} is not a finite number"
                ));
            }
        }
        let mut topics: Vec<(&str, &str)> = vec![("wrench", &self.wrench.topic)];
        match self.pose.source()? {
            PoseSource::Topic(t) => topics.push(("pose", t)),
            PoseSource::Tf { .. } => {
                for t in self
                    .pose
                    .tf_topics
                    .iter()
                    .chain(&self.pose.tf_static_topics)
                {
                    topics.push(("pose tf", t));
                }
            }
        }
        if let Some(s) = &self.servo {
            topics.push(("servo", &s.topic));
        }
        for (i, (ra, a)) in topics.iter().enumerate() {
            if let Some((rb, _)) = topics[i + 1..].iter().find(|(_, b)| b == a) {
                return Err(format!("topic {a} is mapped twice ([{ra}] and [{rb}])"));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn module_doc_example_parses() {
        let doc = include_str!("config.rs");
        let start = doc.find("//! ```toml").unwrap();
        let end = doc[start..].find("//! ```\n").unwrap() + start;
        let toml: String = doc[start..end]
            .lines()
            .skip(1)
            .map(|l| {
                l.strip_prefix("//! ")
                    .or(l.strip_prefix("//!"))
                    .unwrap_or(l)
            })
            .collect::<Vec<_>>()
            .join("\n");
        let cfg = TopicsConfig::from_toml_str(&toml).unwrap();
        assert_eq!(
            cfg.pose.source().unwrap(),
            PoseSource::Tf {
                parent: "hsa_base",
                child: "hsa_top"
            }
        );
        assert_eq!(cfg.servo.unwrap().joint, "servo_joint");
        assert_eq!(cfg.metadata.damage, "VC A1, HC B3");
        assert_eq!(cfg.pose.tf_static_topics, vec!["/tf_static".to_string()]);
    }

    #[test]
    fn rejects_typos_ambiguity_and_bad_numbers() {
        let base = "[pose]\ntopic = \"/p\"\n[wrench]\ntopic = \"/w\"\n";
        assert!(TopicsConfig::from_toml_str(base).is_ok());
        let e =
            TopicsConfig::from_toml_str(&format!("{base}[time]\ngrid_rate = 5.0\n")).unwrap_err();
        assert!(e.contains("grid_rate"), "{e}");
        let e =
            TopicsConfig::from_toml_str(&format!("{base}[time]\ngrid_hz = -1.0\n")).unwrap_err();
        assert!(e.contains("grid_hz"), "{e}");
        let e = TopicsConfig::from_toml_str(
            "[pose]\ntopic = \"/p\"\nparent = \"a\"\nchild = \"b\"\n[wrench]\ntopic = \"/w\"\n",
        )
        .unwrap_err();
        assert!(e.contains("not both"), "{e}");
        let e = TopicsConfig::from_toml_str("[pose]\ntopic = \"/w\"\n[wrench]\ntopic = \"/w\"\n")
            .unwrap_err();
        assert!(e.contains("mapped twice"), "{e}");
    }
}
