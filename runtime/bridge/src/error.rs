//! What can stop a bridge. Each names the stream (`node/port`) or the host it concerns.

use std::time::Duration;

use sm_runtime::TransportError;
use sm_zenoh::ZenohError;

#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    #[error("bridge parameters: {0}")]
    Params(String),
    #[error("stream {stream}: {source}")]
    Transport {
        stream: String,
        source: TransportError,
    },
    #[error("stream {stream}: {source}")]
    Zenoh { stream: String, source: ZenohError },
    #[error("{what}: {source}")]
    Link {
        what: String,
        source: sm_zenoh::error::ZenohSourceError,
    },
    #[error(
        "stream {stream}: its producer left without ending the stream (it failed or was killed)"
    )]
    ProducerLeft { stream: String },
    #[error("stream {stream}: host \"{host}\" did not start reading it within {waited:?}")]
    ReaderAbsent {
        stream: String,
        host: String,
        waited: Duration,
    },
    #[error("stream {stream}: nothing arrived from host \"{host}\" within {waited:?}")]
    WriterAbsent {
        stream: String,
        host: String,
        waited: Duration,
    },
    #[error("service {stream}: {detail}")]
    Remote { stream: String, detail: String },
    #[error("stream {stream}: the first message is not the stream's opening ({detail})")]
    BadOpening { stream: String, detail: String },
    #[error("host {hosts} did not join within {waited:?} (this host \"{host}\" {endpoints}); start `smrun GRAPH --host NAME` there")]
    PeersAbsent {
        hosts: String,
        host: String,
        endpoints: String,
        waited: Duration,
    },
    #[error("host \"{host}\" failed: {reason}")]
    PeerFailed { host: String, reason: String },
    #[error("host \"{host}\" left before its graph finished: its smrun was stopped or killed, or the link to it was lost")]
    PeerLeft { host: String },
    #[error("stopped")]
    Stopped,
}

impl BridgeError {
    pub(crate) fn transport(stream: &str) -> impl FnOnce(TransportError) -> BridgeError + '_ {
        move |source| match source {
            TransportError::Stopped => BridgeError::Stopped,
            source => BridgeError::Transport {
                stream: stream.to_string(),
                source,
            },
        }
    }

    pub(crate) fn zenoh(stream: &str) -> impl FnOnce(ZenohError) -> BridgeError + '_ {
        move |source| BridgeError::Zenoh {
            stream: stream.to_string(),
            source,
        }
    }

    /// True for an error that another host's failure explains.
    pub fn is_peer(&self) -> bool {
        matches!(
            self,
            BridgeError::PeerFailed { .. } | BridgeError::PeerLeft { .. }
        )
    }
}
