//! Frame-store messages read in place: pixels as an image view, depth as a depth map (the
//! messages themselves are held by `sm_runtime::Held`, received through `Events`).

use anyhow::Context;
use sm_messages::{Frame, PixelFormat};
use sm_onnx::ImageRef;
use sm_runtime::Received;

use crate::depth::{DepthMap, OutputKind};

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
