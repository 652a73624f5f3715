//! A local output read on other hosts: read here as one more consumer, sent over Zenoh.
//!
//! The stream opens with one message ([`Opening`]) that tells the readers how the
//! producer's service is sized, so that they republish it alike; then every sample follows
//! as one Zenoh message with its key and flags, and the end of stream last. The stream's
//! first message waits until every reading host listens (its ready token), as a local
//! producer waits for its consumers: Zenoh keeps no history.

use std::time::Duration;

use serde::{Deserialize, Serialize};
use sm_graph::InputWire;
use sm_runtime::pubsub::InputPort;
use sm_runtime::{Meter, OutputOptions, Transport};
use sm_zenoh::{WireMessage, ZenohLink, ZenohPublisher};

use crate::error::BridgeError;
use crate::keys;
use crate::tokens::{wait_for_token, Waited};

/// Flag of a stream's opening message (beside the runtime's and the link's flags).
pub const FLAG_OPENING: u32 = 1 << 8;

/// The producer's service sizing, as the opening message carries it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Opening {
    pub initial_max_len: usize,
    pub buffer: usize,
    pub max_borrowed: usize,
    pub growable: bool,
}

impl From<OutputOptions> for Opening {
    fn from(o: OutputOptions) -> Self {
        Opening {
            initial_max_len: o.initial_max_len,
            buffer: o.buffer,
            max_borrowed: o.max_borrowed,
            growable: o.growable,
        }
    }
}

impl From<Opening> for OutputOptions {
    fn from(o: Opening) -> Self {
        OutputOptions {
            initial_max_len: o.initial_max_len,
            buffer: o.buffer,
            max_borrowed: o.max_borrowed,
            growable: o.growable,
        }
    }
}

/// One stream leaving this host.
pub struct Egress<'a> {
    pub link: &'a ZenohLink,
    pub key_prefix: &'a str,
    /// `node/port` of the producer.
    pub name: &'a str,
    pub wire: &'a InputWire,
    /// The hosts that read it.
    pub readers: &'a [String],
    pub iceoryx_prefix: &'a str,
    /// How long the readers may take to listen.
    pub connect_timeout: Duration,
}

impl Egress<'_> {
    /// Forwards the stream until its end; returns the number of messages sent.
    pub fn run(&self) -> Result<u64, BridgeError> {
        let name = self.name;
        let transport = Transport::new(self.iceoryx_prefix, "bridge-out")
            .map_err(BridgeError::transport(name))?;
        let meter = Meter::new();
        let mut input = InputPort::open(&transport, &meter, name, &self.wire.service)
            .map_err(BridgeError::transport(name))?;
        let key = keys::stream(self.key_prefix, name);
        let mut publisher =
            ZenohPublisher::new(self.link, &key).map_err(BridgeError::zenoh(name))?;
        self.wait_for_readers()?;
        publisher
            .wait_for_subscriber(self.connect_timeout)
            .map_err(BridgeError::zenoh(name))?;
        let opening = Opening::from(input.producer_options());
        let meta = serde_json::to_vec(&opening).unwrap_or_default();
        let mut hello = WireMessage::new(1, 0, &meta, &[]);
        hello.flags = FLAG_OPENING;
        publisher.send(&hello).map_err(BridgeError::zenoh(name))?;
        let mut seq = 1u64;
        while let Some(m) = input.recv().map_err(BridgeError::transport(name))? {
            if m.is_refetchable() {
                return Err(BridgeError::Bounded {
                    stream: name.to_string(),
                });
            }
            seq += 1;
            let mut msg = WireMessage::new(seq, m.key(), m.meta_bytes(), m.blob());
            msg.flags = m.header().flags;
            publisher.send(&msg).map_err(BridgeError::zenoh(name))?;
        }
        if !input.ended_by_producer() {
            return Err(BridgeError::ProducerLeft {
                stream: name.to_string(),
            });
        }
        publisher.end().map_err(BridgeError::zenoh(name))?;
        Ok(seq - 1)
    }

    /// Waits until every reading host's ingress has declared that it listens.
    fn wait_for_readers(&self) -> Result<(), BridgeError> {
        for host in self.readers {
            let token = keys::ready(self.key_prefix, host, self.name);
            if let Waited::TimedOut(waited) =
                wait_for_token(self.link, &token, self.connect_timeout)?
            {
                return Err(BridgeError::ReaderAbsent {
                    stream: self.name.to_string(),
                    host: host.clone(),
                    waited,
                });
            }
        }
        Ok(())
    }
}
