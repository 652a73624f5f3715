//! The depth-cluster mask: inside a detection box the object is the depth layer that is
//! both large and central; the background (a wall or floor behind, other objects at the box
//! edges) forms other layers, found in the histogram of depths inside the box.

use super::structure::StructureParams;
use crate::depth::DepthMap;

/// A binary mask over a box of a frame.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxMask {
    /// Top-left corner of the box in frame pixels.
    pub x0: u32,
    pub y0: u32,
    pub width: u32,
    pub height: u32,
    /// Row-major `width * height`.
    pub bits: Vec<bool>,
}

impl BoxMask {
    pub fn count(&self) -> usize {
        self.bits.iter().filter(|b| **b).count()
    }

    /// Frame pixels inside the mask.
    pub fn pixels(&self) -> impl Iterator<Item = (u32, u32)> + '_ {
        self.bits
            .iter()
            .enumerate()
            .filter(|(_, b)| **b)
            .map(move |(i, _)| {
                (
                    self.x0 + (i as u32 % self.width),
                    self.y0 + (i as u32 / self.width),
                )
            })
    }
}

/// Tuning of the depth-cluster mask.
#[derive(Debug, Clone, PartialEq)]
pub struct MaskParams {
    /// A gap between consecutive sorted depths larger than
    /// `max(min_gap_m, relative_gap * depth)` separates two layers.
    pub min_gap_m: f32,
    pub relative_gap: f32,
    /// Pixel weight at the box border relative to the centre (centre = 1).
    pub border_weight: f32,
    /// The layer ends where the depth histogram falls below this fraction of its peak.
    pub floor_fraction: f32,
    /// The layer is the nearest peak of the histogram that holds at least this share of the
    /// highest one (1 = the highest). What a box frames stands in front of what it
    /// overlaps: a chair pushed in under a desk fills less of its box than the desk behind
    /// it, and the highest peak is then the desk.
    pub near_layer_share: f32,
    /// Background planes (floor, walls) removed before the layer is chosen; `None` = off.
    pub structure: Option<StructureParams>,
}

impl Default for MaskParams {
    fn default() -> Self {
        MaskParams {
            min_gap_m: 0.08,
            relative_gap: 0.04,
            border_weight: 0.15,
            floor_fraction: 0.1,
            near_layer_share: 1.0,
            structure: Some(StructureParams::default()),
        }
    }
}

/// Mask of the dominant depth layer inside `bbox` (frame pixels). `depth` must be metric
/// (0 = invalid). Empty when the box holds no valid depth.
pub fn dominant_depth_mask(depth: &DepthMap, bbox: [f32; 4], params: &MaskParams) -> BoxMask {
    dominant_depth_mask_without(depth, bbox, params, None)
}

/// As [`dominant_depth_mask`], with the pixels flagged in `background` (row-major over the
/// clipped box, from [`super::structure::background_in_box`]) left out of the histogram and
/// the mask, unless that would leave less than `structure.min_kept` of the box's valid
/// pixels.
pub fn dominant_depth_mask_without(
    depth: &DepthMap,
    bbox: [f32; 4],
    params: &MaskParams,
    background: Option<&[bool]>,
) -> BoxMask {
    let x0 = bbox[0].floor().clamp(0.0, depth.width as f32) as u32;
    let y0 = bbox[1].floor().clamp(0.0, depth.height as f32) as u32;
    let x1 = bbox[2].ceil().clamp(0.0, depth.width as f32) as u32;
    let y1 = bbox[3].ceil().clamp(0.0, depth.height as f32) as u32;
    let (w, h) = (x1.saturating_sub(x0), y1.saturating_sub(y0));
    let mut mask = BoxMask {
        x0,
        y0,
        width: w,
        height: h,
        bits: vec![false; w as usize * h as usize],
    };
    if w == 0 || h == 0 {
        return mask;
    }
    let valid_at = |x: u32, y: u32| {
        let z = depth.values[(y0 + y) as usize * depth.width as usize + (x0 + x) as usize];
        z > 0.0 && z.is_finite()
    };
    let background = background
        .filter(|b| b.len() == mask.bits.len())
        .filter(|b| {
            let (mut valid, mut kept) = (0usize, 0usize);
            for y in 0..h {
                for x in 0..w {
                    if valid_at(x, y) {
                        valid += 1;
                        kept += usize::from(!b[(y * w + x) as usize]);
                    }
                }
            }
            let min_kept = params.structure.as_ref().map_or(0.0, |s| s.min_kept);
            kept as f32 >= min_kept * valid as f32 && kept > 0
        });
    let is_background = |x: u32, y: u32| background.is_some_and(|b| b[(y * w + x) as usize]);
    // (depth, centrality weight) of every valid pixel.
    let (cx, cy) = (w as f32 / 2.0, h as f32 / 2.0);
    let mut samples: Vec<(f32, f32)> = Vec::new();
    for y in 0..h {
        for x in 0..w {
            let z = depth.values[(y0 + y) as usize * depth.width as usize + (x0 + x) as usize];
            if z > 0.0 && z.is_finite() && !is_background(x, y) {
                let dx = (x as f32 + 0.5 - cx) / cx;
                let dy = (y as f32 + 0.5 - cy) / cy;
                let r = (dx * dx + dy * dy).sqrt().min(1.0);
                samples.push((z, 1.0 - (1.0 - params.border_weight) * r));
            }
        }
    }
    if samples.is_empty() {
        return mask;
    }
    let (near, far) = dominant_layer(&samples, params);
    for y in 0..h {
        for x in 0..w {
            let z = depth.values[(y0 + y) as usize * depth.width as usize + (x0 + x) as usize];
            mask.bits[(y * w + x) as usize] =
                z >= near && z <= far && z > 0.0 && !is_background(x, y);
        }
    }
    mask
}

/// Depth range of the dominant layer: the peak of the centrality-weighted histogram of
/// log depth (1% bins, lightly smoothed), grown to both sides while the density stays above
/// `floor_fraction` of the peak and no empty stretch wider than the gap threshold
/// interrupts it. A surface facing the camera makes a peak; floor and walls running away
/// from it make a long low tail, which is cut.
fn dominant_layer(samples: &[(f32, f32)], params: &MaskParams) -> (f32, f32) {
    const BIN: f32 = 0.01;
    let log_step = (1.0 + BIN).ln();
    let bin_of = |z: f32| (z.ln() / log_step).floor() as i64;
    let (lo, hi) = samples.iter().fold((i64::MAX, i64::MIN), |(lo, hi), s| {
        (lo.min(bin_of(s.0)), hi.max(bin_of(s.0)))
    });
    let n = (hi - lo + 1) as usize;
    let mut hist = vec![0.0f32; n];
    for &(z, weight) in samples {
        hist[(bin_of(z) - lo) as usize] += weight;
    }
    let kernel = [1.0f32, 2.0, 3.0, 2.0, 1.0];
    let smooth: Vec<f32> = (0..n)
        .map(|i| {
            kernel
                .iter()
                .enumerate()
                .filter_map(|(k, w)| {
                    (i + k)
                        .checked_sub(2)
                        .filter(|&j| j < n)
                        .map(|j| hist[j] * w)
                })
                .sum::<f32>()
                / 9.0
        })
        .collect();
    let highest = smooth
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map_or(0, |(i, _)| i);
    let peak = nearest_peak(&smooth, highest, params.near_layer_share);
    let floor = smooth[peak] * params.floor_fraction;
    let depth_of = |bin: usize| ((bin as i64 + lo) as f32 * log_step).exp();
    // Empty bins allowed in a row: the gap threshold in bins at the peak's depth.
    let z_peak = depth_of(peak);
    let max_empty =
        ((params.min_gap_m.max(params.relative_gap * z_peak) / z_peak) / BIN).ceil() as usize;
    let grow = |direction: i64| -> usize {
        let (mut at, mut last_filled, mut empty) = (peak as i64, peak, 0usize);
        loop {
            at += direction;
            if at < 0 || at >= n as i64 {
                return last_filled;
            }
            let i = at as usize;
            if smooth[i] < floor {
                return last_filled;
            }
            if hist[i] > 0.0 {
                last_filled = i;
                empty = 0;
            } else {
                empty += 1;
                if empty > max_empty {
                    return last_filled;
                }
            }
        }
    };
    let (first, last) = (grow(-1), grow(1));
    (depth_of(first), depth_of(last + 1))
}

/// The nearest local maximum of `smooth` at least `share` of the highest one (at
/// `highest`); `highest` itself when none nearer qualifies or `share >= 1`.
fn nearest_peak(smooth: &[f32], highest: usize, share: f32) -> usize {
    if share >= 1.0 {
        return highest;
    }
    let bar = smooth[highest] * share;
    (0..highest)
        .find(|&i| {
            let left = i.checked_sub(1).map_or(0.0, |j| smooth[j]);
            smooth[i] >= bar && smooth[i] >= left && smooth[i] >= smooth[i + 1]
        })
        .unwrap_or(highest)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::depth::OutputKind;

    #[test]
    fn object_in_front_of_a_wall_is_the_dominant_layer() {
        // 20x20 frame: wall at 3 m, object at 1.0-1.1 m in the centre 10x10, a hole.
        let mut values = vec![3.0f32; 400];
        for y in 5..15 {
            for x in 5..15 {
                values[y * 20 + x] = 1.0 + (x as f32) * 0.01;
            }
        }
        values[7 * 20 + 7] = 0.0;
        let depth = DepthMap {
            width: 20,
            height: 20,
            values,
            kind: OutputKind::Metric,
        };
        // The box is loose: 14x14 around a 10x10 object (more wall pixels than object ones
        // would be 96 vs 100; the wall is at the border, so centrality decides).
        let mask = dominant_depth_mask(&depth, [3.0, 3.0, 17.0, 17.0], &MaskParams::default());
        assert_eq!(mask.count(), 99);
        assert!(mask
            .pixels()
            .all(|(x, y)| (5..15).contains(&x) && (5..15).contains(&y)));
    }

    /// A chair (1.5 m, the lower third of its box) in front of a desk (1.9 m, the rest):
    /// the highest peak is the desk's; with `near_layer_share` 0.5 the mask is the chair.
    #[test]
    fn the_nearest_strong_layer_is_the_object_in_front() {
        let (w, h) = (30usize, 30usize);
        let values: Vec<f32> = (0..w * h)
            .map(|i| if i / w >= 18 { 1.5 } else { 1.9 })
            .collect();
        let depth = DepthMap {
            width: w as u32,
            height: h as u32,
            values,
            kind: OutputKind::Metric,
        };
        let bbox = [0.0, 0.0, w as f32, h as f32];
        let plain = MaskParams {
            structure: None,
            ..MaskParams::default()
        };
        let desk = dominant_depth_mask(&depth, bbox, &plain);
        assert_eq!(desk.count(), 18 * w);
        assert!(desk.pixels().all(|(_, y)| y < 18));
        let near = MaskParams {
            near_layer_share: 0.5,
            ..plain
        };
        let chair = dominant_depth_mask(&depth, bbox, &near);
        assert_eq!(chair.count(), 12 * w);
        assert!(chair.pixels().all(|(_, y)| y >= 18));
    }

    #[test]
    fn a_nearer_peak_below_the_share_is_passed_over() {
        let smooth = [0.0, 3.0, 1.0, 0.0, 10.0, 2.0];
        assert_eq!(nearest_peak(&smooth, 4, 1.0), 4);
        assert_eq!(nearest_peak(&smooth, 4, 0.5), 4);
        assert_eq!(nearest_peak(&smooth, 4, 0.3), 1);
    }
}
