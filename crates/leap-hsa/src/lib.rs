//! The physical model of one Handed Shearing Auxetic (HSA) actuator.
//!
//! Two halves live here. `damage` and `catalogue` give the paper's discrete damage
//! coordinates (54 of them: vertical cuts, horizontal cuts, burns) and its table of
//! 45 real HSAs. The lattice modules build a 3-D frame finite-element model of the
//! lattice, apply cuts, burns and repairs to its members, and condense it to the
//! 6x6 stiffness between the two end caps, so that damage effects come out of the
//! structure instead of out of a formula.
//!
//! * [`spec`]: what one HSA is (specimen, damages, repairs, handedness).
//! * [`lattice`]: its geometry and members at one twist of the auxetic path.
//! * [`frame`]: beam elements, rigid caps, condensation to the 6x6 top stiffness.
//! * [`model`]: the twin itself, pose in, wrench out, with viscoelastic memory.
//! * [`reference`]: the nonlinear (corotational) reference solver the model is checked against.
//! * [`calibration`]: the fitted constants and the procedure that fits them.
//! * [`characterize`]: the paper's spring-constant measurement on simulated HSAs.

pub mod catalogue;
pub mod damage;

pub mod beam_column;
pub mod calibration;
pub mod characterize;
pub mod frame;
pub mod lattice;
pub mod model;
pub mod reference;
pub mod spec;

pub use catalogue::*;
pub use characterize::{characterize, Characterization};
pub use damage::*;
pub use model::{HsaModel, HsaState};
pub use spec::{Handedness, HsaError, HsaSpec, Specimen};
