//! FAST-9 corners and BRIEF-256 descriptors (the ORB recipe without orientation: frames of
//! one video are upright), matched by mutual nearest Hamming neighbour.

use crate::gray::Gray;

/// Bresenham circle of radius 3 used by FAST, clockwise from 12 o'clock.
const CIRCLE: [(i32, i32); 16] = [
    (0, -3),
    (1, -3),
    (2, -2),
    (3, -1),
    (3, 0),
    (3, 1),
    (2, 2),
    (1, 3),
    (0, 3),
    (-1, 3),
    (-2, 2),
    (-3, 1),
    (-3, 0),
    (-3, -1),
    (-2, -2),
    (-1, -3),
];

/// Half-size of the BRIEF patch (31 × 31).
pub const PATCH_RADIUS: i32 = 15;

/// A corner with its FAST score.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Keypoint {
    pub x: usize,
    pub y: usize,
    pub score: u32,
}

/// 9 contiguous set bits somewhere on the 16-bit cyclic mask.
fn has_arc9(mask: u16) -> bool {
    let m = (mask as u32) | ((mask as u32) << 16);
    let mut run = m;
    for k in 1..9 {
        run &= m >> k;
    }
    run != 0
}

/// FAST-9 corners with intensity threshold `t`, 3 × 3 non-maximum suppression on the SAD
/// score, the `max` strongest, at least `border` pixels from the edge.
pub fn fast_corners(img: &Gray, t: u8, border: usize, max: usize) -> Vec<Keypoint> {
    let (w, h) = (img.width, img.height);
    let border = border.max(3);
    if w <= 2 * border || h <= 2 * border {
        return Vec::new();
    }
    let mut scores = vec![0u32; w * h];
    let t = t as i32;
    for y in border..h - border {
        for x in border..w - border {
            let p = img.at(x, y) as i32;
            let px = |i: usize| {
                let (dx, dy) = CIRCLE[i];
                img.at((x as i32 + dx) as usize, (y as i32 + dy) as usize) as i32
            };
            // Any 9-arc contains one of each antipodal pair: both inside the band → no corner.
            let similar = |v: i32| (v - p).abs() <= t;
            if (similar(px(0)) && similar(px(8))) || (similar(px(4)) && similar(px(12))) {
                continue;
            }
            let (mut bright, mut dark) = (0u16, 0u16);
            let (mut sb, mut sd) = (0u32, 0u32);
            for i in 0..16 {
                let v = px(i);
                if v > p + t {
                    bright |= 1 << i;
                    sb += (v - p - t) as u32;
                } else if v < p - t {
                    dark |= 1 << i;
                    sd += (p - t - v) as u32;
                }
            }
            let score = match (has_arc9(bright), has_arc9(dark)) {
                (true, true) => sb.max(sd),
                (true, false) => sb,
                (false, true) => sd,
                _ => 0,
            };
            scores[y * w + x] = score;
        }
    }
    let mut out = Vec::new();
    for y in border..h - border {
        for x in border..w - border {
            let s = scores[y * w + x];
            if s == 0 {
                continue;
            }
            let mut is_max = true;
            'n: for dy in -1i32..=1 {
                for dx in -1i32..=1 {
                    if dx == 0 && dy == 0 {
                        continue;
                    }
                    let q = scores[(y as i32 + dy) as usize * w + (x as i32 + dx) as usize];
                    // Ties go to the earlier pixel so plateaus give one corner.
                    if q > s || (q == s && (dy < 0 || (dy == 0 && dx < 0))) {
                        is_max = false;
                        break 'n;
                    }
                }
            }
            if is_max {
                out.push(Keypoint { x, y, score: s });
            }
        }
    }
    out.sort_by(|a, b| b.score.cmp(&a.score).then((a.y, a.x).cmp(&(b.y, b.x))));
    out.truncate(max);
    out
}

/// 256 BRIEF test pairs, Gaussian around the centre (σ = patch/5), from a fixed seed so every
/// process computes the same descriptors.
fn brief_pairs() -> &'static [[(i32, i32); 2]] {
    static PAIRS: std::sync::OnceLock<Vec<[(i32, i32); 2]>> = std::sync::OnceLock::new();
    PAIRS.get_or_init(make_brief_pairs)
}

fn make_brief_pairs() -> Vec<[(i32, i32); 2]> {
    let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let sigma = (2 * PATCH_RADIUS + 1) as f64 / 5.0;
    let mut gauss = || {
        // Box-Muller.
        let u1 = next().max(1e-12);
        let u2 = next();
        let g = (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos() * sigma;
        (g.round() as i32).clamp(-PATCH_RADIUS, PATCH_RADIUS)
    };
    (0..256)
        .map(|_| [(gauss(), gauss()), (gauss(), gauss())])
        .collect()
}

/// BRIEF-256 descriptor.
pub type Descriptor = [u64; 4];

/// Descriptors of keypoints on the 5 × 5-box-smoothed image. Keypoints at least
/// [`PATCH_RADIUS`] from the border (as [`fast_corners`] with that border gives) take the fast
/// path; others are sampled with clamped coordinates.
pub fn brief(smoothed: &Gray, keypoints: &[Keypoint]) -> Vec<Descriptor> {
    let (w, h) = (smoothed.width as isize, smoothed.height as isize);
    // Pixel offsets of every test pair, computed once per image width.
    let offsets: Vec<(isize, isize)> = brief_pairs()
        .iter()
        .map(|[a, b]| {
            (
                a.1 as isize * w + a.0 as isize,
                b.1 as isize * w + b.0 as isize,
            )
        })
        .collect();
    let r = PATCH_RADIUS as isize;
    keypoints
        .iter()
        .map(|k| {
            let mut d = [0u64; 4];
            let (x, y) = (k.x as isize, k.y as isize);
            if x < r || y < r || x + r >= w || y + r >= h {
                // Too close to the border for the patch: clamp each sample (slow path).
                let at = |dx: i32, dy: i32| {
                    let xx = (x + dx as isize).clamp(0, w - 1) as usize;
                    let yy = (y + dy as isize).clamp(0, h - 1) as usize;
                    smoothed.at(xx, yy)
                };
                for (i, [a, b]) in brief_pairs().iter().enumerate() {
                    if at(a.0, a.1) < at(b.0, b.1) {
                        d[i / 64] |= 1 << (i % 64);
                    }
                }
                return d;
            }
            let c = y * w + x;
            for (i, (oa, ob)) in offsets.iter().enumerate() {
                if smoothed.data[(c + oa) as usize] < smoothed.data[(c + ob) as usize] {
                    d[i / 64] |= 1 << (i % 64);
                }
            }
            d
        })
        .collect()
}

pub fn hamming(a: &Descriptor, b: &Descriptor) -> u32 {
    a.iter().zip(b).map(|(x, y)| (x ^ y).count_ones()).sum()
}

/// Mutual nearest neighbours with Hamming distance ≤ `max_distance`: `(index in a, index in b)`.
pub fn match_mutual(a: &[Descriptor], b: &[Descriptor], max_distance: u32) -> Vec<(usize, usize)> {
    let nearest = |from: &[Descriptor], to: &[Descriptor]| -> Vec<Option<(usize, u32)>> {
        from.iter()
            .map(|d| {
                to.iter()
                    .enumerate()
                    .map(|(j, e)| (j, hamming(d, e)))
                    .min_by_key(|&(j, dist)| (dist, j))
            })
            .collect()
    };
    let ab = nearest(a, b);
    let ba = nearest(b, a);
    ab.iter()
        .enumerate()
        .filter_map(|(i, m)| {
            let (j, dist) = (*m)?;
            (dist <= max_distance && ba[j].map(|(k, _)| k) == Some(i)).then_some((i, j))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square_image() -> Gray {
        // A bright square on dark ground: four corners.
        let (w, h) = (64, 64);
        let mut data = vec![20u8; w * h];
        for y in 20..44 {
            for x in 20..44 {
                data[y * w + x] = 220;
            }
        }
        Gray {
            width: w,
            height: h,
            data,
        }
    }

    #[test]
    fn arc_detection() {
        assert!(has_arc9(0b0000_0001_1111_1111));
        assert!(has_arc9(0b1111_1000_0000_1111)); // wraps around
        assert!(!has_arc9(0b0000_0000_1111_1111));
        assert!(!has_arc9(0b0101_0101_0101_0101));
    }

    #[test]
    fn fast_finds_square_corners() {
        let k = fast_corners(&square_image(), 40, 3, 100);
        assert_eq!(k.len(), 4, "{k:?}");
        for c in &k {
            assert!(
                (c.x == 20 || c.x == 43) && (c.y == 20 || c.y == 43),
                "{c:?}"
            );
        }
        let flat = Gray {
            width: 32,
            height: 32,
            data: vec![9; 1024],
        };
        assert!(fast_corners(&flat, 10, 3, 100).is_empty());
    }

    #[test]
    fn descriptors_match_themselves() {
        let img = square_image();
        let k = fast_corners(&img, 40, PATCH_RADIUS as usize, 100);
        let d = brief(&img.box_blur(2), &k);
        let m = match_mutual(&d, &d, 0);
        assert_eq!(m.len(), d.len());
        assert!(m.iter().all(|(i, j)| i == j));
    }
}
