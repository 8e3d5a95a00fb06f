//! Reference wrenches without a force/torque sensor: the gravity wrench of known masses.
//!
//! A mechanism in the field has no F/T sensor under its base, but it can hold a known
//! weight (the paper: "a reference weight picked up by a manipulator"). At rest, whatever
//! the actuators carry reaches the base: the wrench they exert on it, in the base frame
//! with torque about the base origin, is the total gravity wrench of everything they
//! hold, `f = sum_j m_j g`, `tau = sum_j p_j x (m_j g)`, with `p_j` the centre of mass of
//! body j in the base frame (from the measured platform pose) and `g` gravity expressed
//! in the base frame (from how the base is held). This is the same quantity an F/T
//! sensor under the base reads, and the same convention as every actuator wrench in this
//! crate (the wrench on the base), so it can replace the sensor in a
//! [`crate::multi::MultiWindow`].
//!
//! Only quasi-static samples are valid (inertial forces are neglected), and a single
//! orientation of gravity leaves the torque components about gravity's axis (and the
//! horizontal forces) unexcited: the weights of those components are then fitted to a
//! constant. [`PayloadReference::validate`] therefore refuses a zero mass and requires
//! gravity to take at least two directions that differ by a stated angle.

use crate::{LeapError, Pose, Wrench};
use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

/// Standard gravity (m/s^2).
pub const STANDARD_GRAVITY_MPS2: f64 = 9.80665;

/// A rigid body carried by the platform.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PointMass {
    pub mass_kg: f64,
    /// Centre of mass in the platform frame (m).
    pub com_in_platform_m: [f64; 3],
}

/// The gravity wrench of `bodies` on the base, for a platform pose `t_base_platform` and
/// gravity `g_in_base_mps2` expressed in the base frame.
pub fn gravity_wrench_on_base(
    bodies: &[PointMass],
    t_base_platform: &Pose,
    g_in_base_mps2: &Vector3<f64>,
) -> Wrench {
    let mut f = Vector3::zeros();
    let mut tau = Vector3::zeros();
    for b in bodies {
        let c = b.com_in_platform_m;
        let p = t_base_platform * Point3::new(c[0], c[1], c[2]);
        let fb = g_in_base_mps2 * b.mass_kg;
        f += fb;
        tau += p.coords.cross(&fb);
    }
    [f.x, f.y, f.z, tau.x, tau.y, tau.z]
}

/// A known payload and the mechanism's own platform, as a reference for adaptation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PayloadReference {
    /// The payload held (a known weight); its mass must be positive.
    pub payload: PointMass,
    /// The platform itself (its weight is carried by the actuators too).
    pub platform: PointMass,
    /// Smallest angle (rad) between two gravity directions for the orientations to count
    /// as different (default 0.2 rad, about 11 degrees).
    #[serde(default = "default_min_orientation_change")]
    pub min_orientation_change_rad: f64,
}

fn default_min_orientation_change() -> f64 {
    0.2
}

impl PayloadReference {
    /// Checks masses and centres of mass; `what` names the input (e.g. the file).
    pub fn validate(&self, what: &str) -> Result<(), LeapError> {
        for (name, b) in [("payload", &self.payload), ("platform", &self.platform)] {
            if !b.mass_kg.is_finite() || b.mass_kg < 0.0 {
                return Err(LeapError::invalid(
                    format!("{what}: {name}.mass_kg"),
                    format!("{} is not a mass (kg, >= 0)", b.mass_kg),
                ));
            }
            if b.com_in_platform_m.iter().any(|v| !v.is_finite()) {
                return Err(LeapError::invalid(
                    format!("{what}: {name}.com_in_platform_m"),
                    "non-finite coordinate",
                ));
            }
        }
        if self.payload.mass_kg <= 0.0 {
            return Err(LeapError::invalid(
                format!("{what}: payload.mass_kg"),
                "the payload's mass must be positive: a zero payload carries no reference",
            ));
        }
        if !(self.min_orientation_change_rad.is_finite() && self.min_orientation_change_rad > 0.0) {
            return Err(LeapError::invalid(
                format!("{what}: min_orientation_change_rad"),
                "must be a positive angle",
            ));
        }
        Ok(())
    }

    /// Reference wrenches for samples of platform poses, each with the gravity vector in
    /// the base frame it was held under. Errors on a zero mass, a non-finite gravity, or
    /// gravity that never changes direction by `min_orientation_change_rad`.
    pub fn reference_wrenches(
        &self,
        t_base_platform: &[Pose],
        g_in_base_mps2: &[Vector3<f64>],
        what: &str,
    ) -> Result<Vec<Wrench>, LeapError> {
        self.validate(what)?;
        if t_base_platform.len() != g_in_base_mps2.len() {
            return Err(LeapError::dim(
                format!("{what}: gravity vectors vs platform poses"),
                t_base_platform.len(),
                g_in_base_mps2.len(),
            ));
        }
        if t_base_platform.is_empty() {
            return Err(LeapError::invalid(what, "no samples"));
        }
        for (i, g) in g_in_base_mps2.iter().enumerate() {
            if let Some(bad) = g.iter().find(|v| !v.is_finite()) {
                return Err(LeapError::NonFinite {
                    what: format!("{what}: gravity vector"),
                    index: i,
                    value: *bad,
                });
            }
            if g.norm() < 1e-6 {
                return Err(LeapError::invalid(
                    format!("{what}: gravity vector of sample {i}"),
                    "zero gravity carries no reference",
                ));
            }
        }
        let spread = orientation_spread_rad(g_in_base_mps2);
        if spread < self.min_orientation_change_rad {
            return Err(LeapError::invalid(
                format!("{what}: orientations"),
                format!(
                    "gravity directions differ by at most {spread:.3} rad (< {:.3} rad): hold the \
                     payload in several orientations, or the horizontal forces and the torque \
                     about gravity are never excited",
                    self.min_orientation_change_rad
                ),
            ));
        }
        let bodies = [self.payload.clone(), self.platform.clone()];
        Ok(t_base_platform
            .iter()
            .zip(g_in_base_mps2)
            .map(|(t, g)| gravity_wrench_on_base(&bodies, t, g))
            .collect())
    }
}

/// Largest angle between any gravity direction and the first one (rad).
pub fn orientation_spread_rad(g: &[Vector3<f64>]) -> f64 {
    let Some(g0) = g.first() else { return 0.0 };
    g.iter().map(|v| g0.angle(v)).fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Isometry3;

    fn reference() -> PayloadReference {
        PayloadReference {
            payload: PointMass {
                mass_kg: 0.2,
                com_in_platform_m: [0.0, 0.01, 0.03],
            },
            platform: PointMass {
                mass_kg: 0.4,
                com_in_platform_m: [0.0, 0.0, 0.0],
            },
            min_orientation_change_rad: 0.2,
        }
    }

    #[test]
    fn gravity_wrench_matches_a_hand_computed_case() {
        // Platform 0.1 m above the base, turned 90 degrees about z: the payload's COM
        // (0, 0.01, 0.03) in the platform is (-0.01, 0, 0.13) in the base.
        let t = Isometry3::new(
            Vector3::new(0.0, 0.0, 0.1),
            Vector3::new(0.0, 0.0, std::f64::consts::FRAC_PI_2),
        );
        let g = Vector3::new(0.0, 0.0, -10.0);
        let r = reference();
        let w = gravity_wrench_on_base(std::slice::from_ref(&r.payload), &t, &g);
        // f = (0, 0, -2); tau = p x f = (-0.01, 0, 0.13) x (0, 0, -2) = (0*-2 - 0.13*0,
        //   0.13*0 - (-0.01)(-2), 0) = (0, -0.02, 0).
        let expect = [0.0, 0.0, -2.0, 0.0, -0.02, 0.0];
        for c in 0..6 {
            assert!((w[c] - expect[c]).abs() < 1e-12, "component {c}: {w:?}");
        }
        // The platform's weight adds along gravity, through the platform origin.
        let both = r
            .reference_wrenches(&[t, t], &[g, Vector3::new(10.0, 0.0, 0.0)], "test")
            .unwrap();
        assert!((both[0][2] + 6.0).abs() < 1e-12);
        assert!((both[0][4] + 0.02).abs() < 1e-12);
        assert!((both[1][0] - 6.0).abs() < 1e-12);
    }

    #[test]
    fn bad_payloads_are_refused_naming_the_field() {
        let t = [Isometry3::identity(); 2];
        let g = [Vector3::new(0.0, 0.0, -9.8), Vector3::new(0.0, 3.0, -9.0)];
        let mut r = reference();
        r.payload.mass_kg = 0.0;
        let e = r.reference_wrenches(&t, &g, "payload.toml").unwrap_err();
        assert!(e.to_string().contains("payload.mass_kg"), "{e}");
        let r = reference();
        let same = [Vector3::new(0.0, 0.0, -9.8); 2];
        let e = r.reference_wrenches(&t, &same, "payload.toml").unwrap_err();
        assert!(e.to_string().contains("orientations"), "{e}");
        let e = r
            .reference_wrenches(&t, &g[..1], "payload.toml")
            .unwrap_err();
        assert!(e.to_string().contains("gravity vectors"), "{e}");
        assert!(r.reference_wrenches(&t, &g, "payload.toml").is_ok());
    }
}
