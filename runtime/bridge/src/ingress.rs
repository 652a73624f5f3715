//! A remote output read on this host: received over Zenoh and republished under the
//! producer's service name for the local consumers, sized as the producer sized it.

use std::time::{Duration, Instant};

use sm_graph::OutputWire;
use sm_runtime::signal::stop_requested;
use sm_runtime::{Meter, OutputOptions, OutputPort, Transport};
use sm_zenoh::{ZenohLink, ZenohSubscriber};
use zenoh::Wait;

use crate::egress::{Opening, FLAG_OPENING};
use crate::error::BridgeError;
use crate::keys;

/// Messages queued between the link and the republishing port. Small, since each may be a
/// frame of several MiB: a slow local consumer holds the remote producer back instead.
const QUEUE: usize = 8;
/// How long one wait for the next message lasts before the stop flag is looked at again.
const SLICE: Duration = Duration::from_millis(200);

/// One stream arriving on this host.
pub struct Ingress<'a> {
    pub link: &'a ZenohLink,
    pub key_prefix: &'a str,
    /// This host.
    pub host: &'a str,
    /// `node/port` of the producer.
    pub name: &'a str,
    /// The host that produces it.
    pub writer: &'a str,
    pub wire: &'a OutputWire,
    pub iceoryx_prefix: &'a str,
    /// How long the producing host may take to open the stream.
    pub connect_timeout: Duration,
}

impl Ingress<'_> {
    /// Republishes the stream until its end; returns the number of messages.
    pub fn run(&self) -> Result<u64, BridgeError> {
        let name = self.name;
        let key = keys::stream(self.key_prefix, name);
        let mut subscriber = ZenohSubscriber::with_queue(self.link, &key, QUEUE)
            .map_err(BridgeError::zenoh(name))?;
        // Declared after the subscriber, on the same link: a writer that sees the token
        // also sees the subscriber.
        let ready = keys::ready(self.key_prefix, self.host, name);
        let _token = self
            .link
            .session()
            .liveliness()
            .declare_token(ready.clone())
            .wait()
            .map_err(|source| BridgeError::Link {
                what: format!("declaring {ready}"),
                source,
            })?;
        let options = self.opening(&mut subscriber)?;
        let transport = Transport::new(self.iceoryx_prefix, "bridge-in")
            .map_err(BridgeError::transport(name))?;
        let meter = Meter::new();
        let mut out = OutputPort::create(
            &transport,
            &meter,
            name,
            &self.wire.service,
            self.wire.consumers as usize,
            options,
        )
        .map_err(BridgeError::transport(name))?;
        let count = match republish(&mut subscriber, &mut out, name) {
            Ok(count) => count,
            Err(e) => {
                // The stream did not end: the consumers must not read it as ended.
                out.abandon();
                return Err(e);
            }
        };
        out.close().map_err(BridgeError::transport(name))?;
        drop(out);
        // Keeps the closed stream alive until the local consumers have read it.
        sm_runtime::linger().map_err(BridgeError::transport(name))?;
        Ok(count)
    }

    /// Waits for the stream's opening message and reads the producer's sizing from it.
    fn opening(&self, subscriber: &mut ZenohSubscriber) -> Result<OutputOptions, BridgeError> {
        let start = Instant::now();
        let msg = loop {
            if let Some(m) = subscriber
                .recv_timeout(SLICE)
                .map_err(BridgeError::zenoh(self.name))?
            {
                break m;
            }
            if stop_requested() {
                return Err(BridgeError::Stopped);
            }
            if start.elapsed() > self.connect_timeout {
                return Err(BridgeError::WriterAbsent {
                    stream: self.name.to_string(),
                    host: self.writer.to_string(),
                    waited: start.elapsed(),
                });
            }
        };
        let bad = |detail: String| BridgeError::BadOpening {
            stream: self.name.to_string(),
            detail,
        };
        if msg.flags & FLAG_OPENING == 0 {
            return Err(bad(format!("flags {:#x}", msg.flags)));
        }
        let opening: Opening =
            serde_json::from_slice(&msg.meta).map_err(|e| bad(format!("sizing: {e}")))?;
        Ok(opening.into())
    }
}

/// Sends every message of the stream on `out` until its end of stream; returns how many.
fn republish(
    subscriber: &mut ZenohSubscriber,
    out: &mut OutputPort,
    name: &str,
) -> Result<u64, BridgeError> {
    let mut count = 0u64;
    loop {
        let Some(msg) = subscriber
            .recv_timeout(SLICE)
            .map_err(BridgeError::zenoh(name))?
        else {
            if stop_requested() {
                return Err(BridgeError::Stopped);
            }
            continue;
        };
        if msg.is_end_of_stream() {
            return Ok(count);
        }
        out.send_encoded(msg.key, &msg.meta, &msg.blob)
            .map_err(BridgeError::transport(name))?;
        count += 1;
    }
}
