//! A Zenoh link and the two ends of a stream over it, with a synchronous API.
//!
//! Zenoh runs its own tokio runtime; every call here resolves through `zenoh::Wait`, so a
//! stage's input loop stays the plain blocking loop it is over iceoryx2.
//!
//! A stream keeps the guarantees of the shared-memory ports: nothing is dropped (reliable
//! delivery and blocking congestion control: a full queue holds the sender back instead of
//! discarding) and order is kept (one publisher, one TCP link). The subscriber still checks
//! `seq`, so a lost or reordered message is an error rather than a silent hole in a stream.

use std::borrow::Cow;
use std::io::Read;
use std::time::{Duration, Instant};

use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::sample::Sample;
use zenoh::{Session, Wait};

use crate::config::LinkConfig;
use crate::error::ZenohError;
use crate::wire::{self, Header, WireError, WireMessage, HEADER_LEN};

/// Received messages a subscriber queues before Zenoh's receive task waits for the reader.
/// Small, because each may be a multi-MiB frame: a slow reader then holds the sender back
/// (through TCP and the sender's blocking congestion control) instead of growing memory.
pub const DEFAULT_QUEUE: usize = 8;

/// How often [`ZenohPublisher::wait_for_subscriber`] looks again.
const MATCH_POLL: Duration = Duration::from_millis(5);

/// One Zenoh session (its TCP links to the other sessions).
pub struct ZenohLink {
    session: Session,
}

impl ZenohLink {
    /// Opens the link's Zenoh session; listening endpoints are bound when this returns.
    pub fn open(config: &LinkConfig) -> Result<Self, ZenohError> {
        let zconfig = config.to_zenoh()?;
        let session = zenoh::open(zconfig)
            .wait()
            .map_err(|source| ZenohError::Open {
                what: config.describe(),
                source,
            })?;
        Ok(ZenohLink { session })
    }

    /// The underlying Zenoh session, for what this wrapper does not offer (e.g. raw payloads).
    pub fn session(&self) -> &Session {
        &self.session
    }

    /// Closes the link: its connections, publishers and subscribers.
    pub fn close(self) -> Result<(), ZenohError> {
        self.session
            .close()
            .wait()
            .map_err(|source| ZenohError::Close { source })
    }
}

/// The sending end of one stream (one key expression).
pub struct ZenohPublisher {
    key_expr: String,
    publisher: Publisher<'static>,
    last_seq: u64,
    ended: bool,
}

impl ZenohPublisher {
    /// Declares the publisher of `key_expr` on `link`.
    pub fn new(link: &ZenohLink, key_expr: &str) -> Result<Self, ZenohError> {
        let publisher = link
            .session
            .declare_publisher(key_expr.to_string())
            .congestion_control(CongestionControl::Block)
            .wait()
            .map_err(|source| ZenohError::Declare {
                what: "publisher",
                key_expr: key_expr.to_string(),
                source,
            })?;
        Ok(ZenohPublisher {
            key_expr: key_expr.to_string(),
            publisher,
            last_seq: 0,
            ended: false,
        })
    }

    pub fn key_expr(&self) -> &str {
        &self.key_expr
    }

    /// Waits until a subscriber of this key expression is known to the link. Zenoh keeps
    /// no history: what is sent before then reaches no one, so a stream's first message
    /// waits for its reader.
    pub fn wait_for_subscriber(&self, timeout: Duration) -> Result<(), ZenohError> {
        let start = Instant::now();
        loop {
            let status =
                self.publisher
                    .matching_status()
                    .wait()
                    .map_err(|source| ZenohError::Matching {
                        key_expr: self.key_expr.clone(),
                        source,
                    })?;
            if status.matching() {
                return Ok(());
            }
            if start.elapsed() >= timeout {
                return Err(ZenohError::NoSubscriber {
                    key_expr: self.key_expr.clone(),
                    waited_ms: start.elapsed().as_millis(),
                });
            }
            std::thread::sleep(MATCH_POLL);
        }
    }

    /// Sends `msg` as one payload; blocks while the link's queue is full. `msg.seq` must be
    /// the previous message's plus one (1 first), and nothing follows an end of stream: the
    /// subscriber would reject either, this names the mistake at its source.
    pub fn send(&mut self, msg: &WireMessage<'_>) -> Result<(), ZenohError> {
        if self.ended {
            return Err(ZenohError::AfterEnd {
                key_expr: self.key_expr.clone(),
            });
        }
        if msg.seq != self.last_seq.wrapping_add(1) {
            return Err(ZenohError::SeqOrder {
                key_expr: self.key_expr.clone(),
                last: self.last_seq,
                got: msg.seq,
            });
        }
        let payload = wire::encode(msg).map_err(|source| ZenohError::Encode {
            key_expr: self.key_expr.clone(),
            source,
        })?;
        self.publisher
            .put(payload)
            .wait()
            .map_err(|source| ZenohError::Send {
                key_expr: self.key_expr.clone(),
                source,
            })?;
        self.last_seq = msg.seq;
        self.ended = msg.is_end_of_stream();
        Ok(())
    }

    /// Sends the end of stream after the last data message.
    pub fn end(&mut self) -> Result<(), ZenohError> {
        let eos = WireMessage::end_of_stream(self.last_seq.wrapping_add(1));
        self.send(&eos)
    }
}

/// The receiving end of one stream.
pub struct ZenohSubscriber {
    key_expr: String,
    subscriber: Subscriber<FifoChannelHandler<Sample>>,
    next_seq: u64,
}

impl ZenohSubscriber {
    /// Declares a subscriber of `key_expr` queueing up to [`DEFAULT_QUEUE`] messages.
    pub fn new(link: &ZenohLink, key_expr: &str) -> Result<Self, ZenohError> {
        Self::with_queue(link, key_expr, DEFAULT_QUEUE)
    }

    /// Declares a subscriber queueing up to `queue` messages (at least 1).
    pub fn with_queue(link: &ZenohLink, key_expr: &str, queue: usize) -> Result<Self, ZenohError> {
        let subscriber = link
            .session
            .declare_subscriber(key_expr.to_string())
            .with(zenoh::handlers::FifoChannel::new(queue.max(1)))
            .wait()
            .map_err(|source| ZenohError::Declare {
                what: "subscriber",
                key_expr: key_expr.to_string(),
                source,
            })?;
        Ok(ZenohSubscriber {
            key_expr: key_expr.to_string(),
            subscriber,
            next_seq: 1,
        })
    }

    pub fn key_expr(&self) -> &str {
        &self.key_expr
    }

    /// The next message, or `None` when none came within `timeout`. A payload that is not a
    /// message of this layout, or a `seq` other than the previous one plus one, is an error.
    pub fn recv_timeout(
        &mut self,
        timeout: Duration,
    ) -> Result<Option<WireMessage<'static>>, ZenohError> {
        let sample = match self.subscriber.recv_timeout(timeout) {
            Ok(Some(s)) => s,
            Ok(None) => return Ok(None),
            // The channel's sender lives in the Zenoh session: disconnected means closed.
            Err(_) => {
                return Err(ZenohError::Closed {
                    key_expr: self.key_expr.clone(),
                })
            }
        };
        let msg = decode_sample(&sample).map_err(|source| ZenohError::Decode {
            key_expr: self.key_expr.clone(),
            source,
        })?;
        if msg.seq != self.next_seq {
            return Err(ZenohError::SeqGap {
                key_expr: self.key_expr.clone(),
                expected: self.next_seq,
                got: msg.seq,
            });
        }
        self.next_seq = msg.seq.wrapping_add(1);
        Ok(Some(msg))
    }
}

/// Copies a sample's meta and blob out of Zenoh's buffers into buffers of their own, after
/// checking the header against the payload length (so a lying header allocates nothing).
/// Zenoh hands a large payload over as the fragments it arrived in: reading through them
/// costs one copy, the same as making it contiguous first would.
fn decode_sample(sample: &Sample) -> Result<WireMessage<'static>, WireError> {
    let payload = sample.payload();
    let total = payload.len();
    let mut reader = payload.reader();
    let mut head = [0u8; HEADER_LEN];
    if total < HEADER_LEN || reader.read_exact(&mut head).is_err() {
        return Err(WireError::Truncated { len: total });
    }
    let h = Header::decode(&head, total)?;
    let mut meta = vec![0u8; h.meta_len];
    let mut blob = vec![0u8; h.blob_len];
    if reader.read_exact(&mut meta).is_err() || reader.read_exact(&mut blob).is_err() {
        // The length was checked above; only a payload changing under us gets here.
        return Err(WireError::Length {
            meta_len: h.meta_len as u32,
            blob_len: h.blob_len as u64,
            actual: total - HEADER_LEN,
        });
    }
    Ok(WireMessage {
        seq: h.seq,
        key: h.key,
        flags: h.flags,
        meta: Cow::Owned(meta),
        blob: Cow::Owned(blob),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const WAIT: Duration = Duration::from_secs(30);

    /// Two links on one loopback port: the first listens, the second connects.
    fn linked_pair() -> (ZenohLink, ZenohLink) {
        let port = crate::bench::free_loopback_port().unwrap();
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let a = ZenohLink::open(&LinkConfig::listen_on(endpoint.clone())).unwrap();
        let b = ZenohLink::open(&LinkConfig::connect_to(endpoint)).unwrap();
        (a, b)
    }

    /// Deterministic bytes that differ per message and per position.
    fn pattern(msg: u64, len: usize) -> Vec<u8> {
        let mut x = msg.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        (0..len)
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                x as u8
            })
            .collect()
    }

    fn size_of_message(i: u64) -> usize {
        match i % 10 {
            0 => 0,
            1 => 1,
            2 => 8,
            3 => 4096,
            4 => 65_535,
            5 => 65_537,
            6 => 400 * 1024,
            // A few multi-MiB ones (fragmented by Zenoh) spread through the stream.
            7 if i % 40 == 7 => 3 * 1024 * 1024 + 5,
            8 if i % 50 == 8 => 6 * 1024 * 1024,
            _ => (i as usize * 997) % 20_000,
        }
    }

    #[test]
    fn stream_over_tcp_loopback_keeps_every_byte_and_the_order() {
        let (a, b) = linked_pair();
        let key = "sm/test/stream";
        let mut sub = ZenohSubscriber::new(&a, key).unwrap();
        let mut publ = ZenohPublisher::new(&b, key).unwrap();
        publ.wait_for_subscriber(WAIT).unwrap();
        let n = 200u64;
        let sender = std::thread::spawn(move || {
            for i in 1..=n {
                let blob = pattern(i, size_of_message(i));
                let meta = format!("{{\"i\":{i}}}");
                let mut msg = WireMessage::new(i, 1000 + i, meta.as_bytes(), &blob);
                msg.flags = if i % 3 == 0 { 4 } else { 0 };
                publ.send(&msg).unwrap();
            }
            publ.end().unwrap();
            publ
        });
        let mut total = 0usize;
        for i in 1..=n {
            let m = sub
                .recv_timeout(WAIT)
                .unwrap()
                .expect("message within 30 s");
            assert_eq!((m.seq, m.key), (i, 1000 + i));
            assert_eq!(m.flags, if i % 3 == 0 { 4 } else { 0 });
            assert!(!m.is_end_of_stream());
            assert_eq!(m.meta.as_ref(), format!("{{\"i\":{i}}}").as_bytes());
            let want = pattern(i, size_of_message(i));
            assert_eq!(m.blob.len(), want.len(), "message {i}");
            assert!(m.blob.as_ref() == want.as_slice(), "message {i} differs");
            total += m.blob.len();
        }
        let end = sub.recv_timeout(WAIT).unwrap().expect("end of stream");
        assert!(end.is_end_of_stream());
        assert_eq!(end.seq, n + 1);
        assert!(total > 20 << 20, "{total} bytes");
        assert!(sub
            .recv_timeout(Duration::from_millis(100))
            .unwrap()
            .is_none());

        // Nothing follows an end of stream.
        let mut publ = sender.join().unwrap();
        let err = publ
            .send(&WireMessage::new(n + 2, 0, &[], &[]))
            .unwrap_err();
        assert_eq!(
            err.to_string(),
            "message sent on 'sm/test/stream' after its end of stream"
        );
        drop((publ, sub));
        a.close().unwrap();
        b.close().unwrap();
    }

    #[test]
    fn foreign_payloads_and_gaps_are_typed_errors() {
        let (a, b) = linked_pair();
        let key = "sm/test/errors";
        let mut sub = ZenohSubscriber::new(&a, key).unwrap();
        let raw = b.session().declare_publisher(key).wait().unwrap();
        let mut probe = ZenohPublisher::new(&b, key).unwrap();
        probe.wait_for_subscriber(WAIT).unwrap();

        raw.put(b"hello".to_vec()).wait().unwrap();
        let err = sub.recv_timeout(WAIT).unwrap_err();
        assert_eq!(
            err.to_string(),
            "message on 'sm/test/errors' does not decode: payload of 5 bytes is shorter than the 40-byte header"
        );

        let mut garbled = wire::encode(&WireMessage::new(1, 1, b"m", b"blob")).unwrap();
        garbled[0] = b'Z';
        raw.put(garbled).wait().unwrap();
        let err = sub.recv_timeout(WAIT).unwrap_err();
        assert_eq!(
            err.to_string(),
            "message on 'sm/test/errors' does not decode: bad magic [5a, 4d, 5a, 4e], expected [53, 4d, 5a, 4e] (\"SMZN\")"
        );

        // seq 1 arrives, then 3: message 2 was lost.
        for seq in [1u64, 3] {
            let payload = wire::encode(&WireMessage::new(seq, seq, &[], b"x")).unwrap();
            raw.put(payload).wait().unwrap();
        }
        assert_eq!(sub.recv_timeout(WAIT).unwrap().map(|m| m.seq), Some(1));
        let err = sub.recv_timeout(WAIT).unwrap_err();
        assert_eq!(
            err.to_string(),
            "message on 'sm/test/errors' has seq 3, expected 2 (messages lost or reordered)"
        );

        // The publisher refuses to skip a seq itself.
        let err = probe.send(&WireMessage::new(2, 2, &[], &[])).unwrap_err();
        assert_eq!(
            err.to_string(),
            "seq 2 sent on 'sm/test/errors' after seq 0: a stream's seq starts at 1 and increases by one"
        );
        drop((raw, probe, sub));
        a.close().unwrap();
        b.close().unwrap();
    }

    #[test]
    fn publisher_without_subscriber_times_out() {
        let (_a, b) = linked_pair();
        let publ = ZenohPublisher::new(&b, "sm/test/nobody").unwrap();
        let err = publ
            .wait_for_subscriber(Duration::from_millis(50))
            .unwrap_err();
        assert!(
            err.to_string()
                .starts_with("no subscriber of 'sm/test/nobody' appeared within"),
            "{err}"
        );
    }
}
