//! Errors in the caller's input, shared by alignment and memory building.

use thiserror::Error;

/// Errors in the caller's input to the multi-frame functions.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum AlignError {
    #[error("invalid input: {0}")]
    InvalidInput(String),
    #[error("degenerate geometry: {0}")]
    Degenerate(String),
    #[error("nothing to compare: {0}")]
    Empty(String),
    /// A model (XFeat, the image embedder) failed to load or run.
    #[error("model: {0}")]
    Model(String),
}

impl From<sm_vision::VisionError> for AlignError {
    fn from(e: sm_vision::VisionError) -> Self {
        AlignError::Model(e.to_string())
    }
}
