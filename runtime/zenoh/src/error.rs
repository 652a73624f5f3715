//! Errors of the Zenoh link. Each names the key expression (the edge) it happened on, since a
//! process may carry several edges over one link.

use crate::wire::WireError;

/// Zenoh's own error type (a boxed error).
pub type ZenohSourceError = zenoh::Error;

#[derive(Debug, thiserror::Error)]
pub enum ZenohError {
    #[error("zenoh link configuration: {0}")]
    Config(String),
    #[error("opening a zenoh session ({what}): {source}")]
    Open {
        what: String,
        source: ZenohSourceError,
    },
    #[error("declaring the zenoh {what} of '{key_expr}': {source}")]
    Declare {
        what: &'static str,
        key_expr: String,
        source: ZenohSourceError,
    },
    #[error("sending on '{key_expr}': {source}")]
    Send {
        key_expr: String,
        source: ZenohSourceError,
    },
    #[error("message for '{key_expr}' does not encode: {source}")]
    Encode { key_expr: String, source: WireError },
    #[error("message on '{key_expr}' does not decode: {source}")]
    Decode { key_expr: String, source: WireError },
    #[error(
        "message on '{key_expr}' has seq {got}, expected {expected} (messages lost or reordered)"
    )]
    SeqGap {
        key_expr: String,
        expected: u64,
        got: u64,
    },
    #[error("seq {got} sent on '{key_expr}' after seq {last}: a stream's seq starts at 1 and increases by one")]
    SeqOrder {
        key_expr: String,
        last: u64,
        got: u64,
    },
    #[error("message sent on '{key_expr}' after its end of stream")]
    AfterEnd { key_expr: String },
    #[error("no subscriber of '{key_expr}' appeared within {waited_ms} ms")]
    NoSubscriber { key_expr: String, waited_ms: u128 },
    #[error("querying the subscribers of '{key_expr}': {source}")]
    Matching {
        key_expr: String,
        source: ZenohSourceError,
    },
    #[error("the zenoh session carrying '{key_expr}' is closed")]
    Closed { key_expr: String },
    #[error("closing the zenoh session: {source}")]
    Close { source: ZenohSourceError },
}
