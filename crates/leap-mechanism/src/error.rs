//! Errors of mechanism files and kinematics: each names the file, the field or
//! the pose that is wrong, and why, so a user editing a copy of the paper's
//! wrist sees which number to change.

use std::path::PathBuf;

use thiserror::Error;

/// What can go wrong with a mechanism.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum MechanismError {
    /// The file could not be read.
    #[error("{path}: cannot read the mechanism file: {message}")]
    Io { path: PathBuf, message: String },
    /// The file is not valid TOML or has a missing / misspelt / mistyped field.
    #[error("{origin}: {message}")]
    Parse { origin: String, message: String },
    /// A field has an impossible value or the geometry it describes is impossible.
    #[error("{origin}: field `{field}`: {message}")]
    Field {
        origin: String,
        field: String,
        message: String,
    },
    /// A platform pose or servo command the mechanism cannot reach.
    #[error("unreachable: {message}")]
    Unreachable { message: String },
    /// Inputs of the wrong length or not finite.
    #[error("invalid input `{what}`: {message}")]
    Input { what: String, message: String },
    /// Numerical forward kinematics did not converge.
    #[error("forward kinematics did not converge after {iterations} iterations (leg-length residual {residual_m:e} m): {message}")]
    NotConverged {
        iterations: usize,
        residual_m: f64,
        message: String,
    },
}
