//! How well a mask covers its ground-truth instance, for `perceive-bench masks`: the depth
//! cluster's errors (the floor under a chair, the wall behind a toilet, the chair in front of
//! a table) are what makes fused objects too large or duplicated, so they are measured
//! against rendered instance images, pixel by pixel.

use super::mask::BoxMask;

/// One mask against its instance, counted over the mask's box.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MaskScore {
    /// Mask pixels on the instance.
    pub hit: usize,
    /// Mask pixels on the room (instance id 0: floor, walls, ceiling).
    pub on_room: usize,
    /// Mask pixels on another instance.
    pub on_other: usize,
    /// Instance pixels in the box with valid depth (what a perfect mask would hold).
    pub truth: usize,
}

impl MaskScore {
    pub fn mask_pixels(&self) -> usize {
        self.hit + self.on_room + self.on_other
    }

    /// Intersection over union with the instance's valid pixels in the box.
    pub fn iou(&self) -> f64 {
        let union = self.mask_pixels() + self.truth - self.hit;
        if union == 0 {
            0.0
        } else {
            self.hit as f64 / union as f64
        }
    }
}

/// Scores `mask` against instance `id` of the frame's instance image `ids` (row-major,
/// `width` wide); `valid(x, y)` says whether the pixel has depth (pixels without depth give
/// no points, so they count on neither side).
pub fn score_mask(
    mask: &BoxMask,
    ids: &[u16],
    width: u32,
    id: u16,
    valid: impl Fn(u32, u32) -> bool,
) -> MaskScore {
    let mut s = MaskScore::default();
    for y in mask.y0..mask.y0 + mask.height {
        for x in mask.x0..mask.x0 + mask.width {
            if !valid(x, y) {
                continue;
            }
            let truth = ids[y as usize * width as usize + x as usize];
            let bit = mask.bits[((y - mask.y0) * mask.width + (x - mask.x0)) as usize];
            if truth == id {
                s.truth += 1;
            }
            if bit {
                match truth {
                    t if t == id => s.hit += 1,
                    0 => s.on_room += 1,
                    _ => s.on_other += 1,
                }
            }
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_split_by_what_the_mask_pixels_are() {
        // 4x1 frame: instance 5, room, instance 7, instance 5 (no depth at x = 3).
        let ids = [5u16, 0, 7, 5];
        let mask = BoxMask {
            x0: 0,
            y0: 0,
            width: 4,
            height: 1,
            bits: vec![true, true, true, true],
        };
        let s = score_mask(&mask, &ids, 4, 5, |x, _| x != 3);
        assert_eq!((s.hit, s.on_room, s.on_other, s.truth), (1, 1, 1, 1));
        assert!((s.iou() - 1.0 / 3.0).abs() < 1e-12);
    }
}
