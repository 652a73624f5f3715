//! Typed errors of the perception library.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum PerceiveError {
    #[error(transparent)]
    Onnx(#[from] sm_onnx::OnnxError),
    #[error(transparent)]
    Vision(#[from] sm_vision::VisionError),
    #[error("cannot read image {path}: {message}")]
    Image { path: PathBuf, message: String },
    #[error("cannot read {path}: {message}")]
    File { path: PathBuf, message: String },
    #[error("invalid input: {0}")]
    Input(String),
    #[error("model `{model}` is unusable for this stage: {message}")]
    Model { model: String, message: String },
}

pub type Result<T, E = PerceiveError> = std::result::Result<T, E>;

pub(crate) fn input(message: impl Into<String>) -> PerceiveError {
    PerceiveError::Input(message.into())
}
