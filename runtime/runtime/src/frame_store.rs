//! Random access to the video buffer by frame index, with the pixels in shared memory once.
//!
//! The source publishes every frame once on a stream whose service lets each consumer hold
//! (borrow) up to `capacity` samples. A [`FrameStoreReader`] keeps the samples it received,
//! indexed by frame index, so `get(i)` is a map lookup into the producer's shared-memory
//! segment: no request round trip, no copy into the consumer's heap. All consumers map the
//! same chunks, so a 300-frame buffer costs 300 chunks however many stages read it; the
//! writer's port stats carry that figure (`shm_bytes`), readers count only what they read.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::error::TransportError;
use crate::pubsub::{InputPort, OutputOptions, OutputPort, Received};

/// The producing side (the source stage).
#[derive(Debug)]
pub struct FrameStoreWriter {
    port: OutputPort,
    prefix: String,
    published: u64,
    chunk_bytes: u64,
}

impl FrameStoreWriter {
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

    pub(crate) fn new(port: OutputPort, prefix: String) -> Self {
        port.stats().borrow_mut().direction = "store_out".into();
        FrameStoreWriter {
            port,
            prefix,
            published: 0,
            chunk_bytes: 0,
        }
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
        self.port.send_keyed(index, &meta, blob_len, &mut fill)?;
        self.published += 1;
        self.chunk_bytes = self.chunk_bytes.max(total);
        // Each published frame occupies one chunk of the segment until every reader releases
        // it; this is the store's shared-memory cost, counted once, here.
        self.port.stats().borrow_mut().shm_bytes = Some(self.published * self.chunk_bytes);
        Ok(())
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
