//! Box geometry in memory coordinates (metres, z up).
//!
//! Memory boxes are prisms: an oriented rectangle in the floor plane times a height
//! interval. The closest-point distance between two such boxes is therefore exact without an
//! iterative solver: the Minkowski difference of two prisms is the product of the 2D
//! rectangle difference and the 1D interval difference, so the squared distance is the sum
//! of the squared floor-plane distance and the squared vertical gap.

use crate::{Memory, OrientedBox, RoomExtent};

/// A 2D point or vector in the floor plane (x, y).
pub type P2 = [f64; 2];

impl OrientedBox {
    /// Unit local x and y axes in the floor plane.
    pub fn axes_xy(&self) -> (P2, P2) {
        let (s, c) = self.yaw.sin_cos();
        ([c, s], [-s, c])
    }

    /// Floor-plane centre.
    pub fn centre_xy(&self) -> P2 {
        [self.centre[0], self.centre[1]]
    }

    /// Footprint corners in counter-clockwise order (seen from above), starting at local
    /// (-x, -y). Counter-clockwise holds for non-negative sizes.
    pub fn footprint(&self) -> [P2; 4] {
        let (ax, ay) = self.axes_xy();
        let hx = self.size[0] / 2.0;
        let hy = self.size[1] / 2.0;
        let c = self.centre_xy();
        let at = |sx: f64, sy: f64| {
            [
                c[0] + sx * hx * ax[0] + sy * hy * ay[0],
                c[1] + sx * hx * ax[1] + sy * hy * ay[1],
            ]
        };
        [at(-1.0, -1.0), at(1.0, -1.0), at(1.0, 1.0), at(-1.0, 1.0)]
    }

    /// Vertical extent `(bottom, top)`.
    pub fn z_range(&self) -> (f64, f64) {
        let h = self.size[2] / 2.0;
        (self.centre[2] - h, self.centre[2] + h)
    }

    /// The eight corners: the footprint at the bottom, then at the top.
    pub fn corners(&self) -> [[f64; 3]; 8] {
        let f = self.footprint();
        let (lo, hi) = self.z_range();
        let mut out = [[0.0; 3]; 8];
        for (i, p) in f.iter().enumerate() {
            out[i] = [p[0], p[1], lo];
            out[i + 4] = [p[0], p[1], hi];
        }
        out
    }

    /// VSI-Bench's object size: the longest of length, width and height, in centimetres.
    pub fn longest_dimension_cm(&self) -> f64 {
        self.size.iter().copied().fold(0.0, f64::max) * 100.0
    }

    /// Volume in cubic metres.
    pub fn volume(&self) -> f64 {
        self.size[0] * self.size[1] * self.size[2]
    }

    /// Footprint area in square metres.
    pub fn footprint_area(&self) -> f64 {
        self.size[0] * self.size[1]
    }

    /// Whether a floor-plane point lies inside (or on) the footprint.
    pub fn contains_xy(&self, p: P2) -> bool {
        let (ax, ay) = self.axes_xy();
        let d = sub(p, self.centre_xy());
        let eps = 1e-12;
        dot(d, ax).abs() <= self.size[0] / 2.0 + eps && dot(d, ay).abs() <= self.size[1] / 2.0 + eps
    }

    /// Axis-aligned bounds `(min, max)` of the corners.
    pub fn aabb(&self) -> ([f64; 3], [f64; 3]) {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for c in self.corners() {
            for k in 0..3 {
                lo[k] = lo[k].min(c[k]);
                hi[k] = hi[k].max(c[k]);
            }
        }
        (lo, hi)
    }
}

/// Closest-point distance between two boxes in metres (0 when they touch or overlap):
/// VSI-Bench's "measuring from the closest point of each object".
pub fn box_distance(a: &OrientedBox, b: &OrientedBox) -> f64 {
    let dxy = footprint_distance(a, b);
    let dz = interval_gap(a.z_range(), b.z_range());
    (dxy * dxy + dz * dz).sqrt()
}

/// Distance between two footprints in the floor plane (0 when they overlap).
pub fn footprint_distance(a: &OrientedBox, b: &OrientedBox) -> f64 {
    let pa = a.footprint();
    let pb = b.footprint();
    if convex_overlap(&pa, &pb) {
        return 0.0;
    }
    // Disjoint convex polygons: the closest pair lies on two edges.
    let mut best = f64::INFINITY;
    for i in 0..4 {
        let (a0, a1) = (pa[i], pa[(i + 1) % 4]);
        for j in 0..4 {
            let (b0, b1) = (pb[j], pb[(j + 1) % 4]);
            best = best.min(segment_distance(a0, a1, b0, b1));
        }
    }
    best
}

/// Area in square metres of the intersection of two footprints. Fusion uses it to find two
/// same-label objects standing on one patch of floor, which no two real objects do.
pub fn footprint_overlap_area(a: &OrientedBox, b: &OrientedBox) -> f64 {
    let pb = b.footprint();
    let mut poly: Vec<P2> = a.footprint().to_vec();
    // Sutherland-Hodgman: clip `a` by each edge of `b`; both are counter-clockwise, so the
    // inside of an edge is on its left.
    for i in 0..4 {
        let (e0, e1) = (pb[i], pb[(i + 1) % 4]);
        let edge = sub(e1, e0);
        let side = |p: P2| cross(edge, sub(p, e0));
        let mut out = Vec::with_capacity(poly.len() + 1);
        for (k, &cur) in poly.iter().enumerate() {
            let prev = poly[(k + poly.len() - 1) % poly.len()];
            let (sc, sp) = (side(cur), side(prev));
            if (sc >= 0.0) != (sp >= 0.0) {
                let t = sp / (sp - sc);
                out.push([
                    prev[0] + t * (cur[0] - prev[0]),
                    prev[1] + t * (cur[1] - prev[1]),
                ]);
            }
            if sc >= 0.0 {
                out.push(cur);
            }
        }
        poly = out;
        if poly.len() < 3 {
            return 0.0;
        }
    }
    let mut twice = 0.0;
    for (k, p) in poly.iter().enumerate() {
        twice += cross(*p, poly[(k + 1) % poly.len()]);
    }
    (0.5 * twice).max(0.0)
}

/// Overlap of two closed intervals (0 when they are apart).
pub fn interval_overlap(a: (f64, f64), b: (f64, f64)) -> f64 {
    (a.1.min(b.1) - a.0.max(b.0)).max(0.0)
}

/// Gap between two closed intervals (0 when they overlap).
pub fn interval_gap(a: (f64, f64), b: (f64, f64)) -> f64 {
    (b.0 - a.1).max(a.0 - b.1).max(0.0)
}

/// Separating-axis test for two convex quadrilaterals (touching counts as overlap).
fn convex_overlap(a: &[P2; 4], b: &[P2; 4]) -> bool {
    for poly in [a, b] {
        for i in 0..4 {
            let e = sub(poly[(i + 1) % 4], poly[i]);
            let n = [-e[1], e[0]];
            if n[0] == 0.0 && n[1] == 0.0 {
                continue;
            }
            let (amin, amax) = project(a, n);
            let (bmin, bmax) = project(b, n);
            if amax < bmin || bmax < amin {
                return false;
            }
        }
    }
    true
}

fn project(poly: &[P2; 4], n: P2) -> (f64, f64) {
    poly.iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            let d = dot(*p, n);
            (lo.min(d), hi.max(d))
        })
}

/// Distance between segments `a0a1` and `b0b1` in the plane.
pub fn segment_distance(a0: P2, a1: P2, b0: P2, b1: P2) -> f64 {
    if segments_intersect(a0, a1, b0, b1) {
        return 0.0;
    }
    point_segment_distance(a0, b0, b1)
        .min(point_segment_distance(a1, b0, b1))
        .min(point_segment_distance(b0, a0, a1))
        .min(point_segment_distance(b1, a0, a1))
}

/// Distance from `p` to segment `s0s1`.
pub fn point_segment_distance(p: P2, s0: P2, s1: P2) -> f64 {
    let d = sub(s1, s0);
    let len2 = dot(d, d);
    let t = if len2 > 0.0 {
        (dot(sub(p, s0), d) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    norm(sub(p, [s0[0] + t * d[0], s0[1] + t * d[1]]))
}

fn segments_intersect(a0: P2, a1: P2, b0: P2, b1: P2) -> bool {
    let d1 = cross(sub(a1, a0), sub(b0, a0));
    let d2 = cross(sub(a1, a0), sub(b1, a0));
    let d3 = cross(sub(b1, b0), sub(a0, b0));
    let d4 = cross(sub(b1, b0), sub(a1, b0));
    ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
}

/// Floor area of the room in square metres: the stored area when known, otherwise the
/// floor-plane area of the room extent, otherwise that of the objects' bounds.
pub fn floor_area_m2(memory: &Memory) -> Option<f64> {
    if let Some(room) = &memory.room {
        if let Some(a) = room.floor_area_m2 {
            return Some(a);
        }
        let a = (room.max[0] - room.min[0]) * (room.max[1] - room.min[1]);
        if a > 0.0 {
            return Some(a);
        }
    }
    let ext = objects_extent(memory)?;
    let a = (ext.max[0] - ext.min[0]) * (ext.max[1] - ext.min[1]);
    (a > 0.0).then_some(a)
}

/// Axis-aligned bounds of all object boxes (no area), `None` without objects.
pub fn objects_extent(memory: &Memory) -> Option<RoomExtent> {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for o in &memory.objects {
        let (a, b) = o.bbox.aabb();
        for k in 0..3 {
            lo[k] = lo[k].min(a[k]);
            hi[k] = hi[k].max(b[k]);
        }
    }
    (!memory.objects.is_empty()).then_some(RoomExtent {
        min: lo,
        max: hi,
        floor_area_m2: None,
    })
}

pub(crate) fn sub(a: P2, b: P2) -> P2 {
    [a[0] - b[0], a[1] - b[1]]
}

pub(crate) fn dot(a: P2, b: P2) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

pub(crate) fn cross(a: P2, b: P2) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

pub(crate) fn norm(a: P2) -> f64 {
    dot(a, a).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_4;

    fn bx(c: [f64; 3], s: [f64; 3], yaw: f64) -> OrientedBox {
        OrientedBox {
            centre: c,
            size: s,
            yaw,
        }
    }

    #[test]
    fn axis_aligned_distances() {
        let a = bx([0.0, 0.0, 0.5], [1.0, 1.0, 1.0], 0.0);
        // 2 m apart along x, faces 1 m apart.
        let b = bx([2.0, 0.0, 0.5], [1.0, 1.0, 1.0], 0.0);
        assert!((box_distance(&a, &b) - 1.0).abs() < 1e-12);
        // Diagonal offset: corner-to-corner gap (1, 1) in the plane.
        let c = bx([2.0, 2.0, 0.5], [1.0, 1.0, 1.0], 0.0);
        assert!((box_distance(&a, &c) - 2f64.sqrt()).abs() < 1e-12);
        // Stacked with a vertical gap of 0.5 and a horizontal overlap.
        let d = bx([0.3, 0.0, 2.0], [1.0, 1.0, 1.0], 0.0);
        assert!((box_distance(&a, &d) - 0.5).abs() < 1e-12);
        // Horizontal gap 1 and vertical gap 0.5: hypotenuse.
        let e = bx([2.0, 0.0, 2.0], [1.0, 1.0, 1.0], 0.0);
        assert!((box_distance(&a, &e) - (1.0f64 + 0.25).sqrt()).abs() < 1e-12);
        // Overlap.
        let f = bx([0.9, 0.2, 0.4], [1.0, 1.0, 1.0], 0.3);
        assert_eq!(box_distance(&a, &f), 0.0);
    }

    #[test]
    fn rotated_corner_to_face() {
        // A unit square at the origin; a unit square rotated 45 degrees whose left corner
        // points at the first square's right face. Its corner is at x = 2 - sqrt(2)/2.
        let a = bx([0.0, 0.0, 0.0], [1.0, 1.0, 1.0], 0.0);
        let b = bx([2.0, 0.0, 0.0], [1.0, 1.0, 1.0], FRAC_PI_4);
        let expected = 2.0 - 2f64.sqrt() / 2.0 - 0.5;
        assert!((box_distance(&a, &b) - expected).abs() < 1e-12);
        assert!((box_distance(&b, &a) - expected).abs() < 1e-12);
    }

    #[test]
    fn distance_matches_dense_sampling() {
        // Brute force: minimum over a dense grid of points on both footprints.
        let a = bx([0.2, -0.4, 0.0], [1.3, 0.6, 0.8], 0.4);
        let b = bx([2.1, 1.0, 0.1], [0.5, 1.7, 0.5], -1.1);
        let sample = |o: &OrientedBox| {
            let (ax, ay) = o.axes_xy();
            let mut pts = Vec::new();
            let n = 60;
            for i in 0..=n {
                for j in 0..=n {
                    let u = (i as f64 / n as f64 - 0.5) * o.size[0];
                    let v = (j as f64 / n as f64 - 0.5) * o.size[1];
                    pts.push([
                        o.centre[0] + u * ax[0] + v * ay[0],
                        o.centre[1] + u * ax[1] + v * ay[1],
                    ]);
                }
            }
            pts
        };
        let (sa, sb) = (sample(&a), sample(&b));
        let mut best = f64::INFINITY;
        for p in &sa {
            for q in &sb {
                best = best.min(norm(sub(*p, *q)));
            }
        }
        let exact = footprint_distance(&a, &b);
        assert!(exact <= best + 1e-12);
        assert!(best - exact < 0.03, "exact {exact} sampled {best}");
    }

    #[test]
    fn footprint_overlap_of_shifted_rotated_and_apart_boxes() {
        let a = bx([0.0, 0.0, 0.5], [2.0, 1.0, 1.0], 0.0);
        assert!((footprint_overlap_area(&a, &a) - 2.0).abs() < 1e-12);
        // Shifted by half its length: half the area.
        let b = bx([1.0, 0.0, 0.5], [2.0, 1.0, 1.0], 0.0);
        assert!((footprint_overlap_area(&a, &b) - 1.0).abs() < 1e-12);
        assert!((footprint_overlap_area(&b, &a) - 1.0).abs() < 1e-12);
        // A unit square turned 45 degrees about the centre of a 2 x 2 square lies inside it.
        let big = bx([0.0, 0.0, 0.5], [2.0, 2.0, 1.0], 0.0);
        let diamond = bx(
            [0.0, 0.0, 0.5],
            [1.0, 1.0, 1.0],
            std::f64::consts::FRAC_PI_4,
        );
        assert!((footprint_overlap_area(&big, &diamond) - 1.0).abs() < 1e-12);
        // Two unit squares, one turned 45 degrees, same centre: the regular octagon,
        // 2 (sqrt 2 - 1) square metres.
        let unit = bx([0.0, 0.0, 0.5], [1.0, 1.0, 1.0], 0.0);
        let octagon = 2.0 * (std::f64::consts::SQRT_2 - 1.0);
        assert!((footprint_overlap_area(&unit, &diamond) - octagon).abs() < 1e-12);
        let apart = bx([3.0, 0.0, 0.5], [1.0, 1.0, 1.0], 0.3);
        assert_eq!(footprint_overlap_area(&a, &apart), 0.0);
        assert_eq!(interval_overlap((0.0, 1.0), (0.5, 2.0)), 0.5);
        assert_eq!(interval_overlap((0.0, 1.0), (1.5, 2.0)), 0.0);
    }

    #[test]
    fn corners_and_sizes() {
        let b = bx(
            [1.0, 2.0, 0.5],
            [2.0, 1.0, 1.0],
            std::f64::consts::FRAC_PI_2,
        );
        let (lo, hi) = b.aabb();
        for (x, y) in lo.iter().zip([0.5, 1.0, 0.0]) {
            assert!((x - y).abs() < 1e-12);
        }
        for (x, y) in hi.iter().zip([1.5, 3.0, 1.0]) {
            assert!((x - y).abs() < 1e-12);
        }
        assert!((b.longest_dimension_cm() - 200.0).abs() < 1e-9);
        assert!(b.contains_xy([1.0, 2.9]));
        assert!(!b.contains_xy([1.9, 2.0]));
        // Counter-clockwise footprint: positive shoelace area.
        let f = b.footprint();
        let area: f64 = (0..4).map(|i| cross(f[i], f[(i + 1) % 4])).sum::<f64>() / 2.0;
        assert!((area - 2.0).abs() < 1e-12);
    }
}
