//! Depth: sensor frames converted to metres (`depth.sensor`), monocular depth models with
//! the Depth-Anything-V2 signature (`depth.model`), and per-frame scale alignment of
//! relative depth against a metric cue.

mod align;
mod model;
mod sensor;

pub use align::{align_depth, Alignment, MetricCue};
pub use model::{DepthModel, OutputKind};
pub use sensor::{depth_from_u16, SENSOR_KIND};

/// A dense depth-like map at frame resolution. For [`OutputKind::Metric`] the values are
/// metres (0 = invalid); otherwise they are the model's relative output.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthMap {
    pub width: u32,
    pub height: u32,
    pub values: Vec<f32>,
    pub kind: OutputKind,
}

impl DepthMap {
    /// Value at a pixel (no bounds panic: outside is `None`).
    pub fn at(&self, x: u32, y: u32) -> Option<f32> {
        if x < self.width && y < self.height {
            self.values
                .get(y as usize * self.width as usize + x as usize)
                .copied()
        } else {
            None
        }
    }
}
