//! The HSA digital twin's runtime: hand-like motions of an HSA's top, the
//! motion-capture and force/torque sensors that record them, recordings at the
//! paper's 360 Hz resampled to 100 Hz, and the paper's training campaign.
//!
//! * [`motion`]: seeded hand-like trajectories (bending, twisting, compression,
//!   extension, buckling, mixtures, pauses) inside the model's physical range.
//! * [`sensors`]: OptiTrack-class pose noise, RFT60-class F/T noise, bias drift
//!   and quantisation.
//! * [`rig`]: what belongs to the bench rather than one recording: bias drift
//!   on the rig's clock (carried across recordings until a tare), cross-talk,
//!   mocap-to-F/T misregistration, stream latency and jitter, occlusions.
//! * [`resample`]: zero-phase anti-alias filter and 360 Hz to 100 Hz conversion.
//! * [`record`]: [`record`] (streaming to a `RowSink`), [`record_segment`] (in
//!   memory) and [`evaluate_wrenches`] (quasi-static, for `leap sim wrench`).
//! * [`events`]: damage events during a recording (cut, burn, repair).
//! * [`campaign`]: the paper's training campaign, [`run_campaign`] to a folder
//!   with a manifest, [`campaign_segments`] in memory.
//! * [`wrist`]: the paper's 6-DoF soft wrist: six twin HSAs on a mechanism
//!   file, the platform's statics, camera / servo / F/T sensors, recordings.
//! * [`tracing`]: the paper's tracing task: a contour, stylus contact with
//!   friction, and the arm's force-steered controller driven by an estimated
//!   wrench.

pub mod campaign;
pub mod error;
pub mod events;
pub mod motion;
pub mod record;
pub mod reference_check;
pub mod resample;
pub mod rig;
pub mod sensors;
pub mod tracing;
pub mod wrist;

pub use campaign::{
    campaign_plan, campaign_plan_from, campaign_segments, campaign_segments_with_progress,
    run_campaign, CampaignItem, CampaignManifest, CampaignPlan, Condition, ManifestItem, Role,
    CAMPAIGN_HANDEDNESS,
};
pub use error::SimError;
pub use events::{DamageAction, DamageEvent, DamageSchedule, Stage, BURN_RAMP_S};
/// Long simulations report through the method's progress hook, so one adaptor
/// (the CLI's bar) serves recordings, campaigns and training alike.
pub use leap_method::{NoProgress, Progress};
pub use motion::{Behaviour, HandCoords, HandTrajectory, MotionConfig, MotionWeights};
pub use record::{
    evaluate_wrenches, record, record_on_model, record_segment, record_segment_with_progress,
    record_with_events, record_with_progress, RecordSpec, RecordStats,
};
pub use resample::{resample_signals, Resampler};
pub use sensors::{SensorConfig, SensorState};
