//! Typed errors of the transport and stage runtime.

use std::time::Duration;

/// Everything that can go wrong while moving messages.
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    #[error("iceoryx2 {op} failed for service '{service}': {detail}")]
    Iceoryx {
        op: &'static str,
        service: String,
        detail: String,
    },
    #[error("invalid iceoryx2 name '{name}': {detail}")]
    InvalidName { name: String, detail: String },
    #[error("timed out after {waited:?} waiting for {what} on service '{service}'")]
    Timeout {
        service: String,
        what: String,
        waited: Duration,
    },
    #[error("stop requested (SIGTERM/SIGINT)")]
    Stopped,
    #[error("port '{0}' is not wired in this node's configuration")]
    NoSuchPort(String),
    #[error("port '{0}' was already taken from the stage context")]
    PortTaken(String),
    #[error("port '{port}' is a {actual} port, not a {expected} port")]
    WrongPortKind {
        port: String,
        expected: &'static str,
        actual: &'static str,
    },
    #[error("could not encode message meta as JSON: {0}")]
    Encode(serde_json::Error),
    #[error("could not decode message meta as {ty}: {source}")]
    Decode {
        ty: &'static str,
        source: serde_json::Error,
    },
    #[error("corrupt message: {0}")]
    CorruptMessage(String),
    #[error("blob of {len} bytes cannot be viewed as {align}-byte-aligned values")]
    Misaligned { len: usize, align: usize },
    #[error("message delivered to {delivered} of {expected} consumers of '{service}' after {waited:?} of retries")]
    Undelivered {
        service: String,
        delivered: usize,
        expected: usize,
        waited: Duration,
    },
    #[error("the server of '{0}' disconnected before answering")]
    ServerGone(String),
    #[error("I/O error on {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
}

impl TransportError {
    pub(crate) fn iox(op: &'static str, service: &str, e: impl std::fmt::Debug) -> Self {
        TransportError::Iceoryx {
            op,
            service: service.to_string(),
            detail: format!("{e:?}"),
        }
    }
}

/// True when `err` (anywhere in its chain) is a stop request, which a stage should treat as a
/// clean, prompt exit rather than a failure.
pub fn is_stop(err: &anyhow::Error) -> bool {
    err.chain().any(|e| {
        matches!(
            e.downcast_ref::<TransportError>(),
            Some(TransportError::Stopped)
        )
    })
}
