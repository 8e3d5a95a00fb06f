//! The mechanism file: the wrist as data, in the paper's own parameters, so a
//! lab with another HSA mechanism copies `examples/paper_wrist.toml` and edits
//! numbers instead of code. Everything is SI (m, rad, kg, s).
//!
//! The paper describes its wrist with a Stewart platform's four numbers
//! (anchor radii `r_l`, `r_u`; anchor-to-corner angles `a_l`, `a_u`) plus the
//! HSA rest length `l_hsa` and the tilt `t` and camber `c` of each anchor.
//! The reading of those numbers (which anchor pairs with which, what tilt and
//! camber mean) is documented in [`crate::mechanism`] and docs/wrist-mechanics.md.

use serde::{Deserialize, Serialize};

/// A rigid transform written as translation and roll-pitch-yaw (extrinsic
/// x, then y, then z: nalgebra's `from_euler_angles`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseEntry {
    pub xyz_m: [f64; 3],
    pub rpy_rad: [f64; 3],
}

/// Which way the top of an HSA must turn, seen from above, for it to extend.
/// (Kept here, not borrowed from the HSA model, so that this crate describes
/// mechanisms without depending on any actuator model.)
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SlotHandedness {
    Clockwise,
    CounterClockwise,
}

impl SlotHandedness {
    /// +1 when a positive servo angle (base turned right-handed about the HSA
    /// axis, i.e. a negative twist of the top relative to the base) extends
    /// the HSA: true for clockwise HSAs.
    pub fn servo_extension_sign(self) -> f64 {
        match self {
            SlotHandedness::Clockwise => 1.0,
            SlotHandedness::CounterClockwise => -1.0,
        }
    }
}

/// Stewart-style anchor geometry, the paper's Table "Platform Kinematics Parameters".
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GeometryEntry {
    /// Corners per platform (3 for the paper's wrist: six HSAs, two per corner).
    pub corners: usize,
    /// Azimuth of the first lower corner in the base frame; the upper corners
    /// sit half-way between the lower ones.
    pub first_lower_corner_rad: f64,
    /// Lower anchor radius `r_l`.
    pub r_lower_m: f64,
    /// Upper anchor radius `r_u`.
    pub r_upper_m: f64,
    /// Angle from each lower anchor to its corner, `a_l`.
    pub a_lower_rad: f64,
    /// Angle from each upper anchor to its corner, `a_u`.
    pub a_upper_rad: f64,
    /// Tilt of each lower anchor along its side, `t_l`: the inclination of the
    /// mount's axis from vertical, checked against the straight rest HSA.
    pub tilt_lower_rad: f64,
    /// Tilt of each upper anchor, `t_u` (same check).
    pub tilt_upper_rad: f64,
    /// Camber of each lower anchor, `c_l`: how the HSA is clocked about its own
    /// axis in the lower mount (which way strut A faces), from the side direction.
    pub camber_lower_rad: f64,
    /// Camber of each upper anchor, `c_u`, measured looking down from the
    /// upper platform; a relaxed HSA needs `c_u = -c_l`.
    pub camber_upper_rad: f64,
    /// Height of the lower anchor plane above the base (F/T sensor) frame origin.
    pub lower_anchor_height_m: f64,
    /// Height of the platform frame origin (its top face, where tools bolt on)
    /// above the upper anchor plane.
    pub platform_thickness_m: f64,
    /// Overall height of the wrist, F/T frame to platform top, at rest: a
    /// consistency check of the other numbers (tolerance 5 mm).
    pub height_m: f64,
    /// Diameter of the base: the lower anchors must fit inside it.
    pub base_diameter_m: f64,
}

/// One actuator slot (in the order LEAP numbers actuators).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SlotEntry {
    pub handedness: SlotHandedness,
    /// Length of this HSA at rest (servo at zero), `l_hsa`.
    pub rest_length_m: f64,
}

/// The servos twisting each HSA's base.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServoEntry {
    /// Lowest commandable angle; 0 is the angle at which the HSA was assembled relaxed.
    pub min_rad: f64,
    /// Highest commandable angle.
    pub max_rad: f64,
    /// Time for a full stroke min to max (the speed limit).
    pub full_stroke_s: f64,
    /// HSA length change over the full stroke (rigid IK's linear transmission).
    pub hsa_travel_m: f64,
}

/// The moving (upper) platform.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlatformEntry {
    /// Mass carried by the six HSAs: upper plate, bolts, tag (not the wrist's
    /// total, most of which is base and servos).
    pub mass_kg: f64,
    /// Centre of mass in the platform frame.
    pub com_in_platform_m: [f64; 3],
    /// Mass of the whole wrist (informational; the paper's 400 g).
    pub wrist_mass_kg: f64,
}

/// The internal camera and the AprilTag under the platform.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraEntry {
    /// Camera frame in the base frame (optical axis = camera z).
    pub camera_in_base: PoseEntry,
    /// Tag frame in the platform frame.
    pub tag_in_platform: PoseEntry,
    /// Tag edge length (tag25h9, 7.8 mm in the paper).
    pub tag_size_m: f64,
    /// Frame rate.
    pub rate_hz: f64,
}

/// A whole mechanism file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MechanismFile {
    pub name: String,
    pub geometry: GeometryEntry,
    pub servo: ServoEntry,
    pub platform: PlatformEntry,
    pub camera: CameraEntry,
    /// One entry per HSA, `2 * geometry.corners` of them.
    pub slots: Vec<SlotEntry>,
}

impl MechanismFile {
    /// The paper's wrist (Table "Platform Kinematics Parameters" and the
    /// appendix "Soft Wrist Technical Specifications"); where the paper is
    /// silent (heights of the anchor planes, platform mass, camera placement)
    /// the values are this project's reading, documented in docs/wrist-mechanics.md.
    pub fn paper_wrist() -> MechanismFile {
        MechanismFile {
            name: "paper-wrist".into(),
            geometry: GeometryEntry {
                corners: 3,
                first_lower_corner_rad: 0.0,
                r_lower_m: 0.045,
                r_upper_m: 0.029,
                a_lower_rad: 0.7,
                a_upper_rad: 0.15,
                tilt_lower_rad: 0.26,
                tilt_upper_rad: 0.26,
                camber_lower_rad: -0.26,
                camber_upper_rad: 0.26,
                lower_anchor_height_m: 0.030,
                platform_thickness_m: 0.0193,
                height_m: 0.115,
                base_diameter_m: 0.130,
            },
            servo: ServoEntry {
                min_rad: -std::f64::consts::FRAC_PI_2,
                max_rad: std::f64::consts::FRAC_PI_2,
                full_stroke_s: 0.2,
                hsa_travel_m: 0.0072,
            },
            platform: PlatformEntry {
                mass_kg: 0.060,
                com_in_platform_m: [0.0, 0.0, -0.006],
                wrist_mass_kg: 0.400,
            },
            camera: CameraEntry {
                camera_in_base: PoseEntry {
                    xyz_m: [0.0, 0.0, 0.045],
                    rpy_rad: [0.0, 0.0, 0.0],
                },
                tag_in_platform: PoseEntry {
                    xyz_m: [0.0, 0.0, -0.0193],
                    rpy_rad: [0.0, 0.0, 0.0],
                },
                tag_size_m: 0.0078,
                rate_hz: 100.0,
            },
            slots: (0..6)
                .map(|_| SlotEntry {
                    handedness: SlotHandedness::Clockwise,
                    rest_length_m: 0.068,
                })
                .collect(),
        }
    }
}
