//! Random access to the video buffer by frame index, with the pixels in shared memory once.
//!
//! The source publishes every frame once on a stream whose service lets each consumer hold
//! (borrow) up to `capacity` samples. A [`FrameStoreReader`] keeps the samples it received,
//! indexed by frame index, so `get(i)` is a map lookup into the producer's shared-memory
//! segment: no request round trip, no copy into the consumer's heap. All consumers map the
//! same chunks, so a 300-frame buffer costs 300 chunks however many stages read it; the
//! writer's port stats carry that figure (`shm_bytes`), readers count only what they read.

use std::collections::BTreeMap;
use std::time::Duration;

use serde::{Deserialize, Serialize};

use crate::error::TransportError;
use crate::pubsub::{InputPort, OutputOptions, OutputPort, Received};
use crate::reqres::{Request, ServerPort};
use crate::signal::stop_requested;
use crate::wire::FLAG_REFETCHABLE;

/// The service that sends a bounded store's frames again, beside the store's own.
pub fn fetch_service(store_service: &str) -> String {
    format!("{store_service}/fetch")
}

/// A reader's request for frame `index` again.
#[derive(Debug, Serialize, Deserialize)]
pub(crate) struct FetchRequest {
    pub index: u64,
}

/// What a source sends again for a fetched frame: its meta and pixels, as first published.
#[derive(Debug)]
pub struct Refetched {
    meta: Vec<u8>,
    blob: Vec<u8>,
}

impl Refetched {
    pub fn new<M: Serialize>(meta: &M, blob: Vec<u8>) -> Result<Self, TransportError> {
        let meta = serde_json::to_vec(meta).map_err(TransportError::Encode)?;
        Ok(Refetched { meta, blob })
    }
}

/// How long a source with nothing to answer waits before looking again.
const SERVE_POLL: Duration = Duration::from_millis(2);
/// How long every reader must stay gone before a bounded store's source ends.
const READERS_LEFT_FOR: Duration = Duration::from_millis(500);

/// The producing side (the source stage).
#[derive(Debug)]
pub struct FrameStoreWriter {
    port: OutputPort,
    prefix: String,
    published: u64,
    chunk_bytes: u64,
    /// A bounded store's fetch service: readers keep a window of frames and ask for the
    /// others again by index.
    fetch: Option<ServerPort>,
    fetched: u64,
}

impl FrameStoreWriter {
    /// Service sizing of a bounded store: each reader holds at most `window` frames of at
    /// most `max_message_bytes` and fetches the others again ([`crate::Held`]).
    pub fn window_options(window: usize, max_message_bytes: usize) -> OutputOptions {
        OutputOptions {
            initial_max_len: max_message_bytes.max(1) + crate::wire::BLOB_ALIGN,
            buffer: window.max(2),
            max_borrowed: window.max(2) + 2,
            growable: false,
        }
    }

    /// Service sizing of a store of `capacity` frames of at most `max_message_bytes`.
    pub fn options(capacity: usize, max_message_bytes: usize) -> OutputOptions {
        OutputOptions {
            initial_max_len: max_message_bytes.max(1) + crate::wire::BLOB_ALIGN,
            // The whole buffer may queue at a reader: a reader busy elsewhere (waiting on a
            // service, say) must never stall the source and with it every other reader. The
            // segment is reserved for that but only chunks actually published are touched.
            buffer: capacity.max(1) + 2,
            max_borrowed: capacity.max(1) + 2,
            growable: false,
        }
    }

    pub(crate) fn new(port: OutputPort, prefix: String, fetch: Option<ServerPort>) -> Self {
        port.stats().borrow_mut().direction = "store_out".into();
        FrameStoreWriter {
            port,
            prefix,
            published: 0,
            chunk_bytes: 0,
            fetch,
            fetched: 0,
        }
    }

    /// True when readers keep a window and fetch the other frames again.
    pub fn is_bounded(&self) -> bool {
        self.fetch.is_some()
    }

    /// Frames sent again on request so far.
    pub fn fetched(&self) -> u64 {
        self.fetched
    }

    /// Publishes frame `index` (meta + pixels written in place by `fill`).
    pub fn publish<M: Serialize, F: FnMut(&mut [u8])>(
        &mut self,
        index: u64,
        meta: &M,
        blob_len: usize,
        mut fill: F,
    ) -> Result<(), TransportError> {
        let meta = serde_json::to_vec(meta).map_err(TransportError::Encode)?;
        let total = crate::wire::Layout::loan_len(meta.len(), blob_len) as u64;
        let flags = if self.is_bounded() {
            FLAG_REFETCHABLE
        } else {
            0
        };
        self.port
            .send_keyed(index, &meta, blob_len, &mut fill, flags)?;
        self.published += 1;
        self.chunk_bytes = self.chunk_bytes.max(total);
        // Each published frame occupies one chunk of the segment until every reader releases
        // it; this is the store's shared-memory cost, counted once, here. A bounded store
        // reuses its chunks; its real resident size is sampled by the supervisor.
        if !self.is_bounded() {
            self.port.stats().borrow_mut().shm_bytes = Some(self.published * self.chunk_bytes);
        }
        Ok(())
    }

    /// Answers the fetch requests waiting now with `answer(index)` (`None`: no such
    /// frame); returns how many. A bounded store's source calls it between frames.
    pub fn serve<E: From<TransportError>>(
        &mut self,
        answer: &mut dyn FnMut(u64) -> Result<Option<Refetched>, E>,
    ) -> Result<usize, E> {
        let mut n = 0;
        while let Some(request) = match self.fetch.as_mut() {
            Some(server) => server.try_recv()?,
            None => None,
        } {
            let index = request.meta::<FetchRequest>()?.index;
            respond_fetch(request, index, answer(index)?)?;
            self.fetched += 1;
            n += 1;
        }
        Ok(n)
    }

    /// No reader subscribed, and every reader that fetched has said goodbye (or none has
    /// been connected to the fetch service for a while).
    fn readers_left(&mut self) -> bool {
        self.fetch.as_mut().is_none_or(ServerPort::askers_gone)
            && self.port.consumers_connected() == 0
    }

    /// Frames published so far.
    pub fn published(&self) -> u64 {
        self.published
    }

    /// Bytes of shared memory the stored frames occupy (frames × largest message).
    pub fn shm_bytes(&self) -> u64 {
        self.published * self.chunk_bytes
    }

    /// Ends the stream (readers keep what they hold).
    pub fn close(&mut self) -> Result<(), TransportError> {
        self.port.close()
    }

    /// Ends the stream and waits until every reader has let go of the store. The frames
    /// stay valid in readers even if the owner exits first (the mapping outlives the file),
    /// but waiting keeps the store's files, owner and memory figures in one place.
    pub fn finish(&mut self) -> Result<(), TransportError> {
        self.port.close()?;
        self.port.wait_until_consumers_left(&self.prefix)
    }
}

fn respond_fetch(
    request: Request,
    index: u64,
    frame: Option<Refetched>,
) -> Result<(), TransportError> {
    match frame {
        Some(f) => request.respond_frame(index, &f.meta, &f.blob),
        None => request.respond(&serde_json::Value::Null),
    }
}

/// Ends every store in `stores` and waits until each one's readers have let go, answering
/// the bounded ones' fetch requests meanwhile with `answer(store, index)`: a reader keeps
/// its subscription while it may still fetch, so the source outlives every request.
pub fn finish_serving<E: From<TransportError>>(
    stores: &mut [&mut FrameStoreWriter],
    answer: &mut dyn FnMut(usize, u64) -> Result<Option<Refetched>, E>,
) -> Result<(), E> {
    for s in stores.iter_mut() {
        s.port.close()?;
    }
    if stores.iter().all(|s| !s.is_bounded()) {
        for s in stores.iter_mut() {
            s.finish()?;
        }
        return Ok(());
    }
    let prefix = stores.first().map(|s| s.prefix.clone()).unwrap_or_default();
    let mut last_reap = std::time::Instant::now();
    let mut left_since: Option<std::time::Instant> = None;
    loop {
        let mut served = 0;
        for (k, s) in stores.iter_mut().enumerate() {
            served += s.serve(&mut |i| answer(k, i))?;
        }
        if served > 0 {
            left_since = None;
            continue;
        }
        // Gone only if it stays so: on a loaded machine iceoryx2's subscriber count was
        // read as zero while readers were subscribed and fetching.
        if stores.iter_mut().all(|s| s.readers_left()) {
            let since = *left_since.get_or_insert_with(std::time::Instant::now);
            if since.elapsed() >= READERS_LEFT_FOR {
                return Ok(());
            }
        } else {
            left_since = None;
        }
        if stop_requested() {
            return Err(TransportError::Stopped.into());
        }
        if last_reap.elapsed() > Duration::from_secs(10) {
            // A reader that crashed never lets go by itself.
            last_reap = std::time::Instant::now();
            let _ = crate::iox::remove_stale_nodes(&prefix);
        }
        std::thread::sleep(SERVE_POLL);
    }
}

/// The consuming side: holds received frames by index.
#[derive(Debug)]
pub struct FrameStoreReader {
    input: InputPort,
    frames: BTreeMap<u64, Received>,
    peak: usize,
}

impl FrameStoreReader {
    pub(crate) fn new(input: InputPort) -> Self {
        input.stats().borrow_mut().direction = "store_in".into();
        FrameStoreReader {
            input,
            frames: BTreeMap::new(),
            peak: 0,
        }
    }

    /// Frame `index`, waiting until it arrives; `None` when the stream ended without it (or
    /// it was released).
    pub fn get(&mut self, index: u64) -> Result<Option<&Received>, TransportError> {
        while !self.frames.contains_key(&index) {
            if self.input.is_ended()
                || self
                    .frames
                    .last_key_value()
                    .is_some_and(|(k, _)| *k > index)
            {
                return Ok(None);
            }
            if self.receive_blocking()?.is_none() {
                return Ok(None);
            }
        }
        Ok(self.frames.get(&index))
    }

    /// Frame `index` if it already arrived (takes whatever is queued, never blocks).
    pub fn try_get(&mut self, index: u64) -> Result<Option<&Received>, TransportError> {
        self.poll()?;
        Ok(self.frames.get(&index))
    }

    /// Waits for the next frame and returns its index; `None` at end of stream. Lets a stage
    /// process frames in stream order while keeping them for random access later.
    pub fn next_index(&mut self) -> Result<Option<u64>, TransportError> {
        self.receive_blocking()
    }

    /// Takes every frame queued now; returns how many arrived.
    pub fn poll(&mut self) -> Result<usize, TransportError> {
        let mut n = 0;
        while let Some(m) = self.input.try_recv()? {
            self.insert(m);
            n += 1;
        }
        Ok(n)
    }

    /// Receives until the stream ends; returns the number of frames held.
    pub fn fill(&mut self) -> Result<usize, TransportError> {
        while self.receive_blocking()?.is_some() {}
        Ok(self.frames.len())
    }

    /// Releases frame `index` back to the producer's pool.
    pub fn release(&mut self, index: u64) -> bool {
        self.frames.remove(&index).is_some()
    }

    /// Releases every frame with an index below `index`.
    pub fn release_before(&mut self, index: u64) {
        let keep = self.frames.split_off(&index);
        self.frames = keep;
    }

    /// Indices held, ascending.
    pub fn indices(&self) -> impl Iterator<Item = u64> + '_ {
        self.frames.keys().copied()
    }

    pub fn len(&self) -> usize {
        self.frames.len()
    }

    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// True once the producer ended the stream.
    pub fn is_ended(&self) -> bool {
        self.input.is_ended()
    }

    fn receive_blocking(&mut self) -> Result<Option<u64>, TransportError> {
        match self.input.recv() {
            Ok(Some(m)) => Ok(Some(self.insert(m))),
            Ok(None) => Ok(None),
            Err(TransportError::Iceoryx { op: "receive", service, detail }) if detail.contains("ExceedsMaxBorrow") => {
                Err(TransportError::Iceoryx {
                    op: "receive",
                    service,
                    detail: format!(
                        "frame store reader holds {} frames, the store's capacity; release frames first ({detail})",
                        self.frames.len()
                    ),
                })
            }
            Err(e) => Err(e),
        }
    }

    fn insert(&mut self, m: Received) -> u64 {
        let key = m.key();
        self.frames.insert(key, m);
        self.peak = self.peak.max(self.frames.len());
        self.input.stats().borrow_mut().peak_held = Some(self.peak as u64);
        key
    }
}
