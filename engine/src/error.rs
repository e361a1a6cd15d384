//! Engine errors: bad parameters (named by field) and numerical trouble (named by
//! step, particle and cause). The engine never panics on either.
use thiserror::Error;

#[derive(Clone, Debug, Error, PartialEq)]
pub enum EngineError {
    /// A scene parameter that cannot be built; `field` is its JSON path.
    #[error("{field}: {reason}")]
    Invalid { field: String, reason: String },
    /// The run became numerically unstable and was stopped.
    #[error("unstable at step {step} (t = {time_s:.6e} s), particle {particle}: {cause}")]
    Unstable {
        step: u64,
        time_s: f64,
        particle: usize,
        cause: String,
    },
    /// The driver cancelled the build (its cancel check answered true).
    #[error("cancelled while building the scene")]
    Cancelled,
    /// A checkpoint that does not belong to this scene.
    #[error("checkpoint: {0}")]
    Checkpoint(String),
}

impl EngineError {
    pub fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Self {
        EngineError::Invalid {
            field: field.into(),
            reason: reason.into(),
        }
    }
}

impl From<rockcut_proto::FieldError> for EngineError {
    fn from(e: rockcut_proto::FieldError) -> Self {
        EngineError::Invalid {
            field: e.field,
            reason: e.reason,
        }
    }
}
