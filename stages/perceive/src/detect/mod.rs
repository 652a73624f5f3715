//! Object detectors. Every backend turns a batch of frames into per-frame
//! [`sm_messages::Detection`]s with boxes in original pixels, so the stage can swap
//! backends by name (`detect.centernet`, `detect.nanodet`, `detect.oracle`).
//! [`real_boxes`] measures the model detectors on real frames against projected 3D boxes.

mod centernet;
mod nanodet;
mod nms;
mod oracle;
pub mod real_boxes;

pub use centernet::CenterNet;
pub use nanodet::NanoDet;
pub use nms::{iou, nms_per_class};
pub use oracle::{oracle_detections, oracle_instances, oracle_mask, ORACLE_KIND};

use sm_messages::Detection;
use sm_onnx::ImageRef;

use crate::error::{PerceiveError, Result};

/// Thresholds shared by the model detectors.
#[derive(Debug, Clone, PartialEq)]
pub struct DetectConfig {
    /// Detections below this score are dropped.
    pub score_threshold: f32,
    /// Same-class boxes overlapping more than this are suppressed.
    pub iou_threshold: f32,
    /// At most this many detections per frame, best first.
    pub max_detections: usize,
    /// Frames per model call (stage-level batching); models with a fixed batch of 1 still
    /// take the frames of a batch one after the other.
    pub batch_size: usize,
}

impl Default for DetectConfig {
    fn default() -> Self {
        DetectConfig {
            score_threshold: 0.3,
            iou_threshold: 0.6,
            max_detections: 100,
            batch_size: 4,
        }
    }
}

/// A detector backend.
pub trait Detector {
    /// Stage kind, e.g. `detect.centernet`.
    fn kind(&self) -> &str;
    /// Detections per frame, in frame order, best first.
    fn detect(&mut self, frames: &[ImageRef<'_>]) -> Result<Vec<Vec<Detection>>>;
}

/// Loads a model detector by stage kind.
pub fn load_detector(kind: &str, config: DetectConfig) -> Result<Box<dyn Detector>> {
    match kind {
        "detect.centernet" => Ok(Box::new(CenterNet::load(config)?)),
        "detect.nanodet" => Ok(Box::new(NanoDet::load(config)?)),
        other => Err(PerceiveError::Input(format!(
            "unknown detector `{other}` (model detectors: detect.centernet, detect.nanodet; detect.oracle needs instance masks)"
        ))),
    }
}

/// Scores, filters, suppresses and truncates raw candidates of one frame.
pub(crate) fn finish(mut candidates: Vec<Detection>, config: &DetectConfig) -> Vec<Detection> {
    candidates.retain(|d| d.score >= config.score_threshold && d.score.is_finite());
    let mut kept = nms_per_class(candidates, config.iou_threshold);
    kept.truncate(config.max_detections);
    kept
}

/// Clamps a box to the frame.
pub(crate) fn clamp_box(b: [f32; 4], width: u32, height: u32) -> [f32; 4] {
    let (w, h) = (width as f32, height as f32);
    [
        b[0].clamp(0.0, w),
        b[1].clamp(0.0, h),
        b[2].clamp(0.0, w),
        b[3].clamp(0.0, h),
    ]
}

pub(crate) fn label_of(labels: &[String], class: usize) -> String {
    labels
        .get(class)
        .cloned()
        .unwrap_or_else(|| format!("class_{class}"))
}
