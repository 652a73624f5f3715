//! Frame-store messages read in place: pixels as an image, depth as metres checked against
//! the camera (the messages themselves are held by `sm_runtime::Held`).

use anyhow::Context;
use sm_messages::{CameraIntrinsics, Depth, Frame};
use sm_runtime::Received;
use sm_vision::RgbImage;

use sm_geometry::camera::DepthView;

/// A copy of a frame's RGB pixels (XFeat takes owned images).
pub fn rgb_image(m: &Received) -> anyhow::Result<RgbImage> {
    let f: Frame = m.meta().context("decoding a Frame header")?;
    Ok(RgbImage::from_frame(&f, m.blob())?)
}

/// The depth header of a held `Depth` message.
pub fn depth_header(m: &Received) -> anyhow::Result<Depth> {
    m.meta().context("decoding a Depth header")
}

/// A `Depth` message's metres in place, checked against the camera.
pub fn depth_view<'a>(m: &'a Received, camera: &CameraIntrinsics) -> anyhow::Result<DepthView<'a>> {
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
