//! A request/response service whose server and clients are on different hosts.
//!
//! On the clients' host, [`Asking`] serves the local clients under the server's service
//! name and asks each request of the remote server over a Zenoh query; on the server's
//! host, [`Answering`] takes those queries, calls the local server as one more client and
//! replies with its answer. Requests and answers travel in the stream layout
//! (`sm_zenoh::wire`), keys and flags kept. When every local client has said goodbye, the
//! clients' host says farewell, and once every clients' host has, the server's host lets go
//! of the server, which can then end.

use std::time::Duration;

use sm_graph::{InputWire, OutputWire};
use sm_runtime::reqres::{ClientPort, ServerExtras, ServerPort};
use sm_runtime::signal::stop_requested;
use sm_runtime::{Meter, OutputOptions, Transport};
use sm_zenoh::wire::{self, WireMessage};
use sm_zenoh::ZenohLink;
use zenoh::handlers::FifoChannelHandler;
use zenoh::query::{Query, Queryable};
use zenoh::Wait;

use crate::error::BridgeError;
use crate::keys;
use crate::tokens::{declare_queryable, declare_token, wait_for_token, Waited};

/// Flag of the request by which a clients' host leaves the service.
pub const FLAG_FAREWELL: u32 = 1 << 9;
/// How long one wait lasts before the stop flag is looked at again.
const SLICE: Duration = Duration::from_millis(200);
/// A query's own bound: the host watch names a host that goes away long before this.
const QUERY_TIMEOUT: Duration = Duration::from_secs(24 * 3600);

/// Serves the local clients of a service whose server runs on another host.
pub struct Asking<'a> {
    pub link: &'a ZenohLink,
    pub key_prefix: &'a str,
    /// `node/port` of the server.
    pub name: &'a str,
    /// The server's host.
    pub server_host: &'a str,
    pub wire: &'a OutputWire,
    pub iceoryx_prefix: &'a str,
    pub connect_timeout: Duration,
}

impl Asking<'_> {
    /// Serves until every local client has said goodbye; returns the requests served.
    pub fn run(&self) -> Result<u64, BridgeError> {
        let name = self.name;
        let transport = Transport::new(self.iceoryx_prefix, "bridge-ask")
            .map_err(BridgeError::transport(name))?;
        let meter = Meter::new();
        let mut server = ServerPort::create(
            &transport,
            &meter,
            name,
            &self.wire.service,
            self.wire.consumers as usize,
            OutputOptions::default(),
            ServerExtras::default(),
        )
        .map_err(BridgeError::transport(name))?;
        let ready = keys::ready(self.key_prefix, self.server_host, name);
        if let Waited::TimedOut(waited) = wait_for_token(self.link, &ready, self.connect_timeout)? {
            return Err(BridgeError::WriterAbsent {
                stream: name.to_string(),
                host: self.server_host.to_string(),
                waited,
            });
        }
        let key = keys::service(self.key_prefix, name);
        let mut served = 0u64;
        let mut seq = 0u64;
        while let Some(request) = server.recv().map_err(BridgeError::transport(name))? {
            seq += 1;
            forward_request(self.link, name, self.server_host, &key, seq, request)?;
            served += 1;
        }
        ask(self.link, name, self.server_host, &key, &farewell(seq + 1))?;
        Ok(served)
    }
}

/// Calls a local server on behalf of the clients on other hosts.
pub struct Answering<'a> {
    pub link: &'a ZenohLink,
    pub key_prefix: &'a str,
    /// This host.
    pub host: &'a str,
    /// `node/port` of the server.
    pub name: &'a str,
    pub wire: &'a InputWire,
    /// The hosts whose clients call it.
    pub client_hosts: &'a [String],
    pub iceoryx_prefix: &'a str,
}

impl Answering<'_> {
    /// Answers until every clients' host said farewell; returns the requests answered.
    pub fn run(&self) -> Result<u64, BridgeError> {
        let name = self.name;
        let transport = Transport::new(self.iceoryx_prefix, "bridge-answer")
            .map_err(BridgeError::transport(name))?;
        let meter = Meter::new();
        let client = ClientPort::open(&transport, &meter, name, &self.wire.service)
            .map_err(BridgeError::transport(name))?;
        let key = keys::service(self.key_prefix, name);
        let mut answerer = Answerer::declare(self.link, name, &key, client)?;
        let ready = keys::ready(self.key_prefix, self.host, name);
        let _token = declare_token(self.link, &ready)?;
        answerer.until_farewells(self.client_hosts.len())?;
        Ok(answerer.answered)
    }
}

/// Answers the queries of one key by calling a local server, until the asking hosts have
/// said farewell.
pub(crate) struct Answerer {
    client: ClientPort,
    queryable: Queryable<FifoChannelHandler<Query>>,
    name: String,
    key: String,
    farewells: usize,
    pub answered: u64,
}

impl Answerer {
    /// Declares the queryable of `key`, answered through `client`.
    pub(crate) fn declare(
        link: &ZenohLink,
        name: &str,
        key: &str,
        client: ClientPort,
    ) -> Result<Self, BridgeError> {
        Ok(Answerer {
            client,
            queryable: declare_queryable(link, key)?,
            name: name.to_string(),
            key: key.to_string(),
            farewells: 0,
            answered: 0,
        })
    }

    /// Answers the queries waiting now.
    pub(crate) fn answer_waiting(&mut self) -> Result<(), BridgeError> {
        while let Ok(Some(query)) = self.queryable.try_recv() {
            self.answer(&query)?;
        }
        Ok(())
    }

    /// Answers queries until `hosts` asking hosts have said farewell.
    pub(crate) fn until_farewells(&mut self, hosts: usize) -> Result<(), BridgeError> {
        while self.farewells < hosts {
            match self.queryable.recv_timeout(SLICE) {
                Ok(Some(query)) => self.answer(&query)?,
                Ok(None) if stop_requested() => return Err(BridgeError::Stopped),
                Ok(None) => {}
                Err(_) => return Err(BridgeError::Stopped),
            }
        }
        Ok(())
    }

    fn answer(&mut self, query: &Query) -> Result<(), BridgeError> {
        match answer_query(&mut self.client, &self.name, &self.key, query)? {
            Answered::Farewell => self.farewells += 1,
            Answered::Request => self.answered += 1,
        }
        Ok(())
    }
}

fn decode(name: &str, key: &str, bytes: &[u8]) -> Result<WireMessage<'static>, BridgeError> {
    wire::decode(bytes)
        .map(WireMessage::into_owned)
        .map_err(|source| BridgeError::Zenoh {
            stream: name.to_string(),
            source: sm_zenoh::ZenohError::Decode {
                key_expr: key.to_string(),
                source,
            },
        })
}

/// One query to the answering host and its one reply.
pub(crate) fn ask(
    link: &ZenohLink,
    name: &str,
    host: &str,
    key: &str,
    msg: &WireMessage<'_>,
) -> Result<WireMessage<'static>, BridgeError> {
    let payload = encode(name, key, msg)?;
    let replies = link
        .session()
        .get(key)
        .payload(payload)
        .timeout(QUERY_TIMEOUT)
        .wait()
        .map_err(|source| BridgeError::Link {
            what: format!("asking {key}"),
            source,
        })?;
    loop {
        match replies.recv_timeout(SLICE) {
            Ok(Some(reply)) => {
                let sample = reply.result().map_err(|e| BridgeError::Remote {
                    stream: name.to_string(),
                    detail: String::from_utf8_lossy(&e.payload().to_bytes()).into_owned(),
                })?;
                return decode(name, key, &sample.payload().to_bytes());
            }
            Ok(None) if stop_requested() => return Err(BridgeError::Stopped),
            Ok(None) => {}
            Err(_) => {
                return Err(BridgeError::Remote {
                    stream: name.to_string(),
                    detail: format!("no answer from host \"{host}\""),
                })
            }
        }
    }
}

/// Sends `msg` as a farewell: the asking host leaves the service.
pub(crate) fn farewell(seq: u64) -> WireMessage<'static> {
    let mut msg = WireMessage::new(seq, 0, &[], &[]).into_owned();
    msg.flags = FLAG_FAREWELL;
    msg
}

/// What a query was.
enum Answered {
    Request,
    Farewell,
}

/// Answers one query by calling the local server through `client`.
fn answer_query(
    client: &mut ClientPort,
    name: &str,
    key: &str,
    query: &zenoh::query::Query,
) -> Result<Answered, BridgeError> {
    let bytes = query
        .payload()
        .map(|p| p.to_bytes().into_owned())
        .unwrap_or_default();
    let msg = decode(name, key, &bytes)?;
    let (answer, kind) = if msg.flags & FLAG_FAREWELL != 0 {
        let done = WireMessage::new(msg.seq, 0, &[], &[]);
        (encode(name, key, &done)?, Answered::Farewell)
    } else {
        let response = client
            .call_encoded(&msg.meta, &msg.blob)
            .map_err(BridgeError::transport(name))?;
        let mut out = WireMessage::new(
            msg.seq,
            response.key(),
            response.meta_bytes(),
            response.blob(),
        );
        out.flags = response.header().flags;
        (encode(name, key, &out)?, Answered::Request)
    };
    query
        .reply(key.to_string(), answer)
        .wait()
        .map_err(|source| BridgeError::Link {
            what: format!("answering on {key}"),
            source,
        })?;
    Ok(kind)
}

/// Forwards one local request to the answering host and responds with its answer, key
/// and flags kept.
pub(crate) fn forward_request(
    link: &ZenohLink,
    name: &str,
    host: &str,
    key: &str,
    seq: u64,
    request: sm_runtime::Request,
) -> Result<(), BridgeError> {
    let mut msg = WireMessage::new(seq, request.key(), request.meta_bytes(), request.blob());
    msg.flags = request.header().flags;
    let answer = ask(link, name, host, key, &msg)?;
    request
        .respond_forwarded(answer.key, answer.flags, &answer.meta, &answer.blob)
        .map_err(BridgeError::transport(name))
}

fn encode(name: &str, key: &str, msg: &WireMessage<'_>) -> Result<Vec<u8>, BridgeError> {
    wire::encode(msg).map_err(|source| BridgeError::Zenoh {
        stream: name.to_string(),
        source: sm_zenoh::ZenohError::Encode {
            key_expr: key.to_string(),
            source,
        },
    })
}
