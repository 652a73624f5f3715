//! Back-projection of masked depth pixels into the camera frame and assembly of the
//! `ObjectPoints` message for one frame.

use sm_messages::{CameraIntrinsics, Detection, ObjectPoints, ObjectPointsEntry};

use super::mask::{dominant_depth_mask_without, BoxMask, MaskParams};
use super::outliers::remove_outliers;
use super::structure::{background_in_box, find_planes};
use crate::depth::{DepthMap, OutputKind};
use crate::error::{input, Result};

/// Tuning of per-object point extraction.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectParams {
    pub mask: MaskParams,
    /// Outlier cut in MADs (see [`remove_outliers`]).
    pub outlier_k: f32,
    /// Sample every n-th pixel of a mask each way (1 = all); keeps messages small.
    pub stride: u32,
    /// Objects with fewer points are dropped.
    pub min_points: usize,
}

impl Default for ObjectParams {
    fn default() -> Self {
        ObjectParams {
            mask: MaskParams::default(),
            outlier_k: 3.0,
            stride: 2,
            min_points: 20,
        }
    }
}

/// `points_in_camera` of the masked pixels (pixel centres at integer coordinates, the
/// convention of `cx = (width - 1) / 2`), every `stride`-th pixel.
pub fn backproject(
    depth: &DepthMap,
    mask: &BoxMask,
    camera: &CameraIntrinsics,
    stride: u32,
) -> Vec<[f32; 3]> {
    let stride = stride.max(1);
    mask.pixels()
        .filter(|(x, y)| x % stride == 0 && y % stride == 0)
        .filter_map(|(x, y)| {
            let z = depth.at(x, y)?;
            (z > 0.0 && z.is_finite()).then(|| {
                let zf = f64::from(z);
                [
                    ((f64::from(x) - camera.cx) * zf / camera.fx) as f32,
                    ((f64::from(y) - camera.cy) * zf / camera.fy) as f32,
                    z,
                ]
            })
        })
        .collect()
}

/// Points of every detection of one frame: the depth-cluster mask (or the given mask for
/// that detection, e.g. from SAM or an oracle), back-projection, outlier removal. Returns the
/// message header and its binary part (xyz `f32` triples).
pub fn points_in_camera_for_frame(
    index: u64,
    detections: &[Detection],
    masks: Option<&[BoxMask]>,
    depth: &DepthMap,
    camera: &CameraIntrinsics,
    params: &ObjectParams,
) -> Result<(ObjectPoints, Vec<[f32; 3]>)> {
    if depth.kind != OutputKind::Metric {
        return Err(input(
            "object points need metric depth: align relative depth first",
        ));
    }
    if camera.fx <= 0.0 || camera.fy <= 0.0 {
        return Err(input(format!(
            "invalid intrinsics fx={} fy={}",
            camera.fx, camera.fy
        )));
    }
    if let Some(masks) = masks {
        if masks.len() != detections.len() {
            return Err(input(format!(
                "{} masks for {} detections",
                masks.len(),
                detections.len()
            )));
        }
    }
    let mut objects = Vec::new();
    let mut points = Vec::new();
    // The frame's planes, found once for all its boxes, only when the depth cluster needs them.
    let planes = match (masks, &params.mask.structure) {
        (None, Some(s)) if !detections.is_empty() => Some((find_planes(depth, camera, s), s)),
        _ => None,
    };
    for (i, detection) in detections.iter().enumerate() {
        let computed;
        let mask = match masks {
            Some(masks) => &masks[i],
            None => {
                let background = planes
                    .as_ref()
                    .and_then(|(p, s)| background_in_box(p, detection.bbox, s));
                computed = dominant_depth_mask_without(
                    depth,
                    detection.bbox,
                    &params.mask,
                    background.as_deref(),
                );
                &computed
            }
        };
        let raw = backproject(depth, mask, camera, params.stride);
        let kept = remove_outliers(&raw, params.outlier_k);
        if kept.len() < params.min_points {
            continue;
        }
        objects.push(ObjectPointsEntry {
            detection: i as u32,
            label: detection.label.clone(),
            score: detection.score,
            bbox: detection.bbox,
            offset: points.len() as u64,
            count: kept.len() as u64,
        });
        points.extend(kept);
    }
    Ok((
        ObjectPoints {
            source: String::new(),
            index,
            objects,
        },
        points,
    ))
}

/// The `ObjectPoints` binary part: little-endian `f32` xyz triples.
pub fn points_to_bytes(points: &[[f32; 3]]) -> Vec<u8> {
    points
        .iter()
        .flat_map(|p| p.iter().flat_map(|v| v.to_le_bytes()))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centre_pixel_projects_onto_the_optical_axis() {
        let depth = DepthMap {
            width: 3,
            height: 3,
            values: vec![2.0; 9],
            kind: OutputKind::Metric,
        };
        let mask = BoxMask {
            x0: 0,
            y0: 0,
            width: 3,
            height: 3,
            bits: vec![true; 9],
        };
        let camera = CameraIntrinsics {
            fx: 2.0,
            fy: 4.0,
            cx: 1.0,
            cy: 1.0,
            width: 3,
            height: 3,
        };
        let p = backproject(&depth, &mask, &camera, 1);
        assert_eq!(p[4], [0.0, 0.0, 2.0]);
        assert_eq!(p[0], [-1.0, -0.5, 2.0]);
        assert_eq!(p[8], [1.0, 0.5, 2.0]);
    }
}
