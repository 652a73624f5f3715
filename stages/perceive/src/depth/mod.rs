//! Depth: sensor frames converted to metres (`depth.sensor`), monocular depth models with
//! the Depth-Anything-V2 signature (`depth.model`), and per-frame scale alignment of
//! relative depth against a metric cue.

mod align;
pub mod chain;
pub mod metrics;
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

impl DepthMap {
    /// The `Depth` message header and its binary part (little-endian f32 per pixel).
    pub fn to_message(&self, index: u64, source: &str) -> (sm_messages::Depth, Vec<u8>) {
        let header = sm_messages::Depth {
            index,
            width: self.width,
            height: self.height,
            source: source.to_string(),
            metric: self.kind == OutputKind::Metric,
        };
        (
            header,
            self.values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        )
    }

    /// Reads a `Depth` message (header + binary part). Non-metric messages come back as
    /// [`OutputKind::RelativeDisparity`] unless `relative_kind` says otherwise.
    pub fn from_message(
        header: &sm_messages::Depth,
        bytes: &[u8],
        relative_kind: OutputKind,
    ) -> crate::Result<DepthMap> {
        let n = header.width as usize * header.height as usize;
        if bytes.len() != n * 4 {
            return Err(crate::PerceiveError::Input(format!(
                "depth message {}x{} needs {} bytes, got {}",
                header.width,
                header.height,
                n * 4,
                bytes.len()
            )));
        }
        let values = bytes
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        let kind = if header.metric {
            OutputKind::Metric
        } else {
            relative_kind
        };
        Ok(DepthMap {
            width: header.width,
            height: header.height,
            values,
            kind,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn depth_message_round_trips() {
        let map = DepthMap {
            width: 2,
            height: 1,
            values: vec![1.5, 0.0],
            kind: OutputKind::Metric,
        };
        let (header, bytes) = map.to_message(4, SENSOR_KIND);
        assert!(header.metric && header.index == 4 && bytes.len() == 8);
        assert_eq!(
            DepthMap::from_message(&header, &bytes, OutputKind::RelativeDepth).expect("ok"),
            map
        );
        assert!(DepthMap::from_message(&header, &bytes[..4], OutputKind::RelativeDepth).is_err());
    }
}
