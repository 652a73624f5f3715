//! Frame-store messages held in place by frame index.
//!
//! The stores are taken as plain inputs (not `FrameStoreReader`s) so that every input takes
//! part in one `recv_any`: waiting on one store while another input fills up would stall the
//! source, and with it the graph. Pixels and depth stay in shared memory until released.

use std::collections::{BTreeMap, BTreeSet};

use anyhow::Context;
use sm_messages::{CameraIntrinsics, Depth, Frame, PixelFormat};
use sm_runtime::Received;
use sm_vision::RgbImage;

use crate::camera::DepthView;

/// Received messages by the index the store published them under.
#[derive(Default)]
pub(crate) struct Held {
    messages: BTreeMap<u64, Received>,
}

impl Held {
    pub fn insert(&mut self, m: Received) {
        self.messages.insert(m.key(), m);
    }

    pub fn get(&self, index: u64) -> Option<&Received> {
        self.messages.get(&index)
    }

    /// Indices held, ascending.
    pub fn indices(&self) -> impl Iterator<Item = u64> + '_ {
        self.messages.keys().copied()
    }

    /// Gives every message not in `keep` back to the producer.
    pub fn release_all_but(&mut self, keep: &BTreeSet<u64>) {
        self.messages.retain(|i, _| keep.contains(i));
    }
}

/// A copy of a frame's RGB pixels (XFeat takes owned images).
pub(crate) fn rgb_image(m: &Received) -> anyhow::Result<RgbImage> {
    let f: Frame = m.meta().context("decoding a Frame header")?;
    anyhow::ensure!(
        f.format == PixelFormat::Rgb8,
        "frame {} is {:?}, matching needs Rgb8",
        f.index,
        f.format
    );
    RgbImage::new(f.width, f.height, m.blob().to_vec())
        .with_context(|| format!("pixels of frame {}", f.index))
}

/// The depth header of a held `Depth` message.
pub(crate) fn depth_header(m: &Received) -> anyhow::Result<Depth> {
    m.meta().context("decoding a Depth header")
}

/// A `Depth` message's metres in place, checked against the camera.
pub(crate) fn depth_view<'a>(
    m: &'a Received,
    camera: &CameraIntrinsics,
) -> anyhow::Result<DepthView<'a>> {
    let h = depth_header(m)?;
    anyhow::ensure!(
        h.width == camera.width && h.height == camera.height,
        "depth of frame {} is {}x{} but the camera is {}x{}",
        h.index,
        h.width,
        h.height,
        camera.width,
        camera.height
    );
    anyhow::ensure!(
        h.metric,
        "depth of frame {} ({}) is not metric: align it first (depth.model with a metric cue)",
        h.index,
        h.source
    );
    let data = m
        .blob_f32()
        .with_context(|| format!("depth pixels of frame {}", h.index))?;
    DepthView::new(h.width, h.height, data).with_context(|| format!("depth of frame {}", h.index))
}
