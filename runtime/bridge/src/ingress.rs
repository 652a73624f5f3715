//! A remote output read on this host: received over Zenoh and republished under the
//! producer's service name for the local consumers, sized as the producer sized it. For a
//! bounded frame store, the readers' fetches are served here too, each asked of the
//! store's host.

use std::time::{Duration, Instant};

use sm_graph::OutputWire;
use sm_runtime::frame_store::fetch_service;
use sm_runtime::held::FETCHED_AT_ONCE;
use sm_runtime::reqres::{ServerExtras, ServerPort};
use sm_runtime::signal::stop_requested;
use sm_runtime::wire::FLAG_REFETCHABLE;
use sm_runtime::{Meter, OutputOptions, OutputPort, Transport};
use sm_zenoh::{ZenohLink, ZenohSubscriber};

use crate::egress::FLAG_OPENING;
use crate::error::BridgeError;
use crate::keys;
use crate::service::{ask, farewell, forward_request};
use crate::tokens::declare_token;

/// Messages queued between the link and the republishing port. Small, since each may be a
/// frame of several MiB: a slow local consumer holds the remote producer back instead.
const QUEUE: usize = 8;
/// How long one wait for the next message lasts before the stop flag is looked at again.
const SLICE: Duration = Duration::from_millis(200);
/// The same while local readers may fetch frames again (their asks are looked at between).
const FETCH_POLL: Duration = Duration::from_millis(2);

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
        let _token = declare_token(self.link, &ready)?;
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
        let mut fetches = None;
        let count =
            match self.republish(&mut subscriber, &mut out, &transport, &meter, &mut fetches) {
                Ok(count) => count,
                Err(e) => {
                    // The stream did not end: the consumers must not read it as ended.
                    out.abandon();
                    return Err(e);
                }
            };
        out.close().map_err(BridgeError::transport(name))?;
        if let Some(f) = fetches.as_mut() {
            f.until_readers_left(&mut out)?;
        }
        drop(out);
        // Keeps the closed stream alive until the local consumers have read it.
        sm_runtime::linger().map_err(BridgeError::transport(name))?;
        Ok(count)
    }

    /// Sends every message of the stream on `out` until its end of stream; returns how
    /// many. The first frame of a bounded store opens its fetch service here.
    fn republish<'s>(
        &'s self,
        subscriber: &mut ZenohSubscriber,
        out: &mut OutputPort,
        transport: &Transport,
        meter: &Meter,
        fetches: &mut Option<Fetches<'s>>,
    ) -> Result<u64, BridgeError> {
        let name = self.name;
        let mut count = 0u64;
        loop {
            let wait = if fetches.is_some() { FETCH_POLL } else { SLICE };
            let msg = subscriber
                .recv_timeout(wait)
                .map_err(BridgeError::zenoh(name))?;
            if let Some(msg) = msg {
                if msg.is_end_of_stream() {
                    return Ok(count);
                }
                if msg.flags & FLAG_REFETCHABLE != 0 && fetches.is_none() {
                    *fetches = Some(self.open_fetches(transport, meter)?);
                }
                out.send_forwarded(msg.key, msg.flags, &msg.meta, &msg.blob)
                    .map_err(BridgeError::transport(name))?;
                count += 1;
            } else if stop_requested() {
                return Err(BridgeError::Stopped);
            }
            if let Some(f) = fetches.as_mut() {
                f.serve_waiting()?;
            }
        }
    }

    fn open_fetches<'s>(
        &'s self,
        transport: &Transport,
        meter: &Meter,
    ) -> Result<Fetches<'s>, BridgeError> {
        let name = self.name;
        let server = ServerPort::create(
            transport,
            meter,
            &format!("{name}/fetch"),
            &fetch_service(&self.wire.service),
            self.wire.consumers as usize,
            OutputOptions::default(),
            ServerExtras {
                held_answers: FETCHED_AT_ONCE + 2,
                ..Default::default()
            },
        )
        .map_err(BridgeError::transport(name))?;
        Ok(Fetches {
            server,
            link: self.link,
            name,
            writer: self.writer,
            key: keys::fetch(self.key_prefix, name),
            seq: 0,
        })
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
        serde_json::from_slice(&msg.meta).map_err(|e| bad(format!("sizing: {e}")))
    }
}

/// A bounded store's fetch service for the local readers, each fetch asked of the store's
/// host.
struct Fetches<'a> {
    server: ServerPort,
    link: &'a ZenohLink,
    name: &'a str,
    writer: &'a str,
    key: String,
    seq: u64,
}

impl<'a> Fetches<'a> {
    /// Answers the fetches waiting now.
    fn serve_waiting(&mut self) -> Result<(), BridgeError> {
        while let Some(request) = self
            .server
            .try_recv()
            .map_err(BridgeError::transport(self.name))?
        {
            self.seq += 1;
            forward_request(
                self.link,
                self.name,
                self.writer,
                &self.key,
                self.seq,
                request,
            )?;
        }
        Ok(())
    }

    /// After the stream's end: serves fetches until every local reader has let go of the
    /// store and every one that fetched has said goodbye, then tells the store's host.
    fn until_readers_left(&mut self, out: &mut OutputPort) -> Result<(), BridgeError> {
        loop {
            self.serve_waiting()?;
            if out.consumers_connected() == 0 && self.server.askers_gone() {
                break;
            }
            if stop_requested() {
                return Err(BridgeError::Stopped);
            }
            std::thread::sleep(FETCH_POLL);
        }
        self.seq += 1;
        ask(
            self.link,
            self.name,
            self.writer,
            &self.key,
            &farewell(self.seq),
        )?;
        Ok(())
    }
}
