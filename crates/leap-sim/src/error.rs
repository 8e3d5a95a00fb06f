//! The simulator's error type: what went wrong, with the input that caused it
//! (which recording, which pose, which file).

use std::path::PathBuf;

use leap_data::DataError;
use leap_hsa::HsaError;
use thiserror::Error;

/// Errors of recordings, evaluations and campaigns.
#[derive(Debug, Error)]
pub enum SimError {
    /// A recording or campaign setting is unusable; names the field and value.
    #[error("invalid simulation settings for \"{what}\": {message}")]
    InvalidSpec { what: String, message: String },
    /// The HSA model could not be built for a spec.
    #[error("cannot build the HSA model of \"{what}\": {source}")]
    Model {
        what: String,
        #[source]
        source: HsaError,
    },
    /// An input pose of `leap sim wrench` is outside the model's range.
    #[error("pose {index} ({pose}): {source}")]
    Pose {
        index: usize,
        pose: String,
        #[source]
        source: HsaError,
    },
    /// Inputs of different lengths.
    #[error("{what}: {message}")]
    Mismatch { what: String, message: String },
    /// The model produced a non-finite wrench (a bug in the physics, not in the
    /// user's data): reported instead of written.
    #[error("non-finite wrench in \"{what}\" at t = {t_s} s: {wrench:?}")]
    NonFinite {
        what: String,
        t_s: f64,
        wrench: [f64; 6],
    },
    /// A dataset file could not be written or read (boxed: `DataError` is
    /// large and errors travel through every `Result` of the crate).
    #[error("{what}: {source}")]
    Data {
        what: String,
        #[source]
        source: Box<DataError>,
    },
    /// The wrist's statics failed: no equilibrium, or one outside an HSA's
    /// physical range (names the servo angles, the pose and the residual).
    #[error("wrist statics: {message}")]
    Statics { message: String },
    /// The wrist's mechanism refused an input (an unreachable pose, a bad file).
    #[error("{what}: {source}")]
    Mechanism {
        what: String,
        #[source]
        source: leap_mechanism::MechanismError,
    },
    /// The campaign folder could not be prepared.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}
