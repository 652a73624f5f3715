//! `segment.oracle`: each detection's mask is the visible pixels of the ground-truth
//! instance it boxes, read from a rendered scene's instance image. It exists so that an
//! evaluation can tell segmentation errors (the depth cluster taking the chairs in front of
//! a table for the table) apart from geometry errors; everything it feeds is ORACLE.

use std::collections::BTreeMap;

use sm_messages::Detection;

use crate::detect::{iou, oracle_instances, oracle_mask};
use crate::error::{input, Result};
use crate::objects::BoxMask;

/// Stage kind; it names every output of this segmenter so no oracle mask passes as a model's.
pub const KIND: &str = "segment.oracle";

/// The ground-truth mask chosen for one detection.
#[derive(Debug, Clone, PartialEq)]
pub struct OracleMask {
    /// Instance id the detection was matched to; `None` when no same-label instance box
    /// overlaps it by `min_iou`.
    pub instance: Option<u32>,
    /// IoU of the detection box with the matched instance's box (0 when unmatched).
    pub iou: f32,
    /// The instance's pixels inside the detection box (empty when unmatched).
    pub mask: BoxMask,
}

impl OracleMask {
    fn unmatched() -> OracleMask {
        OracleMask {
            instance: None,
            iou: 0.0,
            mask: BoxMask {
                x0: 0,
                y0: 0,
                width: 0,
                height: 0,
                bits: Vec::new(),
            },
        }
    }
}

/// One mask per detection, in detection order. `ids` is the frame's instance image
/// (row-major `width x height`, 0 = background) and `labels` the scene's instance labels.
/// A detection is matched to the same-label instance whose pixel-extent box has the highest
/// IoU with the detection box, if that IoU is at least `min_iou` (`detect.oracle` boxes
/// match their instance with IoU 1); its mask is that instance's pixels restricted to the
/// detection box, so an occluder's pixels in front of it are never part of it.
pub fn oracle_masks<T: Copy + Into<u32>>(
    ids: &[T],
    width: u32,
    height: u32,
    labels: &BTreeMap<u32, String>,
    detections: &[Detection],
    min_iou: f32,
) -> Result<Vec<OracleMask>> {
    if !(min_iou > 0.0 && min_iou <= 1.0) {
        return Err(input(format!("min_iou must lie in (0, 1], got {min_iou}")));
    }
    // Every labelled instance, however small: the box of a detection is the full extent of
    // its instance, whatever pixel minimum the detector applied.
    let instances = oracle_instances(ids, width, height, labels, 1)?;
    detections
        .iter()
        .map(|d| {
            let best = instances
                .iter()
                .filter(|(_, inst)| inst.label == d.label)
                .map(|(id, inst)| (*id, iou(inst.bbox, d.bbox)))
                .fold(None::<(u32, f32)>, |best, (id, v)| match best {
                    Some((_, b)) if b >= v => best,
                    _ => Some((id, v)),
                });
            match best {
                Some((id, v)) if v >= min_iou => Ok(OracleMask {
                    instance: Some(id),
                    iou: v,
                    mask: oracle_mask(ids, width, height, id, d.bbox)?,
                }),
                _ => Ok(OracleMask::unmatched()),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn min_iou_outside_the_unit_interval_is_rejected() {
        let labels = BTreeMap::new();
        for bad in [0.0, -0.5, 1.5, f32::NAN] {
            assert!(oracle_masks::<u8>(&[0; 4], 2, 2, &labels, &[], bad).is_err());
        }
        assert!(oracle_masks::<u8>(&[0; 4], 2, 2, &labels, &[], 1.0).is_ok());
        assert!(oracle_masks::<u8>(&[0; 3], 2, 2, &labels, &[], 0.5).is_err());
    }
}
