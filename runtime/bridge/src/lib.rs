//! The bridge between hosts (stage kind `bridge.zenoh`): one process per host of a graph
//! placed on several, started by that host's `smrun --host NAME` beside its nodes.
//!
//! - [`egress`]: each local output read on another host is read here like any consumer
//!   reads it and sent over Zenoh, one message per sample, in order, end of stream kept.
//! - [`ingress`]: each remote output read here arrives over Zenoh and is republished under
//!   the producer's service name, sized like the producer's service, so that local
//!   consumers read it as if the producer ran on this host.
//! - [`service`]: a request/response service whose clients and server are on different
//!   hosts: requests go as Zenoh queries, answers as their replies.
//! - [`hosts`]: each bridge holds a liveliness token for its host and says, when its host's
//!   graph ends, whether it finished or failed and why; it fails, naming the host, as soon
//!   as another host fails or goes away before it has finished.
//!
//! The bridge is a supervisor companion: it runs until every other node of its host has
//! ended, then (on SIGTERM) tells the other hosts and waits until every one has finished.

pub mod egress;
pub mod error;
pub mod hosts;
pub mod ingress;
pub mod keys;
pub mod run;
pub mod service;
mod tokens;

pub use error::BridgeError;
pub use run::run;
