//! Typed errors of the vision library.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum VisionError {
    #[error(transparent)]
    Onnx(#[from] sm_onnx::OnnxError),
    #[error("cannot read image {path}: {message}")]
    Image { path: PathBuf, message: String },
    #[error("cannot read {path}: {message}")]
    File { path: PathBuf, message: String },
    #[error("invalid input: {0}")]
    Input(String),
    #[error("model `{model}` is unusable for this stage: {message}")]
    Model { model: String, message: String },
}

pub type Result<T, E = VisionError> = std::result::Result<T, E>;

pub(crate) fn input(message: impl Into<String>) -> VisionError {
    VisionError::Input(message.into())
}
