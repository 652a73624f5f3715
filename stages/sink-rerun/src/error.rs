//! Typed errors of the sink. Every error the logger meets is also counted in
//! [`crate::LogStats`], so a caller that chooses to carry on still reports what was lost.

use std::path::PathBuf;

/// Why something could not be logged, or why a recording could not be opened or closed.
#[derive(Debug, thiserror::Error)]
pub enum SinkError {
    /// The mode string or its target is not understood.
    #[error("invalid sink mode: {0}")]
    Mode(String),

    /// `spawn` was asked for but no viewer binary could be found.
    #[error(
        "the Rerun viewer is not installed ({searched}); install the version matching the SDK \
         (0.36.3): run tools/fetch-rerun.sh, or `pip install rerun-sdk==0.36.3`, or put a \
         `rerun` binary on PATH / in $SM_RERUN_BIN"
    )]
    ViewerNotInstalled {
        /// Where the lookup went.
        searched: String,
    },

    /// The Rerun SDK refused to create or use the recording stream.
    #[error("rerun: {0}")]
    Rerun(String),

    /// A payload does not match its header (wrong byte length, non-finite pose, ...).
    #[error("bad payload for {entity}: {reason}")]
    BadPayload {
        /// Entity path that was being logged.
        entity: String,
        /// What is wrong with it.
        reason: String,
    },

    /// Flushing the stream to its sink failed or timed out.
    #[error("flush failed: {0}")]
    Flush(String),

    /// The saved recording is missing or empty after closing.
    #[error("recording {path} was not written: {reason}")]
    NotWritten {
        /// Target file.
        path: PathBuf,
        /// What was found.
        reason: String,
    },
}

impl From<rerun::RecordingStreamError> for SinkError {
    fn from(err: rerun::RecordingStreamError) -> Self {
        SinkError::Rerun(err.to_string())
    }
}
