//! What one simulated HSA is: its specimen (manufacturing deviations), its
//! damages, its glue repairs and its handedness, plus the crate's error type.
//!
//! A repair is an event, not a damage coordinate: the paper keeps repaired HSAs
//! out of training and its damage vector cannot see a glued link. So a spec
//! carries the damages as applied *and* the list of repaired links; the damage
//! vector subtracts the repairs while the mechanics model a glue joint there.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::damage::{DamageCoordinate, DamageKind, DamageState};

/// Which way the top must turn, seen from above (looking down the HSA axis
/// onto the base), for the HSA to extend.
///
/// `CounterClockwise` extends under a positive (right-handed about +z) twist of
/// the top relative to the base; `Clockwise` is its mirror image and extends
/// under a negative twist. The paper's HSA design section says its HSAs are
/// counter-clockwise (its wrist section says clockwise), so that is the default.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Handedness {
    Clockwise,
    #[default]
    CounterClockwise,
}

impl Handedness {
    /// +1 when a positive twist extends the HSA, -1 otherwise.
    pub fn sign(self) -> f64 {
        match self {
            Handedness::CounterClockwise => 1.0,
            Handedness::Clockwise => -1.0,
        }
    }
}

/// A printed HSA: `Ideal` is the nominal design with evenly spaced struts and
/// no deviations; `Seeded(s)` draws its own member thickness, modulus, hinge
/// and geometry deviations from the seed, deterministically.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Specimen {
    Ideal,
    Seeded(u64),
}

/// Everything that decides one HSA's mechanics.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HsaSpec {
    pub specimen: Specimen,
    /// Damages in the order applied (cuts, burns).
    pub damage: DamageState,
    /// Cut links restored with glue; each must be a cut present in `damage`.
    pub repairs: Vec<DamageCoordinate>,
    pub handedness: Handedness,
}

impl HsaSpec {
    /// An undamaged HSA of the default handedness.
    pub fn intact(specimen: Specimen) -> Self {
        HsaSpec {
            specimen,
            damage: DamageState::intact(),
            repairs: Vec::new(),
            handedness: Handedness::default(),
        }
    }

    /// The binary damage vector LEAP sees: the damages minus the repaired
    /// links (a glued link is topologically intact).
    pub fn damage_vector(&self) -> Vec<bool> {
        self.damage.without(&self.repairs).to_vector()
    }

    /// Repairs must be cuts that are present in the damage state, each once.
    pub fn validate(&self) -> Result<(), HsaError> {
        for (i, r) in self.repairs.iter().enumerate() {
            if r.kind == DamageKind::Burn {
                return Err(HsaError::InvalidRepair {
                    coordinate: r.to_string(),
                    reason: "a burn cannot be repaired with glue; only cut links can".into(),
                });
            }
            if !self.damage.contains(*r) {
                return Err(HsaError::InvalidRepair {
                    coordinate: r.to_string(),
                    reason: format!(
                        "the link is not cut in the damage state \"{}\"",
                        self.damage
                    ),
                });
            }
            if self.repairs[..i].contains(r) {
                return Err(HsaError::InvalidRepair {
                    coordinate: r.to_string(),
                    reason: "repaired twice".into(),
                });
            }
        }
        Ok(())
    }
}

/// Errors of the HSA model; each names the offending quantity and value.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum HsaError {
    #[error("invalid repair \"{coordinate}\": {reason}")]
    InvalidRepair { coordinate: String, reason: String },
    #[error("pose {quantity} is not finite ({value})")]
    NonFinite { quantity: String, value: f64 },
    #[error("pose {quantity} = {value} is far outside the physical range [{min}, {max}]")]
    OutOfRange {
        quantity: String,
        value: f64,
        min: f64,
        max: f64,
    },
    #[error("the lattice of \"{damage}\" has no stiffness at twist {twist_deg:.1} deg (mechanism or disconnected part: pivot {pivot} = {value:e})")]
    Singular {
        damage: String,
        twist_deg: f64,
        pivot: usize,
        value: f64,
    },
    #[error("the lattice of \"{damage}\" at twist {twist_deg:.1} deg: {what} could not be factorised (not positive definite)")]
    Factorisation {
        damage: String,
        twist_deg: f64,
        what: String,
    },
    #[error("the nonlinear reference of \"{damage}\" found no equilibrium: {what}")]
    NoEquilibrium { damage: String, what: String },
    #[error("pose is on an ambiguous twist branch: its turn of the top reads as lattice twist {twist_a_deg:.0} deg (elastic energy {energy_a_mj:.2} mJ) or {twist_b_deg:.0} deg ({energy_b_mj:.2} mJ), a turn apart, and neither reading is clearly the lower-energy state; give the twist explicitly (HsaModel::wrench_quasi_static_near) or move the pose away from the overlap")]
    AmbiguousTwist {
        twist_a_deg: f64,
        energy_a_mj: f64,
        twist_b_deg: f64,
        energy_b_mj: f64,
    },
}
