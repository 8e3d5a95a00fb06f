//! A built mechanism: the file's numbers turned into anchor points and mount
//! frames, validated, with the rest pose of the platform.
//!
//! # The reading of the paper's parameters
//! * Corners: `corners` (3) lower corners at `first_lower_corner_rad + k 2pi/3`,
//!   upper corners half-way between them (60, 180, 300 deg). Each corner holds
//!   two anchors at `corner +- a` (radius `r`).
//! * Pairing: HSA `2j` runs from lower anchor `corner_j + a_l` to upper anchor
//!   `upper_corner_j - a_u`, HSA `2j+1` from `corner_{j+1} - a_l` to
//!   `upper_corner_j + a_u` (the usual 6-6 Stewart pairing: the two HSAs of an
//!   upper corner lean towards each other). With the paper's numbers every HSA
//!   then spans 17.5 mm horizontally and 65.7 mm vertically at its 68 mm rest
//!   length: an inclination of 0.2603 rad, which is the paper's tilt 0.26 rad.
//! * Tilt: the mounts are machined so that a straight HSA meets them square, so
//!   a mount's axis is the rest HSA's axis. The file's `tilt_*` is checked
//!   against it (an impossible mount would bend every HSA at rest).
//! * Camber: the clocking of each HSA about its own axis in its mounts (where
//!   strut A faces), measured from the direction of the HSA's horizontal span,
//!   in each platform's own view (the lower platform looking up, the upper one
//!   looking down, which flips the sign). A relaxed HSA therefore needs
//!   `c_u = -c_l`, which the paper's -0.26 / +0.26 satisfy; a mismatch would be
//!   a pre-twist at servo zero and is refused. The camber changes no
//!   kinematics, only which of a damaged HSA's struts faces where.
//! * Heights: the paper gives 115 mm total; the split into the lower anchor
//!   plane's height above the F/T frame and the platform's thickness is ours.
//!
//! # Frames
//! Base frame (= F/T sensor frame): origin on the wrist axis at the sensor,
//! z up along the wrist. Platform frame: origin on the axis at the platform's
//! top face. Mount frame of HSA i: origin at its lower anchor, z along the
//! rest HSA. Actuator frame (what LEAP sees as the HSA's base): the mount frame
//! turned by the servo about z. Top-mount frame: fixed in the platform,
//! coinciding at rest with the mount frame moved by the rest length along z.

use std::path::Path;

use nalgebra::{Isometry3, Matrix6, Point3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::MechanismError;
use crate::file::{MechanismFile, PoseEntry, SlotHandedness};
use crate::kinematics;

/// Tolerance of the tilt check [rad].
pub const TILT_TOLERANCE_RAD: f64 = 0.05;
/// Tolerance of the camber (pre-twist) check [rad].
pub const CAMBER_TOLERANCE_RAD: f64 = 0.02;
/// Tolerance of the overall-height check [m].
pub const HEIGHT_TOLERANCE_M: f64 = 0.005;
/// Smallest accepted reciprocal condition number of the rigid leg Jacobian
/// at rest (moments scaled by the upper radius): below it the arrangement is
/// (near) singular and cannot hold the platform in some direction.
pub const MIN_RECIPROCAL_CONDITION: f64 = 1e-3;

/// A validated HSA parallel mechanism. Serialises as its [`MechanismFile`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "MechanismFile", into = "MechanismFile")]
pub struct Mechanism {
    file: MechanismFile,
    lower_anchor_in_base_m: Vec<Vector3<f64>>,
    upper_anchor_in_platform_m: Vec<Vector3<f64>>,
    t_base_mount: Vec<Isometry3<f64>>,
    t_platform_top_mount: Vec<Isometry3<f64>>,
    t_base_platform_rest: Isometry3<f64>,
}

impl TryFrom<MechanismFile> for Mechanism {
    type Error = MechanismError;
    fn try_from(file: MechanismFile) -> Result<Self, Self::Error> {
        Mechanism::from_file(file, "mechanism")
    }
}

impl From<Mechanism> for MechanismFile {
    fn from(m: Mechanism) -> Self {
        m.file
    }
}

pub(crate) fn pose_of(entry: &PoseEntry) -> Isometry3<f64> {
    let [x, y, z] = entry.xyz_m;
    let [r, p, yw] = entry.rpy_rad;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(r, p, yw),
    )
}

fn azimuth(angle: f64, radius: f64, z: f64) -> Vector3<f64> {
    Vector3::new(radius * angle.cos(), radius * angle.sin(), z)
}

impl Mechanism {
    /// The paper's wrist, the default mechanism.
    pub fn paper_wrist() -> Mechanism {
        Mechanism::from_file(MechanismFile::paper_wrist(), "built-in paper wrist")
            .expect("the built-in paper wrist is a valid mechanism")
    }

    /// The same mechanism with every slot of handedness `h`. A LEAP model knows
    /// only HSAs of the handedness it was trained on (a mirror image twists the
    /// other way as it extends), so a study pairs a wrist with its campaign's.
    pub fn with_handedness(&self, h: SlotHandedness) -> Result<Mechanism, MechanismError> {
        let mut file = self.file.clone();
        for slot in &mut file.slots {
            slot.handedness = h;
        }
        Mechanism::from_file(file, "mechanism with one handedness")
    }

    /// Read a TOML mechanism file.
    pub fn load(path: &Path) -> Result<Mechanism, MechanismError> {
        let text = leap_data::read_text_capped(path, 16 << 20).map_err(|e| MechanismError::Io {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        Mechanism::from_toml_str(&text, &path.display().to_string())
    }

    /// Parse TOML text; `origin` names the text in errors (a path, "stdin").
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Mechanism, MechanismError> {
        let file: MechanismFile = toml::from_str(text).map_err(|e| MechanismError::Parse {
            origin: origin.to_string(),
            message: e.to_string().trim_end().to_string(),
        })?;
        Mechanism::from_file(file, origin)
    }

    /// The mechanism as TOML (what `load` reads back).
    pub fn to_toml_string(&self) -> String {
        toml::to_string_pretty(&self.file).expect("a mechanism file serialises to TOML")
    }

    /// Validate a parsed file and derive the anchor points and mount frames.
    pub fn from_file(file: MechanismFile, origin: &str) -> Result<Mechanism, MechanismError> {
        let err = |field: &str, message: String| MechanismError::Field {
            origin: origin.to_string(),
            field: field.to_string(),
            message,
        };
        let g = &file.geometry;
        let positive = |field: &str, v: f64| -> Result<(), MechanismError> {
            if !v.is_finite() || v <= 0.0 {
                return Err(err(
                    field,
                    format!("must be a positive finite number, got {v}"),
                ));
            }
            Ok(())
        };
        let finite = |field: &str, v: f64| -> Result<(), MechanismError> {
            if !v.is_finite() {
                return Err(err(field, format!("must be finite, got {v}")));
            }
            Ok(())
        };
        if g.corners < 3 {
            return Err(err(
                "geometry.corners",
                format!(
                    "a platform held by HSAs needs at least 3 corners (6 HSAs), got {}",
                    g.corners
                ),
            ));
        }
        if file.slots.len() != 2 * g.corners {
            return Err(err(
                "slots",
                format!(
                    "{} corners take {} HSA slots (two per corner), the file lists {}",
                    g.corners,
                    2 * g.corners,
                    file.slots.len()
                ),
            ));
        }
        positive("geometry.r_lower_m", g.r_lower_m)?;
        positive("geometry.r_upper_m", g.r_upper_m)?;
        positive("geometry.base_diameter_m", g.base_diameter_m)?;
        positive("geometry.height_m", g.height_m)?;
        finite("geometry.first_lower_corner_rad", g.first_lower_corner_rad)?;
        finite("geometry.tilt_lower_rad", g.tilt_lower_rad)?;
        finite("geometry.tilt_upper_rad", g.tilt_upper_rad)?;
        finite("geometry.camber_lower_rad", g.camber_lower_rad)?;
        finite("geometry.camber_upper_rad", g.camber_upper_rad)?;
        finite("geometry.lower_anchor_height_m", g.lower_anchor_height_m)?;
        finite("geometry.platform_thickness_m", g.platform_thickness_m)?;
        let half_sector = std::f64::consts::PI / g.corners as f64;
        // Anchors of one corner coincide at a = 0; anchors of neighbouring
        // corners coincide at a = pi / corners.
        for (field, a, r) in [
            ("geometry.a_lower_rad", g.a_lower_rad, g.r_lower_m),
            ("geometry.a_upper_rad", g.a_upper_rad, g.r_upper_m),
        ] {
            finite(field, a)?;
            let gap_m = (2.0 * a.min(half_sector - a)).min(2.0 * half_sector) * r;
            if a <= 0.0 || a >= half_sector || gap_m < 1.0e-3 {
                return Err(err(
                    field,
                    format!(
                        "anchors coincide or cross: the angle must lie in (0, {half_sector:.4}) rad with anchors at least 1 mm apart, got {a} rad ({:.2} mm apart)",
                        gap_m.max(0.0) * 1e3
                    ),
                ));
            }
        }
        if 2.0 * g.r_lower_m >= g.base_diameter_m {
            return Err(err(
                "geometry.r_lower_m",
                format!(
                    "the lower anchors (radius {} m) do not fit inside the base of diameter {} m",
                    g.r_lower_m, g.base_diameter_m
                ),
            ));
        }
        let s = &file.servo;
        finite("servo.min_rad", s.min_rad)?;
        finite("servo.max_rad", s.max_rad)?;
        if s.min_rad >= s.max_rad {
            return Err(err(
                "servo.max_rad",
                format!("must exceed servo.min_rad ({} >= {})", s.min_rad, s.max_rad),
            ));
        }
        if s.min_rad > 0.0 || s.max_rad < 0.0 {
            return Err(err(
                "servo.min_rad",
                format!(
                    "the servo range [{}, {}] must contain 0, the angle at which the HSAs were assembled relaxed",
                    s.min_rad, s.max_rad
                ),
            ));
        }
        positive("servo.full_stroke_s", s.full_stroke_s)?;
        positive("servo.hsa_travel_m", s.hsa_travel_m)?;
        let p = &file.platform;
        if !p.mass_kg.is_finite() || p.mass_kg < 0.0 {
            return Err(err(
                "platform.mass_kg",
                format!("must be >= 0 and finite, got {}", p.mass_kg),
            ));
        }
        for (k, v) in p.com_in_platform_m.iter().enumerate() {
            finite(&format!("platform.com_in_platform_m[{k}]"), *v)?;
        }
        finite("platform.wrist_mass_kg", p.wrist_mass_kg)?;
        let c = &file.camera;
        positive("camera.tag_size_m", c.tag_size_m)?;
        positive("camera.rate_hz", c.rate_hz)?;
        for (name, e) in [
            ("camera.camera_in_base", &c.camera_in_base),
            ("camera.tag_in_platform", &c.tag_in_platform),
        ] {
            if e.xyz_m
                .iter()
                .chain(e.rpy_rad.iter())
                .any(|v| !v.is_finite())
            {
                return Err(err(name, "has a non-finite number".into()));
            }
        }
        for (i, slot) in file.slots.iter().enumerate() {
            positive(&format!("slots[{i}].rest_length_m"), slot.rest_length_m)?;
        }
        if (g.camber_upper_rad + g.camber_lower_rad).abs() > CAMBER_TOLERANCE_RAD {
            return Err(err(
                "geometry.camber_upper_rad",
                format!(
                    "a relaxed HSA needs camber_upper = -camber_lower ({}), got {}: the HSAs would be pre-twisted by {:.3} rad at servo zero",
                    -g.camber_lower_rad,
                    g.camber_upper_rad,
                    g.camber_upper_rad + g.camber_lower_rad
                ),
            ));
        }

        // Anchor points.
        let n = file.slots.len();
        let sector = 2.0 * half_sector;
        let mut lower = Vec::with_capacity(n);
        let mut upper = Vec::with_capacity(n);
        for j in 0..g.corners {
            let lc = g.first_lower_corner_rad + j as f64 * sector;
            let uc = lc + half_sector;
            lower.push(azimuth(
                lc + g.a_lower_rad,
                g.r_lower_m,
                g.lower_anchor_height_m,
            ));
            upper.push(azimuth(
                uc - g.a_upper_rad,
                g.r_upper_m,
                -g.platform_thickness_m,
            ));
            lower.push(azimuth(
                lc + sector - g.a_lower_rad,
                g.r_lower_m,
                g.lower_anchor_height_m,
            ));
            upper.push(azimuth(
                uc + g.a_upper_rad,
                g.r_upper_m,
                -g.platform_thickness_m,
            ));
        }
        // The HSAs must reach: horizontal span shorter than the rest length,
        // with a usable vertical height.
        for i in 0..n {
            let span = (lower[i].xy() - upper[i].xy()).norm();
            let l = file.slots[i].rest_length_m;
            if span >= 0.9 * l {
                return Err(err(
                    &format!("slots[{i}].rest_length_m"),
                    format!(
                        "the HSA cannot reach: its anchors are {:.1} mm apart horizontally, its rest length {:.1} mm leaves it nearly flat",
                        span * 1e3,
                        l * 1e3
                    ),
                ));
            }
        }
        // Rest pose: rigid FK with every HSA at its rest length, started
        // upright above the base.
        let span0 = (lower[0].xy() - upper[0].xy()).norm();
        let l0 = file.slots[0].rest_length_m;
        let z0 =
            g.lower_anchor_height_m + (l0 * l0 - span0 * span0).sqrt() + g.platform_thickness_m;
        let start = Isometry3::translation(0.0, 0.0, z0);
        let rest_lengths: Vec<f64> = file.slots.iter().map(|s| s.rest_length_m).collect();
        let rest =
            kinematics::solve_leg_lengths(&lower, &upper, &rest_lengths, &start).map_err(|e| {
                err(
                    "slots",
                    format!("no platform pose gives every HSA its rest length: {e}"),
                )
            })?;
        // Singular arrangement?
        let jac = kinematics::leg_jacobian(&lower, &upper, &rest);
        let scale = g.r_upper_m;
        let jac_scaled = Matrix6::from_fn(|r, c| {
            if c < 3 {
                jac[(r, c)]
            } else {
                jac[(r, c)] / scale
            }
        });
        let sv = jac_scaled.singular_values();
        let rcond = sv.min() / sv.max();
        if rcond.is_nan() || rcond < MIN_RECIPROCAL_CONDITION {
            return Err(err(
                "geometry",
                format!(
                    "singular arrangement: the HSAs' lines cannot hold the platform in every direction (reciprocal condition {rcond:.2e} < {MIN_RECIPROCAL_CONDITION:e})"
                ),
            ));
        }
        // Tilt: inclination of the rest HSAs.
        let mut t_base_mount = Vec::with_capacity(n);
        let mut t_platform_top_mount = Vec::with_capacity(n);
        for i in 0..n {
            let u_base = rest * Point3::from(upper[i]);
            let axis = (u_base.coords - lower[i]).normalize();
            let incl = axis.z.clamp(-1.0, 1.0).acos();
            for (field, t) in [
                ("geometry.tilt_lower_rad", g.tilt_lower_rad),
                ("geometry.tilt_upper_rad", g.tilt_upper_rad),
            ] {
                if (incl - t).abs() > TILT_TOLERANCE_RAD {
                    return Err(err(
                        field,
                        format!(
                            "HSA {i} is inclined {incl:.4} rad at rest; a mount tilted {t} rad would bend it (tolerance {TILT_TOLERANCE_RAD} rad)"
                        ),
                    ));
                }
            }
            // Clocking reference: the HSA's horizontal span direction, made
            // orthogonal to its axis, then turned by the camber.
            let horiz = Vector3::new(axis.x, axis.y, 0.0);
            let reference = if horiz.norm() > 1e-9 {
                horiz
            } else {
                lower[i].xy().push(0.0) * -1.0
            };
            let x0 = (reference - axis * axis.dot(&reference)).normalize();
            let rot0 = UnitQuaternion::from_basis_unchecked(&[x0, axis.cross(&x0), axis]);
            let rot =
                rot0 * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), g.camber_lower_rad);
            let mount = Isometry3::from_parts(Translation3::from(lower[i]), rot);
            let l = file.slots[i].rest_length_m;
            let top_in_base = mount * Isometry3::translation(0.0, 0.0, l);
            t_platform_top_mount.push(rest.inverse() * top_in_base);
            t_base_mount.push(mount);
        }
        let height = rest.translation.vector.z;
        if (height - g.height_m).abs() > HEIGHT_TOLERANCE_M {
            return Err(err(
                "geometry.height_m",
                format!(
                    "the other numbers give a rest height of {:.1} mm (anchor plane {:.1} mm + HSAs + platform {:.1} mm), not {:.1} mm",
                    height * 1e3,
                    g.lower_anchor_height_m * 1e3,
                    g.platform_thickness_m * 1e3,
                    g.height_m * 1e3
                ),
            ));
        }
        Ok(Mechanism {
            file,
            lower_anchor_in_base_m: lower,
            upper_anchor_in_platform_m: upper,
            t_base_mount,
            t_platform_top_mount,
            t_base_platform_rest: rest,
        })
    }

    /// The file this mechanism was built from.
    pub fn file(&self) -> &MechanismFile {
        &self.file
    }

    pub fn name(&self) -> &str {
        &self.file.name
    }

    pub fn actuator_count(&self) -> usize {
        self.file.slots.len()
    }

    pub fn platform_mass_kg(&self) -> f64 {
        self.file.platform.mass_kg
    }

    pub fn platform_com_m(&self) -> Vector3<f64> {
        Vector3::from(self.file.platform.com_in_platform_m)
    }

    pub fn handedness(&self, i: usize) -> SlotHandedness {
        self.file.slots[i].handedness
    }

    pub fn rest_length_m(&self, i: usize) -> f64 {
        self.file.slots[i].rest_length_m
    }

    /// Servo range `[min, max]` [rad].
    pub fn servo_range_rad(&self) -> (f64, f64) {
        (self.file.servo.min_rad, self.file.servo.max_rad)
    }

    /// The servos' speed limit [rad/s]: full range over the full-stroke time.
    pub fn servo_speed_rad_s(&self) -> f64 {
        (self.file.servo.max_rad - self.file.servo.min_rad) / self.file.servo.full_stroke_s
    }

    /// HSA length change per radian of servo, the rigid IK's transmission [m/rad].
    pub fn travel_per_rad_m(&self) -> f64 {
        self.file.servo.hsa_travel_m / (self.file.servo.max_rad - self.file.servo.min_rad)
    }

    pub fn lower_anchor_in_base_m(&self, i: usize) -> Vector3<f64> {
        self.lower_anchor_in_base_m[i]
    }

    pub fn upper_anchor_in_platform_m(&self, i: usize) -> Vector3<f64> {
        self.upper_anchor_in_platform_m[i]
    }

    /// Fixed mount frame of HSA i's base (servo at zero), base frame.
    pub fn t_base_mount(&self, i: usize) -> Isometry3<f64> {
        self.t_base_mount[i]
    }

    /// Top-mount frame of HSA i, fixed in the platform frame.
    pub fn t_platform_top_mount(&self, i: usize) -> Isometry3<f64> {
        self.t_platform_top_mount[i]
    }

    /// Frame LEAP sees as actuator i's base: its base mount turned by the
    /// servo angle about the HSA axis, in the wrist base (= F/T) frame. A
    /// wrench predicted in this frame goes to the F/T frame with
    /// [`kinematics::transport_wrench`].
    pub fn t_base_actuator(&self, i: usize, servo_rad: f64) -> Isometry3<f64> {
        self.t_base_mount[i] * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), servo_rad)
    }

    /// HSA i's top mount in the base frame for a platform pose.
    pub fn t_base_top_mount(&self, i: usize, t_base_platform: &Isometry3<f64>) -> Isometry3<f64> {
        t_base_platform * self.t_platform_top_mount[i]
    }

    /// Per-actuator input of LEAP for a platform pose: the top mount in the
    /// servo-turned base frame, `T_{actuator}^{top}` (the lattice twist is the
    /// top's twist minus the servo angle, as the single-HSA twin defines it).
    pub fn actuator_inputs(
        &self,
        t_base_platform: &Isometry3<f64>,
        servo_rad: &[f64],
    ) -> Vec<Isometry3<f64>> {
        (0..self.actuator_count())
            .map(|i| {
                let servo = servo_rad.get(i).copied().unwrap_or(0.0);
                self.t_base_actuator(i, servo).inverse() * self.t_base_top_mount(i, t_base_platform)
            })
            .collect()
    }

    /// Platform pose with every servo at zero (every HSA at its rest length).
    pub fn rest_platform_pose(&self) -> Isometry3<f64> {
        self.t_base_platform_rest
    }

    /// Camera frame in the base frame.
    pub fn t_base_camera(&self) -> Isometry3<f64> {
        pose_of(&self.file.camera.camera_in_base)
    }

    /// AprilTag frame in the platform frame.
    pub fn t_platform_tag(&self) -> Isometry3<f64> {
        pose_of(&self.file.camera.tag_in_platform)
    }

    /// Platform pose from the camera's tag detection `T_camera_tag`.
    pub fn platform_from_tag(&self, t_camera_tag: &Isometry3<f64>) -> Isometry3<f64> {
        self.t_base_camera() * t_camera_tag * self.t_platform_tag().inverse()
    }

    /// Rigid leg lengths (anchor to anchor) for a platform pose [m].
    pub fn leg_lengths_m(&self, t_base_platform: &Isometry3<f64>) -> Vec<f64> {
        kinematics::leg_lengths(
            &self.lower_anchor_in_base_m,
            &self.upper_anchor_in_platform_m,
            t_base_platform,
        )
    }
}
