//! The paper's 6-DoF soft wrist on the twin: six simulated HSAs between a base
//! (on the arm, with the servos and the F/T sensor under it) and a platform,
//! described by a `leap_mechanism::Mechanism` file.
//!
//! * [`statics`]: the platform's quasi-static equilibrium (Newton on the six
//!   pose coordinates), the base F/T wrench, the per-HSA LEAP inputs.
//! * [`sensors`]: the internal camera reading the AprilTag, servo feedback
//!   through the Pololu Maestro, the base F/T sensor.
//! * [`motion`]: teleoperated servo motions (rigid IK from random targets,
//!   servo speed limit), hand loads on the platform, arm tilts.
//! * [`record`]: recordings at 100 Hz with sensors on, deterministic per seed.
//! * [`rom`]: the simulated range of motion beside the paper's table.
//! * [`coverage`]: do the per-HSA inputs lie inside a single-HSA campaign?
//! * [`reference_check`]: the HSAs' production model against the nonlinear
//!   reference over the poses the wrist puts them through.
//! * [`reference_statics`]: the platform balanced on six reference HSAs.
//! * [`load_ramp`]: both wrists under a growing load, until each folds.

pub mod coverage;
pub mod load_ramp;
pub mod motion;
pub mod record;
pub mod reference_check;
pub mod reference_statics;
pub mod rom;
pub mod sensors;
pub mod statics;

pub use coverage::{input_coverage, CoverageReport};
pub use load_ramp::{load_ramp, LoadRamp, LoadRampConfig, LoadRampStep, MAX_RAMP_STEPS};
pub use motion::{HandLoadConfig, TeleopConfig};
pub use record::{record_wrist, record_wrist_with_progress, WristRecordSpec, WristRecording};
pub use reference_check::{check_wrist, WristCheckConfig, WristReferenceCheck};
pub use reference_statics::{
    rest_equilibria, ReferenceEquilibrium, ReferenceWrist, RestEquilibria,
};
pub use rom::{range_of_motion, RangeOfMotionReport};
pub use sensors::{CameraRigConfig, WristSensorConfig};
pub use statics::{
    slot_handedness, Equilibrium, Payload, WristModel, WristSpec, STANDARD_GRAVITY_MPS2,
};
