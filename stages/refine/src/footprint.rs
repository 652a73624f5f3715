//! Oriented boxes from object points: yaw from the minimum-area rectangle of the footprint
//! (convex hull + rotating edges), height from trimmed up-axis percentiles.

use crate::objects::voxel_of;
use nalgebra::Point3;
use sm_geometry::DisjointSets;
use sm_memory::OrientedBox;

/// Convex hull of 2D points (Andrew's monotone chain), counter-clockwise, no repeats.
pub fn convex_hull(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut p: Vec<[f64; 2]> = points
        .iter()
        .copied()
        .filter(|q| q[0].is_finite() && q[1].is_finite())
        .collect();
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut lower: Vec<[f64; 2]> = Vec::new();
    for &q in &p {
        while lower.len() >= 2 && cross(lower[lower.len() - 2], lower[lower.len() - 1], q) <= 0.0 {
            lower.pop();
        }
        lower.push(q);
    }
    let mut upper: Vec<[f64; 2]> = Vec::new();
    for &q in p.iter().rev() {
        while upper.len() >= 2 && cross(upper[upper.len() - 2], upper[upper.len() - 1], q) <= 0.0 {
            upper.pop();
        }
        upper.push(q);
    }
    lower.pop();
    upper.pop();
    lower.extend(upper);
    lower
}

/// Minimum-area rectangle: `(centre, [size along yaw, size across], yaw)`, the first size
/// the longer, yaw in `(-π/2, π/2]`.
pub fn min_area_rectangle(points: &[[f64; 2]]) -> Option<([f64; 2], [f64; 2], f64)> {
    let hull = convex_hull(points);
    if hull.is_empty() {
        return None;
    }
    let mut angles = vec![0.0];
    for i in 0..hull.len() {
        let a = hull[i];
        let b = hull[(i + 1) % hull.len()];
        if a != b {
            angles.push((b[1] - a[1]).atan2(b[0] - a[0]));
        }
    }
    let mut best: Option<(f64, [f64; 2], [f64; 2], f64)> = None;
    for yaw in angles {
        let (s, c) = yaw.sin_cos();
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for q in &hull {
            let u = c * q[0] + s * q[1];
            let v = -s * q[0] + c * q[1];
            lo = [lo[0].min(u), lo[1].min(v)];
            hi = [hi[0].max(u), hi[1].max(v)];
        }
        let size = [hi[0] - lo[0], hi[1] - lo[1]];
        let area = size[0] * size[1];
        if best.as_ref().is_none_or(|b| area < b.0 - 1e-12) {
            let (mu, mv) = (0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]));
            let centre = [c * mu - s * mv, s * mu + c * mv];
            best = Some((area, centre, size, yaw));
        }
    }
    let (_, centre, mut size, mut yaw) = best?;
    // A rectangle is symmetric under half turns and, swapping sizes, quarter turns: local x
    // is the longer side so that the yaw is unique.
    if size[1] > size[0] {
        size = [size[1], size[0]];
        yaw += std::f64::consts::FRAC_PI_2;
    }
    while yaw > std::f64::consts::FRAC_PI_2 {
        yaw -= std::f64::consts::PI;
    }
    while yaw <= -std::f64::consts::FRAC_PI_2 {
        yaw += std::f64::consts::PI;
    }
    if size[0].is_nan() || size[1].is_nan() {
        size = [0.0, 0.0];
    }
    Some((centre, size, yaw))
}

/// Yaw (in `[0, π/2)`, 1° steps) of the smallest rectangle holding the points between the
/// `trim` and `1 - trim` quantiles of both of its axes. The hull's rectangle follows every
/// stray point on the outline (a mask's spill onto the wall beside a bathtub turns its box
/// by 20–30°); the trimmed one follows the bulk.
pub fn trimmed_yaw(points: &[[f64; 2]], trim: f64) -> Option<f64> {
    smallest_trimmed_rectangle(points, trim, 1.0).map(|(yaw, _, _)| yaw)
}

/// How an object box's yaw is chosen from its footprint points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum YawFit {
    /// The hull's minimum-area rectangle.
    Hull,
    /// [`trimmed_yaw`] with this trim.
    Area { trim: f64 },
    /// [`edge_fit_yaw`] with this trim.
    Edges { trim: f64 },
}

/// Depth noise left on smoothed object points (m): nearer than this to a rectangle edge
/// counts as on it in [`edge_fit_yaw`].
const EDGE_NOISE_M: f64 = 0.02;

/// Yaw (in `[0, π/2)`, 1° steps) of the rectangle whose edges the points lie on: each
/// point scores `1 / max(d, 2 cm)` for its distance `d` to the nearest edge of the
/// rectangle between the `trim` and `1 - trim` quantiles of both axes; the best total wins
/// (the closeness criterion of L-shape fitting for laser scans). The cameras see an object's
/// faces, not its footprint: from a corner those are two perpendicular faces, and the
/// smallest rectangle around such an L ties with one along its diagonal (both have the
/// legs' product as area), so [`trimmed_yaw`] turned two of the evaluation's refrigerators
/// and a table by 28–42°. Points on the faces lie on the true rectangle's edges only.
pub fn edge_fit_yaw(xy: &[[f64; 2]], trim: f64) -> Option<f64> {
    if xy.is_empty() {
        return None;
    }
    let mut scratch = (Vec::with_capacity(xy.len()), Vec::with_capacity(xy.len()));
    let mut best: Option<(f64, f64)> = None;
    for k in 0..90 {
        let yaw = f64::from(k).to_radians();
        let (lo, hi) = trimmed_rectangle(xy, yaw, trim, &mut scratch);
        let (s, c) = yaw.sin_cos();
        let score: f64 = xy
            .iter()
            .map(|p| {
                let (u, v) = (c * p[0] + s * p[1], -s * p[0] + c * p[1]);
                let du = (u - lo[0]).min(hi[0] - u).max(0.0);
                let dv = (v - lo[1]).min(hi[1] - v).max(0.0);
                1.0 / du.min(dv).max(EDGE_NOISE_M)
            })
            .sum();
        if best.is_none_or(|b| score > b.0) {
            best = Some((score, yaw));
        }
    }
    best.map(|(_, yaw)| yaw)
}

/// The smallest rectangle, over yaws in `[0, π/2)` every `yaw_step_deg`, holding the points
/// between the `trim` and `1 - trim` quantiles of both its axes: `(yaw, lo, hi)`, the bounds
/// in the rectangle's axes. `None` without points or with a step that is not positive.
pub fn smallest_trimmed_rectangle(
    xy: &[[f64; 2]],
    trim: f64,
    yaw_step_deg: f64,
) -> Option<(f64, [f64; 2], [f64; 2])> {
    if xy.is_empty() || yaw_step_deg <= 0.0 {
        return None;
    }
    let mut scratch = (Vec::with_capacity(xy.len()), Vec::with_capacity(xy.len()));
    let mut best: Option<(f64, f64, [f64; 2], [f64; 2])> = None;
    let steps = (90.0 / yaw_step_deg).ceil() as usize;
    for k in 0..steps {
        let yaw = (k as f64 * yaw_step_deg).to_radians();
        let (lo, hi) = trimmed_rectangle(xy, yaw, trim, &mut scratch);
        let area = (hi[0] - lo[0]) * (hi[1] - lo[1]);
        if best.is_none_or(|b| area < b.0) {
            best = Some((area, yaw, lo, hi));
        }
    }
    best.map(|(_, yaw, lo, hi)| (yaw, lo, hi))
}

/// Value at fraction `q` of `v` (reordered in place).
fn quantile(v: &mut [f64], q: f64) -> f64 {
    let k = ((v.len() - 1) as f64 * q).round() as usize;
    *v.select_nth_unstable_by(k, f64::total_cmp).1
}

/// Trimmed bounds of the points' coordinates along the axis at angle `yaw` and its normal.
fn trimmed_rectangle(
    xy: &[[f64; 2]],
    yaw: f64,
    trim: f64,
    scratch: &mut (Vec<f64>, Vec<f64>),
) -> ([f64; 2], [f64; 2]) {
    let (s, c) = yaw.sin_cos();
    scratch.0.clear();
    scratch.1.clear();
    for p in xy {
        scratch.0.push(c * p[0] + s * p[1]);
        scratch.1.push(-s * p[0] + c * p[1]);
    }
    let u = (
        quantile(&mut scratch.0, trim),
        quantile(&mut scratch.0, 1.0 - trim),
    );
    let v = (
        quantile(&mut scratch.1, trim),
        quantile(&mut scratch.1, 1.0 - trim),
    );
    ([u.0, v.0], [u.1, v.1])
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    let i = ((sorted.len() - 1) as f64 * q.clamp(0.0, 1.0)).round() as usize;
    sorted[i]
}

/// A connected part counts as the object's body when it holds at least this share of the
/// points the distance cut kept.
const BODY_MIN_CORE_SHARE: f64 = 0.1;

/// `core` widened by every point 3D-connected to a substantial part of it.
///
/// The distance cut in [`oriented_box`] is centred on the median point, so where the views
/// crowd one end of a long object (a sofa seen mostly from its near end) it also drops the
/// far end, and the box comes out short. Points that continue the same surface are kept
/// again: voxels of `voxel_m` joined through their 26 neighbours, and every part holding at
/// least `min_core_share` of the core points is body. Depth that bled past a silhouette
/// onto a wall behind, or a look-alike merged from across the room, is separated from the
/// body by a gap and stays cut.
pub fn with_connected_body(
    pts: &[&Point3<f64>],
    core: &[bool],
    voxel_m: f64,
    min_core_share: f64,
) -> Vec<bool> {
    use std::collections::HashMap;
    let mut voxels: HashMap<(i64, i64, i64), usize> = HashMap::new();
    let point_voxel: Vec<usize> = pts
        .iter()
        .map(|p| {
            let n = voxels.len();
            *voxels.entry(voxel_of(p, voxel_m)).or_insert(n)
        })
        .collect();
    let mut sets = DisjointSets::new(voxels.len());
    for (&(x, y, z), &i) in &voxels {
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    if let Some(&j) = voxels.get(&(x + dx, y + dy, z + dz)) {
                        sets.union(i, j);
                    }
                }
            }
        }
    }
    let component: Vec<usize> = point_voxel.iter().map(|&v| sets.find(v)).collect();
    let mut core_in: HashMap<usize, usize> = HashMap::new();
    for (c, _) in component.iter().zip(core).filter(|(_, k)| **k) {
        *core_in.entry(*c).or_default() += 1;
    }
    let core_total = core.iter().filter(|k| **k).count();
    let needed = (min_core_share * core_total as f64).max(1.0);
    component
        .iter()
        .zip(core)
        .map(|(c, k)| *k || core_in.get(c).is_some_and(|&n| n as f64 >= needed))
        .collect()
}

/// Oriented box of points in a levelled (+z up) frame; `trim` is the fraction of points
/// ignored at each end of every axis but the bottom, where `bottom_trim` is (objects seen
/// from above are mostly top surface: their few side points are what reaches down). Points far from the footprint's
/// median (beyond 3x the median distance + 5 cm) are dropped first: they are depth
/// bleeding at the object's silhouette, and a hull would keep every one of them. With
/// `body_voxel_m > 0`, points connected to the kept ones through voxels of that size come
/// back ([`with_connected_body`]).
///
/// `yaw_fit` chooses the orientation ([`YawFit`]).
pub fn oriented_box(
    points: &[Point3<f64>],
    min_extent_m: f64,
    trim: f64,
    bottom_trim: f64,
    yaw_fit: YawFit,
    body_voxel_m: f64,
) -> Option<OrientedBox> {
    let pts: Vec<&Point3<f64>> = points
        .iter()
        .filter(|p| p.coords.iter().all(|x| x.is_finite()))
        .collect();
    if pts.is_empty() {
        return None;
    }
    let median = |mut v: Vec<f64>| -> f64 {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let mx = median(pts.iter().map(|p| p.x).collect());
    let my = median(pts.iter().map(|p| p.y).collect());
    let dist: Vec<f64> = pts
        .iter()
        .map(|p| ((p.x - mx).powi(2) + (p.y - my).powi(2)).sqrt())
        .collect();
    let md = median(dist.clone());
    let core: Vec<bool> = dist.iter().map(|d| *d <= 3.0 * md + 0.05).collect();
    let kept = if body_voxel_m > 0.0 {
        with_connected_body(&pts, &core, body_voxel_m, BODY_MIN_CORE_SHARE)
    } else {
        core
    };
    let keep: Vec<&Point3<f64>> = pts
        .iter()
        .zip(&kept)
        .filter(|(_, k)| **k)
        .map(|(p, _)| *p)
        .collect();
    let xy: Vec<[f64; 2]> = keep.iter().map(|p| [p.x, p.y]).collect();
    // The extents come from percentiles along the chosen axes, so that depth noise at the
    // silhouette does not inflate the box.
    let yaw = match yaw_fit {
        YawFit::Hull => min_area_rectangle(&xy)?.2,
        YawFit::Area { trim } => trimmed_yaw(&xy, trim)?,
        YawFit::Edges { trim } => edge_fit_yaw(&xy, trim)?,
    };
    let (s, c) = yaw.sin_cos();
    let mut u: Vec<f64> = xy.iter().map(|q| c * q[0] + s * q[1]).collect();
    let mut v: Vec<f64> = xy.iter().map(|q| -s * q[0] + c * q[1]).collect();
    let mut z: Vec<f64> = keep.iter().map(|p| p.z).collect();
    for w in [&mut u, &mut v, &mut z] {
        w.sort_by(f64::total_cmp);
    }
    let range = |w: &[f64]| (percentile(w, trim), percentile(w, 1.0 - trim));
    let ((u0, u1), (v0, v1)) = (range(&u), range(&v));
    let (z0, z1) = (percentile(&z, bottom_trim), percentile(&z, 1.0 - trim));
    let (mu, mv) = (0.5 * (u0 + u1), 0.5 * (v0 + v1));
    let (mut size, mut yaw) = ([u1 - u0, v1 - v0], yaw);
    if size[1] > size[0] {
        size = [size[1], size[0]];
        yaw = if yaw > 0.0 {
            yaw - std::f64::consts::FRAC_PI_2
        } else {
            yaw + std::f64::consts::FRAC_PI_2
        };
    }
    Some(OrientedBox {
        centre: [c * mu - s * mv, s * mu + c * mv, 0.5 * (z0 + z1)],
        size: [
            size[0].max(min_extent_m),
            size[1].max(min_extent_m),
            (z1 - z0).max(min_extent_m),
        ],
        yaw,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// How far a box's yaw is from `yaw`, in degrees, modulo the box's 90° symmetry.
    fn yaw_error_deg(b: &OrientedBox, yaw: f64) -> f64 {
        let d = (b.yaw - yaw).rem_euclid(std::f64::consts::FRAC_PI_2);
        d.min(std::f64::consts::FRAC_PI_2 - d).to_degrees()
    }

    /// A 1.8 m sofa's front face seen mostly at its near end: 85 % of the points within
    /// 0.4 m of one end, the rest continuous but sparse along it, plus a patch of depth that
    /// bled onto a wall 1 m past the far end. The median-centred distance cut alone drops
    /// the far end; connectivity brings the sofa's far end back and leaves the wall patch out.
    #[test]
    fn connected_body_keeps_a_crowded_objects_far_end_and_not_a_detached_spill() {
        let mut pts = Vec::new();
        let face =
            |u: f64, j: usize| Point3::new(u, 0.03 * (j % 3) as f64, 0.1 + 0.8 * j as f64 / 20.0);
        for i in 0..400 {
            for j in 0..=20 {
                pts.push(face(0.4 * i as f64 / 399.0, j));
            }
        }
        for i in 0..50 {
            for j in (0..=20).step_by(2) {
                pts.push(face(0.4 + 1.4 * i as f64 / 49.0, j));
            }
        }
        for i in 0..10 {
            for j in 0..10 {
                pts.push(Point3::new(
                    2.8 + 0.02 * i as f64,
                    0.0,
                    0.3 + 0.02 * j as f64,
                ));
            }
        }
        let length = |voxel: f64| {
            oriented_box(&pts, 0.01, 0.0, 0.0, YawFit::Hull, voxel)
                .expect("box")
                .size[0]
        };
        assert!(length(0.0) < 1.3, "distance cut alone: {}", length(0.0));
        assert!(
            (length(0.06) - 1.8).abs() < 0.02,
            "with the body: {}",
            length(0.06)
        );
    }

    #[test]
    fn min_area_rectangle_recovers_rotated_footprint() {
        let yaw = 0.4f64;
        let (s, c) = yaw.sin_cos();
        let mut pts = Vec::new();
        for i in 0..=20 {
            for j in 0..=10 {
                let (u, v) = (-0.6 + 1.2 * i as f64 / 20.0, -0.25 + 0.5 * j as f64 / 10.0);
                pts.push(Point3::new(
                    2.0 + c * u - s * v,
                    1.0 + s * u + c * v,
                    0.3 * (i % 3) as f64,
                ));
            }
        }
        let b = oriented_box(&pts, 0.01, 0.0, 0.0, YawFit::Hull, 0.0).expect("box");
        assert!((b.yaw - yaw).abs() < 1e-6, "yaw {}", b.yaw);
        assert!(
            (b.size[0] - 1.2).abs() < 1e-6 && (b.size[1] - 0.5).abs() < 1e-6,
            "{:?}",
            b.size
        );
        assert!((b.centre[0] - 2.0).abs() < 1e-6 && (b.centre[1] - 1.0).abs() < 1e-6);
        assert!((b.centre[2] - 0.3).abs() < 1e-6 && (b.size[2] - 0.6).abs() < 1e-6);
    }

    #[test]
    fn trimmed_yaw_ignores_a_spill_that_turns_the_hull() {
        // A 1.6 x 0.7 m bathtub top at yaw 0.3 and a thin 0.6 m spill running diagonally
        // out of one corner (4 % of the points).
        let yaw = 0.3f64;
        let (s, c) = yaw.sin_cos();
        let mut pts = Vec::new();
        for i in 0..=40 {
            for j in 0..=17 {
                let (u, v) = (-0.8 + 0.04 * i as f64, -0.35 + 0.04 * j as f64);
                pts.push(Point3::new(c * u - s * v, s * u + c * v, 0.5));
            }
        }
        for k in 0..30 {
            let t = 0.02 * k as f64;
            let (u, v) = (0.8 + t * 0.7, 0.35 + t * 0.7);
            pts.push(Point3::new(c * u - s * v, s * u + c * v, 0.5));
        }
        let err = |b: &OrientedBox| yaw_error_deg(b, yaw);
        let hull = oriented_box(&pts, 0.01, 0.05, 0.0, YawFit::Hull, 0.0).expect("box");
        let trimmed =
            oriented_box(&pts, 0.01, 0.05, 0.0, YawFit::Area { trim: 0.05 }, 0.0).expect("box");
        let edges =
            oriented_box(&pts, 0.01, 0.05, 0.0, YawFit::Edges { trim: 0.05 }, 0.0).expect("box");
        assert!(err(&hull) > 5.0, "hull yaw {:.1} deg off", err(&hull));
        assert!(
            err(&trimmed) <= 2.0,
            "trimmed yaw {:.1} deg off",
            err(&trimmed)
        );
        assert!((trimmed.size[0] - 1.6).abs() < 0.1 && (trimmed.size[1] - 0.7).abs() < 0.1);
        assert!(
            err(&edges) <= 2.0,
            "edge-fit yaw {:.1} deg off",
            err(&edges)
        );
    }

    /// Points on two faces of a 1.04 x 0.79 m box at yaw 0.35, seen from the corner between
    /// them, with up to 1 cm of (deterministic) noise across each face.
    fn two_faces() -> Vec<Point3<f64>> {
        let yaw = 0.35f64;
        let (s, c) = yaw.sin_cos();
        let (a, b) = (0.52, 0.395);
        let mut pts = Vec::new();
        for k in 0..=104 {
            let t = k as f64 / 104.0;
            let n = 0.01 * ((k * 7919 % 13) as f64 / 6.0 - 1.0);
            // the face at v = +b, u in [-a, a]; the face at u = +a, v in [-b, b]
            for (u, v) in [(-a + 2.0 * a * t, b + n), (a + n, -b + 2.0 * b * t)] {
                for z in [0.2, 0.8, 1.4] {
                    pts.push(Point3::new(c * u - s * v, s * u + c * v, z));
                }
            }
        }
        pts
    }

    #[test]
    fn edge_fit_yaw_follows_two_faces_the_area_criterion_turns() {
        let yaw = 0.35f64;
        let err = |b: &OrientedBox| yaw_error_deg(b, yaw);
        let pts = two_faces();
        let area =
            oriented_box(&pts, 0.01, 0.02, 0.0, YawFit::Area { trim: 0.05 }, 0.0).expect("box");
        let edges =
            oriented_box(&pts, 0.01, 0.02, 0.0, YawFit::Edges { trim: 0.05 }, 0.0).expect("box");
        assert!(err(&area) > 20.0, "area yaw only {:.1} deg off", err(&area));
        assert!(
            err(&edges) <= 1.0,
            "edge-fit yaw {:.1} deg off",
            err(&edges)
        );
        assert!(
            (edges.size[0] - 1.04).abs() < 0.06 && (edges.size[1] - 0.79).abs() < 0.06,
            "{:?}",
            edges.size
        );
    }

    #[test]
    fn hull_of_square_with_interior_points() {
        let pts = [
            [0.0, 0.0],
            [1.0, 0.0],
            [1.0, 1.0],
            [0.0, 1.0],
            [0.5, 0.5],
            [0.2, 0.7],
        ];
        assert_eq!(convex_hull(&pts).len(), 4);
    }
}
