//! Publish/subscribe ports: one publisher per output, one subscriber per wired input.
//!
//! Each output owns two iceoryx2 services of the same name: a `[u8]` publish/subscribe
//! service carrying the messages (see [`crate::wire`]) and an event service whose
//! notifications wake the consumers, so a consumer blocks in the kernel instead of polling.
//! The producer creates both (sized from the graph); consumers only open them.

use std::cell::RefCell;
use std::mem::MaybeUninit;
use std::rc::Rc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::{BackpressureAction, BackpressureInfo};
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::service::port_factory::event::PortFactory as EventFactory;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use serde::Serialize;

use crate::error::TransportError;
use crate::iox::{connect_timeout, service_name, Transport};
use crate::signal::stop_requested;
use crate::stats::{Meter, PortStats};
use crate::wire::{monotonic_ns, Layout, MsgHeader, FLAG_END_OF_STREAM};

type Ipc = ipc::Service;

/// How long one blocking wait lasts before the stop flag is checked again.
pub(crate) const WAIT_SLICE: Duration = Duration::from_millis(200);
/// How long a send is retried when iceoryx2 delivered to fewer consumers than connected.
const RETRY_LIMIT: Duration = Duration::from_secs(10);
/// Quiet time after which an input checks for crashed producers. Under smrun the supervisor
/// stops the graph as soon as a node dies; this check is for stages run without it, and it
/// lists every node of the run (milliseconds each time), so it waits for 10 s of quiet:
/// at 2 s it was a quarter of all transport time in the demo graph (0.33 of 1.25 s).
const REAP_AFTER: Duration = Duration::from_secs(10);

/// Sizing of an output's service (serialisable: a bridge to another host sends it ahead
/// of a stream so that the stream is republished there sized alike).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputOptions {
    /// Initial payload capacity in bytes; the segment grows (power of two) when a larger
    /// message is sent. Set it to the real message size to avoid growth and waste.
    pub initial_max_len: usize,
    /// Messages a consumer may have queued before the producer blocks.
    pub buffer: usize,
    /// Messages a consumer may hold (borrowed) at once.
    pub max_borrowed: usize,
    /// Whether the segment may grow past `initial_max_len`. A growable segment reserves
    /// (sparse, not resident) address space for growth; a fixed one is exactly
    /// `chunks x initial_max_len` and rejects larger messages.
    pub growable: bool,
}

impl Default for OutputOptions {
    fn default() -> Self {
        OutputOptions {
            initial_max_len: 64 * 1024,
            buffer: 4,
            max_borrowed: 2,
            growable: true,
        }
    }
}

/// A publisher's backpressure handler: flags the wait and keeps retrying (the
/// `RetryUntilDelivered` strategy), except that a stop request gives up on the full consumer
/// so that a stage blocked on a stalled consumer still stops promptly.
/// After this long blocked on a full consumer queue, a publisher polls at most every
/// [`LONG_BACKPRESSURE_POLL`].
const LONG_BACKPRESSURE: Duration = Duration::from_secs(1);
const LONG_BACKPRESSURE_POLL: Duration = Duration::from_millis(40);

fn backpressure_handler(
    flag: Arc<AtomicBool>,
) -> impl Fn(&BackpressureInfo) -> BackpressureAction + Send + 'static {
    move |info: &BackpressureInfo| {
        flag.store(true, Ordering::Relaxed);
        if stop_requested() {
            return BackpressureAction::DiscardData;
        }
        // iceoryx2 retries every 10 ms at most; a consumer this slow does not need that,
        // and a publisher blocked on a stopped or deadlocked one must look idle to the
        // supervisor's stall check.
        if info.elapsed_time > LONG_BACKPRESSURE {
            std::thread::sleep(LONG_BACKPRESSURE_POLL);
        }
        BackpressureAction::Retry
    }
}

/// The sending end of a stream (see [`OutputPort`], which owns one).
pub struct OutputStream {
    port: String,
    service: String,
    factory: PubSubFactory<Ipc, [u8], MsgHeader>,
    publisher: Publisher<Ipc, [u8], MsgHeader>,
    notifier: Notifier<Ipc>,
    _event: EventFactory<Ipc>,
    consumers: usize,
    connected: bool,
    closed: bool,
    seq: u64,
    stats: Rc<RefCell<PortStats>>,
    meter: Meter,
    /// The run's iceoryx2 prefix, to reap dead consumers while lingering on close.
    prefix: String,
    /// Set by the publisher's backpressure handler while a send waits for a full consumer
    /// queue; iceoryx2 waits inside `send()`, so this is how that wait is told apart from
    /// transport work.
    backpressured: Arc<AtomicBool>,
}

impl std::fmt::Debug for OutputStream {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OutputStream")
            .field("port", &self.port)
            .field("service", &self.service)
            .finish()
    }
}

impl OutputStream {
    pub(crate) fn create_with_direction(
        transport: &Transport,
        meter: &Meter,
        port: &str,
        service: &str,
        consumers: usize,
        options: OutputOptions,
        direction: &str,
    ) -> Result<Self, TransportError> {
        let name = service_name(service)?;
        let slots = consumers.max(1);
        let backpressured = Arc::new(AtomicBool::new(false));
        // No payload_alignment: for a `[u8]` slice iceoryx2 pads every element to the
        // alignment (16x the memory); blobs are aligned by address instead (`Layout::at`).
        let factory = transport
            .node()
            .service_builder(&name)
            .publish_subscribe::<[u8]>()
            .user_header::<MsgHeader>()
            .max_publishers(1)
            .max_subscribers(slots)
            .max_nodes(slots + 1)
            .history_size(0)
            .subscriber_max_buffer_size(options.buffer.max(1))
            .subscriber_max_borrowed_samples(options.max_borrowed.max(1))
            .enable_safe_overflow(false)
            .create()
            .map_err(|e| TransportError::iox("publish_subscribe create", service, e))?;
        let publisher = factory
            .publisher_builder()
            .initial_max_slice_len(options.initial_max_len.max(1))
            .allocation_strategy(if options.growable {
                AllocationStrategy::PowerOfTwo
            } else {
                AllocationStrategy::Static
            })
            .max_loaned_samples(2)
            .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
            .set_backpressure_handler(backpressure_handler(backpressured.clone()))
            .create()
            .map_err(|e| TransportError::iox("publisher create", service, e))?;
        let event = transport
            .node()
            .service_builder(&name)
            .event()
            .max_notifiers(1)
            .max_listeners(slots)
            .max_nodes(slots + 1)
            .create()
            .map_err(|e| TransportError::iox("event create", service, e))?;
        let notifier = event
            .notifier_builder()
            .create()
            .map_err(|e| TransportError::iox("notifier create", service, e))?;
        Ok(OutputStream {
            port: port.to_string(),
            service: service.to_string(),
            factory,
            publisher,
            notifier,
            _event: event,
            consumers,
            connected: consumers == 0,
            closed: false,
            seq: 0,
            stats: meter.register(port, direction, service),
            meter: meter.clone(),
            prefix: transport.prefix().to_string(),
            backpressured,
        })
    }

    pub fn name(&self) -> &str {
        &self.port
    }

    pub fn service(&self) -> &str {
        &self.service
    }

    /// Number of consumers the graph wired to this output.
    pub fn consumers(&self) -> usize {
        self.consumers
    }

    /// Consumers connected now.
    pub fn consumers_connected(&self) -> usize {
        self.factory.dynamic_config().number_of_subscribers()
    }

    /// Blocks (bounded) until every wired consumer is connected, so that nothing is lost at
    /// start-up. Called by the first send; call it earlier to fail fast.
    pub fn wait_for_consumers(&mut self) -> Result<(), TransportError> {
        self.wait_for_consumers_timeout(connect_timeout())
    }

    /// [`OutputPort::wait_for_consumers`] with an explicit bound.
    pub fn wait_for_consumers_timeout(&mut self, timeout: Duration) -> Result<(), TransportError> {
        if self.connected {
            return Ok(());
        }
        let start = Instant::now();
        let waiting = self.meter.waiting();
        while self.factory.dynamic_config().number_of_subscribers() < self.consumers {
            if stop_requested() {
                return Err(TransportError::Stopped);
            }
            if start.elapsed() > timeout {
                return Err(TransportError::Timeout {
                    service: self.service.clone(),
                    what: format!(
                        "{} consumer(s) to connect ({} connected)",
                        self.consumers,
                        self.factory.dynamic_config().number_of_subscribers()
                    ),
                    waited: start.elapsed(),
                });
            }
            std::thread::sleep(crate::iox::poll_pause(
                start.elapsed(),
                Duration::from_millis(2),
            ));
        }
        drop(waiting);
        self.connected = true;
        Ok(())
    }

    /// Sends a message without a binary part.
    pub fn send<M: Serialize>(&mut self, meta: &M) -> Result<(), TransportError> {
        self.send_with_blob(meta, 0, |_| {})
    }

    /// Sends `meta` plus a binary part of `blob_len` bytes that `fill` writes in place into
    /// shared memory. `fill` may be called more than once (a retried send) and must write the
    /// same bytes each time.
    pub fn send_with_blob<M: Serialize, F: FnMut(&mut [u8])>(
        &mut self,
        meta: &M,
        blob_len: usize,
        mut fill: F,
    ) -> Result<(), TransportError> {
        let meta = serde_json::to_vec(meta).map_err(TransportError::Encode)?;
        self.send_raw(None, &meta, blob_len, &mut fill, 0)
    }

    /// [`OutputPort::send_with_blob`] for a binary part of `len` `f32` values.
    pub fn send_with_f32<M: Serialize, F: FnMut(&mut [f32])>(
        &mut self,
        meta: &M,
        len: usize,
        mut fill: F,
    ) -> Result<(), TransportError> {
        let meta = serde_json::to_vec(meta).map_err(TransportError::Encode)?;
        let mut result = Ok(());
        self.send_raw(
            None,
            &meta,
            len * 4,
            &mut |buf| match crate::wire::bytes_as_f32_mut(buf) {
                Ok(values) => fill(values),
                Err(e) => result = Err(e),
            },
            0,
        )?;
        result
    }

    /// Sends a message whose meta is JSON already: a recorded message replayed as it was
    /// sent, with its recorded key (a frame store's frame index, else its sequence number).
    /// The bytes are not re-encoded, so consumers read exactly what the recorded producer
    /// wrote.
    pub fn send_encoded(
        &mut self,
        key: u64,
        meta: &[u8],
        blob: &[u8],
    ) -> Result<(), TransportError> {
        self.send_raw(
            Some(key),
            meta,
            blob.len(),
            &mut |buf| buf.copy_from_slice(blob),
            0,
        )
    }

    /// Sends a message received from elsewhere (a bridge to another host) as its producer
    /// sent it: meta bytes, blob, key and flags ([`crate::wire::FLAG_REFETCHABLE`] of a
    /// bounded store's frame). An end-of-stream flag is not sent this way: use `close`.
    pub fn send_forwarded(
        &mut self,
        key: u64,
        flags: u32,
        meta: &[u8],
        blob: &[u8],
    ) -> Result<(), TransportError> {
        let flags = flags & !FLAG_END_OF_STREAM;
        self.send_raw(
            Some(key),
            meta,
            blob.len(),
            &mut |buf| buf.copy_from_slice(blob),
            flags,
        )
    }

    /// Sends `meta` and binary part with an application key (frame stores index by it).
    pub(crate) fn send_keyed(
        &mut self,
        key: u64,
        meta: &[u8],
        blob_len: usize,
        fill: &mut dyn FnMut(&mut [u8]),
        flags: u32,
    ) -> Result<(), TransportError> {
        self.send_raw(Some(key), meta, blob_len, fill, flags)
    }

    fn send_raw(
        &mut self,
        key: Option<u64>,
        meta: &[u8],
        blob_len: usize,
        fill: &mut dyn FnMut(&mut [u8]),
        flags: u32,
    ) -> Result<(), TransportError> {
        let _timer = self.meter.transport();
        if self.closed {
            return Err(TransportError::CorruptMessage(format!(
                "send on closed port '{}'",
                self.port
            )));
        }
        // A stage that never waits (a source sending into consumers that have gone) still
        // stops at its next send; the end-of-stream marker may go out after the request.
        if flags & FLAG_END_OF_STREAM == 0 && stop_requested() {
            return Err(TransportError::Stopped);
        }
        self.wait_for_consumers()?;
        self.seq += 1;
        let loan_len = Layout::loan_len(meta.len(), blob_len);
        let start = Instant::now();
        let sent_len = loop {
            let mut sample = self
                .publisher
                .loan_slice_uninit(loan_len)
                .map_err(|e| TransportError::iox("loan", &self.service, e))?;
            let layout = Layout::at(sample.payload_mut().as_ptr() as usize, meta.len(), blob_len);
            {
                let header = sample.user_header_mut();
                *header = MsgHeader {
                    seq: self.seq,
                    key: key.unwrap_or(self.seq),
                    flags,
                    ..MsgHeader::default()
                };
                layout.write_to(header);
            }
            let payload = uninit_as_bytes(sample.payload_mut());
            payload[..layout.meta_len].copy_from_slice(meta);
            payload[layout.meta_len..layout.blob_offset].fill(0);
            self.meter
                .stage_write(|| fill(&mut payload[layout.blob_offset..layout.total()]));
            payload[layout.total()..].fill(0);
            sample.user_header_mut().sent_at_ns = monotonic_ns();
            // SAFETY: every byte of the payload was written above (meta, padding, blob via
            // `fill`, which receives the bytes as initialised shared memory).
            let sample = unsafe { sample.assume_init() };
            let sending = Instant::now();
            let sending_cpu = crate::stats::thread_cpu();
            let delivered = sample
                .send()
                .map_err(|e| TransportError::iox("send", &self.service, e))?;
            if self.backpressured.swap(false, Ordering::Relaxed) {
                // The send waited for a consumer to make room: a wait, not transport work.
                let waited = sending.elapsed();
                self.meter.add_blocked(waited);
                self.meter
                    .add_wait_cpu(crate::stats::thread_cpu().saturating_sub(sending_cpu));
                let mut stats = self.stats.borrow_mut();
                stats.backpressure_waits += 1;
                stats.backpressure_ms += waited.as_secs_f64() * 1e3;
            }
            let expected = self
                .factory
                .dynamic_config()
                .number_of_subscribers()
                .min(self.consumers);
            if delivered >= expected {
                break layout.total();
            }
            // Known iceoryx2 behaviour: a send can reach fewer subscribers than connected
            // (e.g. before a subscriber attached its side of the connection). Resend with the
            // same sequence number; consumers drop the duplicates.
            self.stats.borrow_mut().retries += 1;
            if stop_requested() {
                return Err(TransportError::Stopped);
            }
            if start.elapsed() > RETRY_LIMIT {
                return Err(TransportError::Undelivered {
                    service: self.service.clone(),
                    delivered,
                    expected,
                    waited: start.elapsed(),
                });
            }
            std::thread::sleep(Duration::from_micros(200));
        };
        self.notifier
            .notify()
            .map_err(|e| TransportError::iox("notify", &self.service, e))?;
        if flags & FLAG_END_OF_STREAM == 0 {
            let mut stats = self.stats.borrow_mut();
            stats.messages += 1;
            stats.bytes += sent_len as u64;
        }
        Ok(())
    }

    /// Ends the stream: consumers see `None` after the messages already sent. Dropping the
    /// port closes it too.
    pub fn close(&mut self) -> Result<(), TransportError> {
        if self.closed {
            return Ok(());
        }
        let result = if stop_requested() && !self.connected {
            Ok(())
        } else {
            self.send_raw(None, b"null", 0, &mut |_| {}, FLAG_END_OF_STREAM)
        };
        self.closed = true;
        result
    }

    /// Blocks until every consumer has disconnected (dropped its input), e.g. so that a
    /// frame store's owner outlives its readers. Dead consumers are reaped on the way.
    pub fn wait_until_consumers_left(&mut self, prefix: &str) -> Result<(), TransportError> {
        let waiting = self.meter.waiting();
        let started = Instant::now();
        let mut last_reap = started;
        while self.factory.dynamic_config().number_of_subscribers() > 0 {
            if stop_requested() {
                return Err(TransportError::Stopped);
            }
            if last_reap.elapsed() > REAP_AFTER {
                last_reap = Instant::now();
                let _ = crate::iox::remove_stale_nodes(prefix);
            }
            std::thread::sleep(crate::iox::poll_pause(
                started.elapsed(),
                Duration::from_millis(10),
            ));
        }
        drop(waiting);
        Ok(())
    }

    pub(crate) fn stats(&self) -> &Rc<RefCell<PortStats>> {
        &self.stats
    }
}

/// The sending end of a stream, as a stage holds it.
///
/// iceoryx2 drops a subscriber's queued samples once their publisher is gone, so a producer
/// that exited right after its last send would lose it. Dropping an `OutputPort` therefore
/// ends the stream (end-of-stream marker) but keeps the publisher alive in this process
/// until [`linger`] — called by the stage harness after `Stage::run` returned and every
/// port was dropped — has seen every consumer let go. Waiting at exit rather than in
/// `close` means no stage can block on a consumer that still waits for its other outputs.
pub struct OutputPort {
    stream: Option<Box<OutputStream>>,
}

impl OutputPort {
    /// Creates the services of output `port` named `service` for `consumers` consumers.
    pub fn create(
        transport: &Transport,
        meter: &Meter,
        port: &str,
        service: &str,
        consumers: usize,
        options: OutputOptions,
    ) -> Result<Self, TransportError> {
        Self::create_with_direction(transport, meter, port, service, consumers, options, "out")
    }

    pub(crate) fn create_with_direction(
        transport: &Transport,
        meter: &Meter,
        port: &str,
        service: &str,
        consumers: usize,
        options: OutputOptions,
        direction: &str,
    ) -> Result<Self, TransportError> {
        let stream = OutputStream::create_with_direction(
            transport, meter, port, service, consumers, options, direction,
        )?;
        Ok(OutputPort {
            stream: Some(Box::new(stream)),
        })
    }
}

impl OutputPort {
    /// Lets the stream go without its end-of-stream marker: its consumers see the producer
    /// gone, as if it had crashed, rather than a stream that ended well. For a port that
    /// republishes a stream from elsewhere (a bridge to another host) whose source failed.
    pub fn abandon(mut self) {
        if let Some(mut stream) = self.stream.take() {
            stream.closed = true;
        }
    }
}

impl std::fmt::Debug for OutputPort {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.stream.fmt(f)
    }
}

impl std::ops::Deref for OutputPort {
    type Target = OutputStream;
    fn deref(&self) -> &OutputStream {
        // `stream` is only taken in `drop`.
        self.stream.as_deref().expect("output port used after drop")
    }
}

impl std::ops::DerefMut for OutputPort {
    fn deref_mut(&mut self) -> &mut OutputStream {
        self.stream
            .as_deref_mut()
            .expect("output port used after drop")
    }
}

thread_local! {
    /// Closed streams whose consumers may still be reading (see [`OutputPort`]).
    static LINGERING: RefCell<Vec<OutputStream>> = const { RefCell::new(Vec::new()) };
}

impl Drop for OutputPort {
    fn drop(&mut self) {
        let Some(mut stream) = self.stream.take() else {
            return;
        };
        if let Err(e) = stream.close() {
            tracing::debug!(port = %stream.port, "closing output on drop: {e}");
        }
        if stream.connected && stream.consumers > 0 && !stop_requested() {
            LINGERING.with(|l| l.borrow_mut().push(*stream));
        }
    }
}

/// Keeps this process's closed outputs alive until every consumer has let go of them (dead
/// consumers are reaped on the way); returns at once on SIGTERM/SIGINT. The stage harness
/// calls it after the stage returned.
pub fn linger() -> Result<(), TransportError> {
    let streams = LINGERING.with(|l| std::mem::take(&mut *l.borrow_mut()));
    for mut s in streams {
        let prefix = s.prefix.clone();
        s.wait_until_consumers_left(&prefix)?;
    }
    Ok(())
}

/// Views loaned shared memory as bytes.
pub(crate) fn uninit_as_bytes(buf: &mut [MaybeUninit<u8>]) -> &mut [u8] {
    // SAFETY: the slice lies in an mmap'ed shared-memory segment whose bytes are initialised
    // (zeroed by the kernel or written by earlier messages); `u8` has no invalid values, so
    // treating them as `u8` only ever exposes stale data, which every writer overwrites.
    unsafe { std::slice::from_raw_parts_mut(buf.as_mut_ptr() as *mut u8, buf.len()) }
}

/// One received message, borrowed in place from shared memory until dropped: a stream
/// sample, or a frame-store frame fetched again from its source (a response in the
/// source's shared memory), which reads the same.
pub struct Received {
    inner: Borrowed,
    layout: Layout,
}

/// Where a [`Received`] lies.
pub(crate) enum Borrowed {
    Sample(Sample<Ipc, [u8], MsgHeader>),
    Fetched(iceoryx2::response::Response<Ipc, [u8], MsgHeader>),
    /// A copy in this process's memory ([`Received::to_owned_copy`]); the words keep the
    /// blob as aligned as in shared memory.
    Owned(MsgHeader, Vec<u64>, usize),
}

impl Borrowed {
    fn user_header(&self) -> &MsgHeader {
        match self {
            Borrowed::Sample(s) => s.user_header(),
            Borrowed::Fetched(r) => r.user_header(),
            Borrowed::Owned(h, _, _) => h,
        }
    }

    fn payload(&self) -> &[u8] {
        match self {
            Borrowed::Sample(s) => s.payload(),
            Borrowed::Fetched(r) => r.payload(),
            Borrowed::Owned(_, words, len) => &bytemuck_bytes(words)[..*len],
        }
    }
}

/// The bytes of `words`.
fn bytemuck_bytes(words: &[u64]) -> &[u8] {
    // SAFETY: u64 has no padding and every byte pattern is a valid u8; the slice covers
    // exactly the words' memory.
    unsafe { std::slice::from_raw_parts(words.as_ptr() as *const u8, words.len() * 8) }
}

impl Received {
    pub(crate) fn new(inner: Borrowed, layout: Layout) -> Self {
        Received { inner, layout }
    }

    /// True when the store's source can send this frame again ([`crate::Held`] lets such
    /// frames go beyond its window). A copy ([`Received::to_owned_copy`]) is not: it holds
    /// no shared memory.
    pub fn is_refetchable(&self) -> bool {
        self.header().is_refetchable() && !matches!(self.inner, Borrowed::Owned(..))
    }

    /// True for a frame fetched again from its store's source (a response chunk).
    pub(crate) fn is_fetched(&self) -> bool {
        matches!(self.inner, Borrowed::Fetched(_))
    }

    /// The message copied into this process's memory, for a stage that must keep more
    /// frames at once than a bounded store's window lets it hold in shared memory.
    pub fn to_owned_copy(&self) -> Received {
        let payload = self.inner.payload();
        let mut words = vec![0u64; payload.len().div_ceil(8)];
        // SAFETY: as in `bytemuck_bytes`, for a mutable view of the words.
        let bytes = unsafe {
            std::slice::from_raw_parts_mut(words.as_mut_ptr() as *mut u8, words.len() * 8)
        };
        bytes[..payload.len()].copy_from_slice(payload);
        Received {
            inner: Borrowed::Owned(*self.inner.user_header(), words, payload.len()),
            layout: self.layout,
        }
    }
}

impl std::fmt::Debug for Received {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Received")
            .field("header", self.inner.user_header())
            .finish()
    }
}

crate::wire::impl_message_view!(Received, inner);

/// The receiving end of a stream.
pub struct InputPort {
    port: String,
    service: String,
    factory: PubSubFactory<Ipc, [u8], MsgHeader>,
    subscriber: Subscriber<Ipc, [u8], MsgHeader>,
    listener: Listener<Ipc>,
    _event: EventFactory<Ipc>,
    last_seq: u64,
    ended: bool,
    /// The stream ended with its producer's end-of-stream marker (not with the producer gone).
    ended_by_producer: bool,
    prefix: String,
    last_message: Instant,
    last_reap: Instant,
    /// A frame of this stream said it can be fetched again ([`FLAG_REFETCHABLE`]).
    refetchable: bool,
    stats: Rc<RefCell<PortStats>>,
    meter: Meter,
}

impl std::fmt::Debug for InputPort {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("InputPort")
            .field("port", &self.port)
            .field("service", &self.service)
            .finish()
    }
}

impl InputPort {
    /// Opens input `port` reading the output service `service`, waiting (bounded) until
    /// its producer has created it.
    pub fn open(
        transport: &Transport,
        meter: &Meter,
        port: &str,
        service: &str,
    ) -> Result<Self, TransportError> {
        Self::open_with_direction(transport, meter, port, service, "in")
    }

    pub(crate) fn open_with_direction(
        transport: &Transport,
        meter: &Meter,
        port: &str,
        service: &str,
        direction: &str,
    ) -> Result<Self, TransportError> {
        let name = service_name(service)?;
        let start = Instant::now();
        let waiting = meter.waiting();
        let timeout = connect_timeout();
        let wait = |what: &str| -> Result<(), TransportError> {
            if stop_requested() {
                return Err(TransportError::Stopped);
            }
            if start.elapsed() > timeout {
                return Err(TransportError::Timeout {
                    service: service.to_string(),
                    what: what.to_string(),
                    waited: start.elapsed(),
                });
            }
            std::thread::sleep(crate::iox::poll_pause(
                start.elapsed(),
                Duration::from_millis(5),
            ));
            Ok(())
        };
        let factory = loop {
            match transport
                .node()
                .service_builder(&name)
                .publish_subscribe::<[u8]>()
                .user_header::<MsgHeader>()
                .open()
            {
                Ok(f) if f.dynamic_config().number_of_publishers() > 0 => break f,
                Ok(_) => wait("its publisher")?,
                Err(_) => wait("the producer to create the service")?,
            }
        };
        let event = loop {
            match transport.node().service_builder(&name).event().open() {
                Ok(e) => break e,
                Err(_) => wait("the producer's event service")?,
            }
        };
        drop(waiting);
        let listener = event
            .listener_builder()
            .create()
            .map_err(|e| TransportError::iox("listener create", service, e))?;
        let subscriber = factory
            .subscriber_builder()
            .create()
            .map_err(|e| TransportError::iox("subscriber create", service, e))?;
        Ok(InputPort {
            port: port.to_string(),
            service: service.to_string(),
            factory,
            subscriber,
            listener,
            _event: event,
            last_seq: 0,
            ended: false,
            ended_by_producer: false,
            prefix: transport.prefix().to_string(),
            last_message: Instant::now(),
            last_reap: Instant::now(),
            refetchable: false,
            stats: meter.register(port, direction, service),
            meter: meter.clone(),
        })
    }

    pub fn name(&self) -> &str {
        &self.port
    }

    pub fn service(&self) -> &str {
        &self.service
    }

    /// True once the stream ended (end-of-stream seen or producer gone).
    pub fn is_ended(&self) -> bool {
        self.ended
    }

    /// True once the stream ended with its producer's end-of-stream marker; false while it
    /// runs and when the producer went away without one (it crashed or was killed).
    pub fn ended_by_producer(&self) -> bool {
        self.ended_by_producer
    }

    /// The sizing of the producer's service, for a port that republishes this stream
    /// elsewhere (a bridge to another host): its queue and hold limits, and its publisher's
    /// current message capacity.
    pub fn producer_options(&self) -> OutputOptions {
        let statics = self.factory.static_config();
        let mut initial_max_len = OutputOptions::default().initial_max_len;
        let mut growable = true;
        self.factory.dynamic_config().list_publishers(|p| {
            initial_max_len = p.max_slice_len.max(1);
            growable = p.data_segment_type == iceoryx2::port::DataSegmentType::Dynamic;
            iceoryx2::prelude::CallbackProgression::Stop
        });
        OutputOptions {
            initial_max_len,
            buffer: statics.subscriber_max_buffer_size(),
            max_borrowed: statics.subscriber_max_borrowed_samples(),
            growable,
        }
    }

    /// True once a frame arrived that its source can send again: the store is bounded, and
    /// this subscription keeps the source serving such requests while it exists.
    pub fn is_refetchable(&self) -> bool {
        self.refetchable
    }

    /// Messages this consumer may hold at once (the service's setting).
    pub fn max_borrowed(&self) -> usize {
        self.factory
            .static_config()
            .subscriber_max_borrowed_samples()
    }

    /// Blocks until the next message; `None` once the stream ended.
    pub fn recv(&mut self) -> Result<Option<Received>, TransportError> {
        self.recv_timeout(None).map(|r| match r {
            Recv::Message(m) => Some(m),
            Recv::Ended | Recv::Timeout => None,
        })
    }

    /// Blocks until the next message, the end of the stream or `timeout` (None = forever).
    pub fn recv_timeout(&mut self, timeout: Option<Duration>) -> Result<Recv, TransportError> {
        let _timer = self.meter.transport();
        let start = Instant::now();
        let mut just_waited = false;
        loop {
            // A wait already consumed the events that woke it.
            if !just_waited {
                self.drain_events()?;
            }
            if let Some(m) = self.try_recv()? {
                return Ok(Recv::Message(m));
            }
            if self.ended {
                return Ok(Recv::Ended);
            }
            if stop_requested() {
                return Err(TransportError::Stopped);
            }
            let mut slice = WAIT_SLICE;
            if let Some(t) = timeout {
                let left = t.saturating_sub(start.elapsed());
                if left.is_zero() {
                    return Ok(Recv::Timeout);
                }
                slice = slice.min(left);
            }
            self.reap_dead_producers();
            let waiting = self.meter.waiting();
            let result = self.listener.timed_wait(|_| {}, slice);
            just_waited = true;
            drop(waiting);
            if let Err(e) = result {
                if !stop_requested() {
                    return Err(TransportError::iox("listener wait", &self.service, e));
                }
            }
        }
    }

    /// The next message if one is queued; never blocks. `None` also when the stream ended
    /// (see [`InputPort::is_ended`]).
    pub fn try_recv(&mut self) -> Result<Option<Received>, TransportError> {
        let _timer = self.meter.transport();
        if self.ended {
            return Ok(None);
        }
        if let Some(m) = self.receive_one()? {
            return Ok(Some(m));
        }
        if self.factory.dynamic_config().number_of_publishers() == 0 {
            // The producer is gone; take what it sent before it left, then end.
            if let Some(m) = self.receive_one()? {
                return Ok(Some(m));
            }
            if !self.ended {
                tracing::warn!(port = %self.port, service = %self.service, "producer left without end-of-stream");
                self.ended = true;
            }
        }
        Ok(None)
    }

    fn receive_one(&mut self) -> Result<Option<Received>, TransportError> {
        loop {
            let Some(sample) = self
                .subscriber
                .receive()
                .map_err(|e| TransportError::iox("receive", &self.service, e))?
            else {
                return Ok(None);
            };
            let header = *sample.user_header();
            if header.seq <= self.last_seq {
                self.stats.borrow_mut().duplicates += 1;
                continue;
            }
            self.last_seq = header.seq;
            self.last_message = Instant::now();
            if header.is_end_of_stream() {
                self.ended = true;
                self.ended_by_producer = true;
                return Ok(None);
            }
            let layout = Layout::from_header(&header, sample.payload().len())?;
            let mut stats = self.stats.borrow_mut();
            stats.messages += 1;
            stats.bytes += layout.total() as u64;
            if header.is_refetchable() {
                self.refetchable = true;
            }
            return Ok(Some(Received::new(Borrowed::Sample(sample), layout)));
        }
    }

    /// After a quiet spell, removes dead nodes of this run so that a producer that crashed
    /// (and so never sent end-of-stream) stops counting as connected and the stream ends
    /// instead of hanging.
    fn reap_dead_producers(&mut self) {
        if self.last_message.elapsed() > REAP_AFTER && self.last_reap.elapsed() > REAP_AFTER {
            self.last_reap = Instant::now();
            match crate::iox::remove_stale_nodes(&self.prefix) {
                Ok(r) if r.dead_removed > 0 => {
                    tracing::warn!(port = %self.port, "removed {} dead node(s)", r.dead_removed)
                }
                Ok(_) => {}
                Err(e) => tracing::debug!(port = %self.port, "dead node check failed: {e}"),
            }
        }
    }

    /// Consumes pending wake-up events so that a level-triggered wait does not spin.
    pub(crate) fn drain_events(&self) -> Result<(), TransportError> {
        self.listener
            .try_wait(|_| {})
            .map_err(|e| TransportError::iox("listener try_wait", &self.service, e))?;
        Ok(())
    }

    pub(crate) fn listener(&self) -> &Listener<Ipc> {
        &self.listener
    }

    pub(crate) fn stats(&self) -> &Rc<RefCell<PortStats>> {
        &self.stats
    }
}

/// Outcome of a bounded receive.
#[derive(Debug)]
pub enum Recv {
    Message(Received),
    Ended,
    Timeout,
}

/// Waits on several inputs at once: the next message from any of them as `(index, message)`,
/// or `None` once every input ended. Inputs are served round-robin from `*cursor` so that a
/// busy input cannot starve the others.
pub fn recv_any(
    inputs: &mut [&mut InputPort],
    cursor: &mut usize,
) -> Result<Option<(usize, Received)>, TransportError> {
    let n = inputs.len();
    if n == 0 {
        return Ok(None);
    }
    let _timer = inputs[0].meter.transport();
    loop {
        // Messages are taken from the queues whatever the wake-up events say; the events
        // are drained below, after a wait, and only on the inputs whose socket woke it (an
        // event left from an earlier call makes one wait return at once, no more).
        for step in 0..n {
            let i = (*cursor + step) % n;
            if let Some(m) = inputs[i].try_recv()? {
                *cursor = (i + 1) % n;
                return Ok(Some((i, m)));
            }
        }
        if inputs.iter().all(|i| i.is_ended()) {
            return Ok(None);
        }
        if stop_requested() {
            return Err(TransportError::Stopped);
        }
        for input in inputs.iter_mut() {
            input.reap_dead_producers();
        }
        // poll(2) on the listeners' sockets rather than an iceoryx2 WaitSet: a WaitSet is an
        // epoll instance built per wait, and iceoryx2 reads /proc/sys/fs/epoll/max_user_watches
        // on every attach (about 12 000 /proc reads in a 300-frame demo run).
        let waiting: Vec<usize> = (0..n).filter(|&i| !inputs[i].is_ended()).collect();
        let mut fds: Vec<libc::pollfd> = waiting
            .iter()
            .map(|&i| libc::pollfd {
                // SAFETY: the descriptor stays owned by the listener, which outlives the call.
                fd: unsafe { inputs[i].listener().file_descriptor().native_handle() },
                events: libc::POLLIN,
                revents: 0,
            })
            .collect();
        let wait = inputs[0].meter.waiting();
        let timeout_ms = i32::try_from(WAIT_SLICE.as_millis()).unwrap_or(i32::MAX);
        // SAFETY: `fds` is a valid array of `fds.len()` pollfd structs for the call.
        let rc = unsafe { libc::poll(fds.as_mut_ptr(), fds.len() as libc::nfds_t, timeout_ms) };
        drop(wait);
        if rc < 0 {
            let err = std::io::Error::last_os_error();
            if err.kind() != std::io::ErrorKind::Interrupted && !stop_requested() {
                return Err(TransportError::iox("poll", "recv_any", err));
            }
        }
        for (fd, &i) in fds.iter().zip(&waiting) {
            if fd.revents != 0 {
                inputs[i].drain_events()?;
            }
        }
    }
}
