//! LEAP: Latent Ensemble Adaptive Proprioception.
//!
//! A damage encoder maps a binary damage vector to a latent Gaussian; a wrench
//! predictor maps (pose features, latent) to a 6-D wrench. After training, the
//! latent means of many sampled damage vectors are clustered into an ensemble of
//! centroids, and adaptation to an unseen damage is a per-component least squares
//! over the ensemble members' predictions. Nothing here knows about HSAs or the
//! simulator: the material enters only through its [`DamageScheme`].
//!
//! Pipeline: [`LeapModel::train`] -> [`LeapModel::build_ensemble`] ->
//! [`LeapModel::save`] / [`LeapModel::load`] -> [`adapt`] on a [`Window`] ->
//! [`predict_adapted`] (batched) or [`AdaptedPredictor`] (one sample at a time).
//! Mechanisms of several actuators on one F/T sensor: [`multi`] (one shared ensemble,
//! per-actuator weights), with references from known payloads in [`reference`].
//! While the actuator works: [`online`] (recursive weights with forgetting, damage-event
//! detection, sensor-fault hold).

// Numeric kernels index several parallel arrays by the same loop variable;
// iterator chains would obscure the formulas they implement.
#![allow(clippy::needless_range_loop)]

pub mod adapt;
pub mod baselines;
pub mod bundle;
mod dense;
#[doc(hidden)]
pub use dense::set_packed_kernel;
pub mod diagnose;
pub mod ensemble;
pub mod error;
pub mod features;
pub mod metrics;
pub mod mlp;
pub mod model;
pub mod multi;
pub mod online;
pub mod predict;
pub mod progress;
pub mod reference;
pub mod scheme;
pub mod step_test;
pub mod synthetic;
pub mod train;
pub mod trust;

#[cfg(test)]
mod gradcheck;

pub use adapt::{
    adapt, solve_ensemble_weights, AdaptConfig, AdaptTimings, Adaptation, EnsembleWeights, Solver,
    WeightSolve, Window,
};
pub use diagnose::{diagnose, Candidate, DamagePrior, DiagnoseConfig, Diagnosis, Nuisance};
pub use ensemble::{Ensemble, EnsembleConfig};
pub use error::LeapError;
pub use features::{pose_features, Normalisation, POSE_FEATURES, WRENCH_DIM};
pub use metrics::{
    component_error_reduction, mae_per_component, mse_per_component, mse_reduction, paper_units,
};
pub use mlp::Activation;
pub use model::{LeapModel, ModelConfig};
pub use multi::{
    adapt_multi, carried_member_outputs, carry_wrench, predict_multi, ActuatorInputs,
    MultiAdaptation, MultiEnsembleWeights, MultiWindow,
};
pub use online::{
    member_rows, DetectedEvent, DetectorConfig, MemberEvaluator, OnlineAdapter, OnlineConfig,
    OnlineStep, SampleStatus, SensorFault,
};
pub use predict::{predict_adapted, AdaptedPredictor};
pub use progress::{NoProgress, Progress};
pub use scheme::DamageScheme;
pub use train::{LabelledRecording, TrainConfig, TrainingSummary};
pub use trust::{
    adapt_guarded, judge_weights, predict_adapted_with_std, GuardConfig, GuardedAdaptation,
    Judgement, Posterior, TrustedWeights, Verdict,
};

/// Transform of the actuator's top in its base frame (metres, radians).
pub type Pose = nalgebra::Isometry3<f64>;
/// `[fx, fy, fz, tx, ty, tz]` in N and N m, at the base, in the base frame.
pub type Wrench = [f64; 6];
