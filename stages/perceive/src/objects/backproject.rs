//! Back-projection of masked depth pixels into the camera frame and assembly of the
//! `ObjectPoints` message for one frame.

use sm_messages::{CameraIntrinsics, Detection, ObjectPoints, ObjectPointsEntry};

use super::exclusive::resolve_shared_pixels;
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
    /// Each pixel's depth is the median over the mask's valid pixels within this many pixels
    /// (0 = raw depth). Sensor noise runs along the ray, and a face seen head-on is the
    /// densest part of an object's footprint: its noisy near tail becomes the box's near
    /// edge, which pulled fused boxes 5–6 cm toward the cameras (oracle masks, sensor depth).
    pub smooth_px: u32,
    /// A pixel two masks of the frame hold goes to one of them only
    /// ([`resolve_shared_pixels`]). On the 20 evaluation layouts (demo row) it lifted
    /// absolute distance from 77.5 to 89.1: boxes that took a nearer object's pixels
    /// reached toward it.
    pub exclusive: bool,
}

impl Default for ObjectParams {
    fn default() -> Self {
        ObjectParams {
            mask: MaskParams::default(),
            outlier_k: 3.0,
            stride: 2,
            min_points: 20,
            smooth_px: 2,
            exclusive: true,
        }
    }
}

/// `points_in_camera` of the masked pixels (pixel centres at integer coordinates, the
/// convention of `cx = (width - 1) / 2`), every `stride`-th pixel; with `smooth_px > 0` each
/// depth is [`masked_median_depth`] over that radius.
pub fn backproject(
    depth: &DepthMap,
    mask: &BoxMask,
    camera: &CameraIntrinsics,
    stride: u32,
    smooth_px: u32,
) -> Vec<[f32; 3]> {
    let stride = stride.max(1);
    let mut window = Vec::new();
    mask.pixels()
        .filter(|(x, y)| x % stride == 0 && y % stride == 0)
        .filter_map(|(x, y)| {
            let z = valid_depth(depth, x, y)?;
            let z = if smooth_px == 0 {
                z
            } else {
                masked_median_depth(depth, mask, x, y, smooth_px, &mut window).unwrap_or(z)
            };
            let zf = f64::from(z);
            Some([
                ((f64::from(x) - camera.cx) * zf / camera.fx) as f32,
                ((f64::from(y) - camera.cy) * zf / camera.fy) as f32,
                z,
            ])
        })
        .collect()
}

fn valid_depth(depth: &DepthMap, x: u32, y: u32) -> Option<f32> {
    depth.at(x, y).filter(|z| *z > 0.0 && z.is_finite())
}

/// Median depth of the mask's valid pixels in the `(2r+1)²` window around `(x, y)`. Only
/// mask pixels take part, so a silhouette never mixes in the background; the median (not
/// the mean) keeps a depth step inside the mask (a chair's seat in front of its back) sharp.
pub fn masked_median_depth(
    depth: &DepthMap,
    mask: &BoxMask,
    x: u32,
    y: u32,
    r: u32,
    window: &mut Vec<f32>,
) -> Option<f32> {
    window.clear();
    let (x1, y1) = (mask.x0 + mask.width, mask.y0 + mask.height);
    for wy in y.saturating_sub(r).max(mask.y0)..(y + r + 1).min(y1) {
        let row = ((wy - mask.y0) * mask.width) as usize;
        for wx in x.saturating_sub(r).max(mask.x0)..(x + r + 1).min(x1) {
            if !mask.bits[row + (wx - mask.x0) as usize] {
                continue;
            }
            if let Some(z) = valid_depth(depth, wx, wy) {
                window.push(z);
            }
        }
    }
    if window.is_empty() {
        return None;
    }
    let mid = window.len() / 2;
    let (_, m, _) = window.select_nth_unstable_by(mid, f32::total_cmp);
    Some(*m)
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
    // The frame's planes, found once for all its boxes, only when the depth cluster needs them.
    let planes = match (masks, &params.mask.structure) {
        (None, Some(s)) if !detections.is_empty() => Some((find_planes(depth, camera, s), s)),
        _ => None,
    };
    let mut all: Vec<BoxMask> = match masks {
        Some(given) => given.to_vec(),
        None => detections
            .iter()
            .map(|detection| {
                let background = planes
                    .as_ref()
                    .and_then(|(p, s)| background_in_box(p, detection.bbox, s));
                dominant_depth_mask_without(
                    depth,
                    detection.bbox,
                    &params.mask,
                    background.as_deref(),
                )
            })
            .collect(),
    };
    if params.exclusive {
        resolve_shared_pixels(&mut all, depth);
    }
    let mut objects = Vec::new();
    let mut points = Vec::new();
    for (i, (detection, mask)) in detections.iter().zip(&all).enumerate() {
        let raw = backproject(depth, mask, camera, params.stride, params.smooth_px);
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
        let p = backproject(&depth, &mask, &camera, 1, 0);
        assert_eq!(p[4], [0.0, 0.0, 2.0]);
        assert_eq!(p[0], [-1.0, -0.5, 2.0]);
        assert_eq!(p[8], [1.0, 0.5, 2.0]);
    }

    /// A 2 m wall where every third pixel of a row reads 0.3 m too far (a noise spike),
    /// masked on its left half, a 5 m background on the right half.
    fn noisy_wall_with_background() -> (DepthMap, BoxMask, CameraIntrinsics) {
        let (w, h) = (20u32, 10u32);
        let mut values = Vec::new();
        for y in 0..h {
            for x in 0..w {
                values.push(if x >= 10 {
                    5.0
                } else if (x + 2 * y) % 3 == 0 {
                    2.3
                } else {
                    2.0
                });
            }
        }
        let depth = DepthMap {
            width: w,
            height: h,
            values,
            kind: OutputKind::Metric,
        };
        let mask = BoxMask {
            x0: 0,
            y0: 0,
            width: w,
            height: h,
            bits: (0..w * h).map(|i| i % w < 10).collect(),
        };
        let camera = CameraIntrinsics {
            fx: 10.0,
            fy: 10.0,
            cx: 9.5,
            cy: 4.5,
            width: w,
            height: h,
        };
        (depth, mask, camera)
    }

    #[test]
    fn smoothing_removes_noise_and_never_reaches_past_the_mask() {
        let (depth, mask, camera) = noisy_wall_with_background();
        let raw = backproject(&depth, &mask, &camera, 1, 0);
        let smooth = backproject(&depth, &mask, &camera, 1, 2);
        assert_eq!(raw.len(), 100);
        assert_eq!(smooth.len(), 100);
        let spread = |p: &[[f32; 3]]| {
            let z: Vec<f32> = p.iter().map(|q| q[2]).collect();
            z.iter().copied().fold(f32::MIN, f32::max) - z.iter().copied().fold(f32::MAX, f32::min)
        };
        assert!((spread(&raw) - 0.3).abs() < 1e-6);
        // Every window (at least 3 mask pixels wide, even at the mask's edge beside the 5 m
        // background) holds one spike in three: the median is the wall's depth everywhere.
        assert!(smooth.iter().all(|p| p[2] == 2.0), "{smooth:?}");
        // Pixels keep their ray: x/z and y/z are the pixel's, whatever the depth.
        for (s, r) in smooth.iter().zip(&raw) {
            assert!((s[0] / s[2] - r[0] / r[2]).abs() < 1e-6);
            assert!((s[1] / s[2] - r[1] / r[2]).abs() < 1e-6);
        }
    }

    #[test]
    fn masked_median_of_a_window_outside_every_valid_pixel_is_none() {
        let (mut depth, mask, _) = noisy_wall_with_background();
        for v in depth.values.iter_mut() {
            if *v < 3.0 {
                *v = 0.0;
            }
        }
        let mut window = Vec::new();
        assert_eq!(
            masked_median_depth(&depth, &mask, 3, 3, 2, &mut window),
            None
        );
        assert_eq!(
            masked_median_depth(&depth, &mask, 9, 3, 1, &mut window),
            None,
            "the 5 m pixels beside the mask must not count"
        );
    }
}
