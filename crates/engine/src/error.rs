//! Errors the engine reports: bad input that names the offending field, and run-time blow-ups.

use thiserror::Error;

/// Everything that can go wrong in the engine.
#[derive(Debug, Error)]
pub enum EngineError {
    /// A parameter is outside its allowed range.
    #[error("invalid value for `{field}`: {value}; allowed: {allowed}")]
    InvalidParameter {
        /// The parameter's name, as the user would write it.
        field: String,
        /// The offending value, printed.
        value: String,
        /// What would have been accepted.
        allowed: String,
    },
    /// The simulation became unstable.
    #[error("simulation blew up at step {step}: particle with tag {tag} {what}")]
    BlowUp {
        /// Step at which the problem was detected.
        step: u64,
        /// Tag of the first offending particle.
        tag: u32,
        /// What happened to it.
        what: String,
    },
}

impl EngineError {
    /// Shorthand for [`EngineError::InvalidParameter`].
    pub fn invalid(field: impl Into<String>, value: impl std::fmt::Display, allowed: impl Into<String>) -> Self {
        Self::InvalidParameter { field: field.into(), value: value.to_string(), allowed: allowed.into() }
    }
}
