//! Typed errors of reading, writing and planning with recordings. Each names the recording
//! file, and the channel where one is involved: the texts are part of the interface (tests
//! lock them).

use std::path::PathBuf;

/// Reading or writing a recording failed.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: not an MCAP file (it does not start with the MCAP magic bytes)", path.display())]
    NotMcap { path: PathBuf },
    #[error("{}: truncated MCAP file: no summary at its end (the recording did not finish: was smrun killed?); {}", path.display(), describe_cut(*messages, last_channel.as_deref()))]
    Truncated {
        path: PathBuf,
        /// Complete messages before the cut.
        messages: u64,
        /// Channel of the last complete message.
        last_channel: Option<String>,
    },
    #[error("{}: not a SpatialMind recording: {why}", path.display())]
    Foreign { path: PathBuf, why: String },
    #[error("{}: {}{detail}", path.display(), channel.as_ref().map(|c| format!("channel \"{c}\": ")).unwrap_or_default())]
    Corrupt {
        path: PathBuf,
        channel: Option<String>,
        detail: String,
    },
    #[error("{}: writing the recording: {source}", path.display())]
    Write {
        path: PathBuf,
        source: mcap::McapError,
    },
    #[error("a message's {what} of {bytes} bytes is too large to record")]
    TooLarge { what: &'static str, bytes: u64 },
    #[error("encoding recording metadata: {0}")]
    Encode(serde_json::Error),
}

fn describe_cut(messages: u64, last: Option<&str>) -> String {
    match last {
        Some(c) => format!("{messages} complete messages, the last on channel \"{c}\""),
        None => "no complete message".to_string(),
    }
}

/// Why a replay cannot start: every problem found, one per line, each naming the recording
/// and the channel.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{}", problems.join("\n"))]
pub struct PlanError {
    pub problems: Vec<String>,
}
