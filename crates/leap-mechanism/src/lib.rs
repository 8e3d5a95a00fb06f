//! Rigid-body description of an HSA parallel mechanism, such as the paper's
//! 6-DoF soft wrist: where each HSA's ends are mounted, how a platform pose and
//! the servo angles become each HSA's own base-to-top transform (exactly the
//! input LEAP takes for one HSA), and the rigid kinematics the paper used to
//! command it. No actuator physics lives here (that is `leap-hsa`, and the
//! wrist's statics are in `leap-sim`): a lab with another mechanism describes
//! it in a TOML file and every other crate follows.
//!
//! * [`file`]: the mechanism file's schema and the paper's wrist as default.
//! * [`mechanism`]: validation (impossible geometry names the field), anchor
//!   points, mount and actuator frames, per-HSA inputs.
//! * [`kinematics`]: rigid inverse / forward kinematics, range of motion,
//!   wrench transport.

pub mod error;
pub mod file;
pub mod kinematics;
pub mod mechanism;

pub use error::MechanismError;
pub use file::{
    CameraEntry, GeometryEntry, MechanismFile, PlatformEntry, PoseEntry, ServoEntry, SlotEntry,
    SlotHandedness,
};
pub use kinematics::{
    apply_increment, displaced, increment_between, transport_wrench, RangeOfMotion,
};
pub use mechanism::Mechanism;
