//! A local output read on other hosts: read here as one more consumer, sent over Zenoh.
//!
//! A bounded frame store (its frames flagged refetchable) also carries its readers' fetches
//! back: the other host asks by Zenoh query, and this side asks the source as one of the
//! store's readers would.
//!
//! The stream opens with one message (the producer's `OutputOptions`) that tells the readers how the
//! producer's service is sized, so that they republish it alike; then every sample follows
//! as one Zenoh message with its key and flags, and the end of stream last. The stream's
//! first message waits until every reading host listens (its ready token), as a local
//! producer waits for its consumers: Zenoh keeps no history.

use std::time::Duration;

use sm_graph::InputWire;
use sm_runtime::pubsub::InputPort;
use sm_runtime::reqres::ClientPort;
use sm_runtime::Recv;
use sm_runtime::{Meter, Transport};
use sm_zenoh::{WireMessage, ZenohLink, ZenohPublisher};

use crate::error::BridgeError;
use crate::keys;
use crate::service::Answerer;
use crate::tokens::{wait_for_token, Waited};

/// Flag of a stream's opening message (beside the runtime's and the link's flags).
pub const FLAG_OPENING: u32 = 1 << 8;
/// How long one wait for the next sample lasts.
const SLICE: Duration = Duration::from_millis(200);
/// The same while the readers may ask for frames again (the asks are looked at between).
const FETCH_POLL: Duration = Duration::from_millis(2);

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
        let meta = serde_json::to_vec(&input.producer_options()).unwrap_or_default();
        let mut hello = WireMessage::new(1, 0, &meta, &[]);
        hello.flags = FLAG_OPENING;
        publisher.send(&hello).map_err(BridgeError::zenoh(name))?;
        let mut seq = 1u64;
        let mut fetches: Option<Answerer> = None;
        loop {
            let wait = if fetches.is_some() { FETCH_POLL } else { SLICE };
            match input
                .recv_timeout(Some(wait))
                .map_err(BridgeError::transport(name))?
            {
                Recv::Message(m) => {
                    if m.is_refetchable() && fetches.is_none() {
                        fetches = Some(open_fetches(self, &transport, &meter)?);
                    }
                    seq += 1;
                    let mut msg = WireMessage::new(seq, m.key(), m.meta_bytes(), m.blob());
                    msg.flags = m.header().flags;
                    publisher.send(&msg).map_err(BridgeError::zenoh(name))?;
                }
                Recv::Ended => break,
                Recv::Timeout => {}
            }
            if let Some(f) = fetches.as_mut() {
                f.answer_waiting()?;
            }
        }
        if !input.ended_by_producer() {
            return Err(BridgeError::ProducerLeft {
                stream: name.to_string(),
            });
        }
        publisher.end().map_err(BridgeError::zenoh(name))?;
        if let Some(f) = fetches.as_mut() {
            f.until_farewells(self.readers.len())?;
        }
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

/// The fetches of a bounded store's readers on other hosts, answered by asking its source
/// as one more of its readers.
fn open_fetches(
    egress: &Egress<'_>,
    transport: &Transport,
    meter: &Meter,
) -> Result<Answerer, BridgeError> {
    let name = egress.name;
    let service = sm_runtime::frame_store::fetch_service(&egress.wire.service);
    let client = ClientPort::open(transport, meter, &format!("{name}/fetch"), &service)
        .map_err(BridgeError::transport(name))?;
    Answerer::declare(
        egress.link,
        name,
        &keys::fetch(egress.key_prefix, name),
        client,
    )
}
