//! The crate's typed error: every variant names the file (and, where it applies, the field)
//! so that a user handing in their own scene directory knows what to fix.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// Malformed or incomplete JSON; serde's message names the missing or bad field.
    #[error("{path}: {source}")]
    Json {
        path: PathBuf,
        #[source]
        source: serde_json::Error,
    },
    #[error("{path}: cannot decode or encode image: {source}")]
    Image {
        path: PathBuf,
        #[source]
        source: image::ImageError,
    },
    /// A value that parses but is wrong (out of range, inconsistent with another file).
    #[error("{path}: field `{field}`: {reason}")]
    Invalid {
        path: PathBuf,
        field: String,
        reason: String,
    },
    #[error("{path}: {reason}")]
    Missing { path: PathBuf, reason: String },
    #[error("frame index {index} out of range (scene has {len} frames)")]
    FrameOutOfRange { index: usize, len: usize },
    #[error("layout: {0}")]
    Layout(String),
}

pub type Result<T> = std::result::Result<T, SceneError>;

/// Maps an I/O error on `path` to [`SceneError::Io`].
pub fn io_err(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> SceneError {
    let path = path.into();
    move |source| SceneError::Io { path, source }
}

/// A [`SceneError::Invalid`] naming the file, the field and what was wrong.
pub fn invalid(path: impl Into<PathBuf>, field: &str, reason: impl Into<String>) -> SceneError {
    SceneError::Invalid {
        path: path.into(),
        field: field.to_string(),
        reason: reason.into(),
    }
}
