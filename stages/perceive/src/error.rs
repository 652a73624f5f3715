//! Typed errors of the perception library: the vision library's, which perception's models
//! share (sm-onnx failures, unreadable images, bad input, unusable models).

pub use sm_vision::{Result, VisionError as PerceiveError};

pub(crate) fn input(message: impl Into<String>) -> PerceiveError {
    PerceiveError::Input(message.into())
}
