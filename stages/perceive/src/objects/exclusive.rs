//! One object per pixel. Each detection's mask is found in its own box, so where boxes
//! overlap two masks can take the same pixels: a table's box holds the chairs in front of
//! it, and its depth layer may be theirs. Fused across views, those shared pixels become a
//! sliver "table" at a chair's place. A pixel both masks hold goes to the one whose median
//! depth it is nearer: it lies on that object's surface layer, not the other's.

use super::mask::BoxMask;
use crate::depth::DepthMap;

/// Median valid depth of a mask's pixels; `None` when none has depth.
fn median_depth(mask: &BoxMask, depth: &DepthMap) -> Option<f32> {
    let mut z: Vec<f32> = mask
        .pixels()
        .filter_map(|(x, y)| depth.at(x, y))
        .filter(|z| *z > 0.0 && z.is_finite())
        .collect();
    if z.is_empty() {
        return None;
    }
    let mid = z.len() / 2;
    let (_, m, _) = z.select_nth_unstable_by(mid, f32::total_cmp);
    Some(*m)
}

fn bit(mask: &BoxMask, x: u32, y: u32) -> Option<usize> {
    (x >= mask.x0 && y >= mask.y0 && x < mask.x0 + mask.width && y < mask.y0 + mask.height)
        .then(|| ((y - mask.y0) * mask.width + (x - mask.x0)) as usize)
}

/// Leaves every pixel in at most one mask: of two masks that hold it, the one whose median
/// depth is nearer the pixel's depth keeps it (ties: the smaller mask, then the earlier).
/// Pixels without depth stay where they are (they give no points). Returns how many pixels
/// were taken out of a mask.
pub fn resolve_shared_pixels(masks: &mut [BoxMask], depth: &DepthMap) -> usize {
    let medians: Vec<Option<f32>> = masks.iter().map(|m| median_depth(m, depth)).collect();
    let sizes: Vec<usize> = masks.iter().map(BoxMask::count).collect();
    let mut moved = 0;
    for i in 0..masks.len() {
        for j in i + 1..masks.len() {
            let (Some(mi), Some(mj)) = (medians[i], medians[j]) else {
                continue;
            };
            let (a, b) = (&masks[i], &masks[j]);
            let (x0, y0) = (a.x0.max(b.x0), a.y0.max(b.y0));
            let (x1, y1) = (
                (a.x0 + a.width).min(b.x0 + b.width),
                (a.y0 + a.height).min(b.y0 + b.height),
            );
            let mut lose_i = Vec::new();
            let mut lose_j = Vec::new();
            for y in y0..y1 {
                for x in x0..x1 {
                    let (Some(ki), Some(kj)) = (bit(a, x, y), bit(b, x, y)) else {
                        continue;
                    };
                    if !(a.bits[ki] && b.bits[kj]) {
                        continue;
                    }
                    let Some(z) = depth.at(x, y).filter(|z| *z > 0.0 && z.is_finite()) else {
                        continue;
                    };
                    let (di, dj) = ((z - mi).abs(), (z - mj).abs());
                    let i_keeps = di < dj || (di == dj && sizes[i] <= sizes[j]);
                    if i_keeps {
                        lose_j.push(kj);
                    } else {
                        lose_i.push(ki);
                    }
                }
            }
            moved += lose_i.len() + lose_j.len();
            for k in lose_i {
                masks[i].bits[k] = false;
            }
            for k in lose_j {
                masks[j].bits[k] = false;
            }
        }
    }
    moved
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::depth::OutputKind;

    /// A 20x10 frame: a chair (x 2..8, depth 1.5 m) in front of a table (depth 2.5 m)
    /// whose box covers the whole frame and whose mask took everything; the chair's box is
    /// x 0..10 and its mask the chair plus two table columns beside it.
    fn chair_in_front_of_table() -> (DepthMap, Vec<BoxMask>) {
        let (w, h) = (20u32, 10u32);
        let values = (0..w * h)
            .map(|i| if (2..8).contains(&(i % w)) { 1.5 } else { 2.5 })
            .collect();
        let depth = DepthMap {
            width: w,
            height: h,
            values,
            kind: OutputKind::Metric,
        };
        let table = BoxMask {
            x0: 0,
            y0: 0,
            width: w,
            height: h,
            bits: vec![true; (w * h) as usize],
        };
        let chair = BoxMask {
            x0: 0,
            y0: 0,
            width: 10,
            height: h,
            bits: (0..10 * h).map(|i| (2..10).contains(&(i % 10))).collect(),
        };
        (depth, vec![table, chair])
    }

    #[test]
    fn shared_pixels_go_to_the_object_whose_depth_they_have() {
        let (depth, mut masks) = chair_in_front_of_table();
        let moved = resolve_shared_pixels(&mut masks, &depth);
        // The chair's 60 pixels leave the table; the 20 table pixels the chair's mask
        // took go back to the table.
        assert_eq!(moved, 80);
        assert_eq!(masks[0].count(), 140);
        assert_eq!(masks[1].count(), 60);
        assert!(masks[1].pixels().all(|(x, y)| depth.at(x, y) == Some(1.5)));
        assert!(masks[0].pixels().all(|(x, y)| depth.at(x, y) == Some(2.5)));
    }

    #[test]
    fn disjoint_masks_are_left_alone() {
        let (depth, mut masks) = chair_in_front_of_table();
        for (k, b) in masks[0].bits.iter_mut().enumerate() {
            *b = (k as u32 % 20) >= 10;
        }
        let before = masks.clone();
        assert_eq!(resolve_shared_pixels(&mut masks, &depth), 0);
        assert_eq!(masks, before);
    }
}
