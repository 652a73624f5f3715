//! Graph edges between machines over Zenoh: TCP, peer mode (no router), blocking calls.
//!
//! A stream carries the same message parts as the iceoryx2 ports of `sm-runtime` (seq, key,
//! flags, meta, blob), each message one Zenoh payload with a small fixed header
//! ([`wire`]); [`ZenohPublisher`] and [`ZenohSubscriber`] keep order, drop nothing and name
//! the edge in every error. [`bench`] measures the transport against the iceoryx2 one
//! (`sm-bench-zenoh`, `smrun bench transport --zenoh`).

pub mod bench;
pub mod config;
pub mod error;
pub mod link;
pub mod wire;

pub use config::{LinkConfig, Mode};
pub use error::ZenohError;
pub use link::{ZenohLink, ZenohPublisher, ZenohSubscriber, DEFAULT_QUEUE};
pub use wire::{WireError, WireMessage, FLAG_END_OF_STREAM};
