//! Frames of a frame-store input held in place (shared memory) by frame index.
//!
//! The stages take a frame store as a plain [`InputPort`] and keep the received messages
//! here instead of in a `FrameStoreReader`, because a reader hides its port and so cannot
//! take part in `recv_any`: a stage that waits on one store while another input (the other
//! store, the key frames) fills up would block the source, and with it the whole graph.
//! Lookups take `&self`, so a batch of frames can be borrowed at once without copying.

use std::collections::{BTreeMap, BTreeSet};

use anyhow::Context;
use sm_messages::{Frame, PixelFormat};
use sm_onnx::ImageRef;
use sm_runtime::Received;

use crate::depth::{DepthMap, OutputKind};

/// Received frames by index, and the indices already let go of.
#[derive(Default)]
pub(crate) struct Held {
    frames: BTreeMap<u64, Received>,
    released: BTreeSet<u64>,
}

impl Held {
    /// Keeps `m` under its key (the frame index the store published it with).
    pub fn insert(&mut self, m: Received) -> u64 {
        let key = m.key();
        self.frames.insert(key, m);
        key
    }

    pub fn get(&self, index: u64) -> Option<&Received> {
        self.frames.get(&index)
    }

    pub fn contains(&self, index: u64) -> bool {
        self.frames.contains_key(&index)
    }

    /// True when `index` was held once and released since.
    pub fn was_released(&self, index: u64) -> bool {
        self.released.contains(&index)
    }

    /// Gives frame `index` back to the producer's pool.
    pub fn release(&mut self, index: u64) {
        if self.frames.remove(&index).is_some() {
            self.released.insert(index);
        }
    }

    /// Releases every held frame not in `keep`.
    pub fn release_all_but(&mut self, keep: &BTreeSet<u64>) {
        let drop: Vec<u64> = self
            .frames
            .keys()
            .copied()
            .filter(|i| !keep.contains(i))
            .collect();
        for i in drop {
            self.release(i);
        }
    }

    /// Frames held now.
    pub fn count(&self) -> usize {
        self.frames.len()
    }

    /// Indices held, ascending.
    pub fn indices(&self) -> Vec<u64> {
        self.frames.keys().copied().collect()
    }
}

/// The RGB pixels of a `Frame` message, checked against its header.
pub(crate) fn rgb_view(m: &Received) -> anyhow::Result<ImageRef<'_>> {
    let frame: Frame = m.meta().context("decoding a Frame header")?;
    anyhow::ensure!(
        frame.format == PixelFormat::Rgb8,
        "frame {} is {:?}, perception needs Rgb8",
        frame.index,
        frame.format
    );
    ImageRef::new(m.blob(), frame.width, frame.height)
        .with_context(|| format!("frame {}", frame.index))
}

/// A `Depth` message as a depth map (heap copy of one frame, for processing only).
pub(crate) fn depth_map(m: &Received) -> anyhow::Result<DepthMap> {
    let header: sm_messages::Depth = m.meta().context("decoding a Depth header")?;
    DepthMap::from_message(&header, m.blob(), OutputKind::RelativeDisparity)
        .with_context(|| format!("depth of frame {}", header.index))
}
