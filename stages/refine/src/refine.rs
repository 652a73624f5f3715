//! Geometry-guided refinement (paper §5.3, `refine.geometry`): an object segmented in frame
//! A that the poses say should be visible in frame B, but that B's detector missed, is looked
//! for in B. Matches from A's object region give the candidate box in B; the object's
//! mask is the dominant depth cluster in that box among pixels that fall inside the object's
//! 3D extent, and its points are those pixels lifted with B's depth.

use std::collections::HashMap;

use nalgebra::{Isometry3, Point3};

use crate::camera::{in_image, project, unproject};
use crate::objects::{box_overlap_min, trimmed_bounds, voxel_of, FrameObjects, ObservedObject};
use sm_geometry::{DepthNoise, PixelMatch};

/// Tuning of [`refine_geometry`].
#[derive(Debug, Clone, PartialEq)]
pub struct RefineParams {
    /// Fraction of the object's projected points that must land inside the image.
    pub min_inside_fraction: f64,
    /// Fraction of the in-image projected points that the depth map must not occlude.
    pub min_visible_fraction: f64,
    /// A depth reading this much nearer than the projected point means it is occluded.
    pub occlusion_tolerance_m: f64,
    /// A same-label detection whose box overlaps the projection by this much (over the
    /// smaller area) counts as having detected the object.
    pub detected_overlap: f64,
    /// Geometrically consistent matches needed to place the box by matches.
    pub min_matches: usize,
    /// A match must land within this many pixels of where the poses put its source point.
    pub match_reprojection_px: f64,
    /// Pixels whose 3D point lies farther than this outside the object's extent are rejected.
    pub extent_margin_m: f64,
    /// Depth error of the target frame's depth; the extent margin and the cluster gap grow
    /// by 2σ and σ at each pixel's depth.
    pub depth_noise: DepthNoise,
    /// Sorted depths further apart than this start a new depth cluster.
    pub cluster_gap_m: f64,
    pub min_mask_pixels: usize,
    /// At most this many of the object's points are projected for the visibility test.
    pub max_projected_points: usize,
    /// The match box is grown by this fraction of its size per side (matches cover only
    /// part of an object).
    pub match_box_growth: f32,
    /// Objects with fewer points than this are not used as guides.
    pub min_source_points: usize,
    /// A recovery is kept only when at least this share of its points lies near the guide's
    /// own points (within the cells of [`RefineParams::surface_cell_m`] around them): the
    /// pixels of an object's 3D extent in a frame that missed it can be floor, wall or a
    /// neighbour when the poses are a little off or the extent is loose, and such a mask
    /// then fuses into a second object of the label. 0 = off.
    pub min_surface_agreement: f64,
    /// Objects whose box comes within this many pixels of the image border are not used as
    /// guides: the border cuts them, so their extent is a fragment and their mask (the depth
    /// cluster of a sliver box) is often another surface, which the guide would then find
    /// again in every frame it projects into. Negative = off.
    pub guide_border_px: f32,
    /// A guide recovers nothing when the frames that should see it (in view, not occluded)
    /// but have no same-label detection there outnumber those that do by more than this.
    /// An object the detector found once and missed in every one of 11 other key frames is
    /// more likely a misplaced view (a wrong pose, a mask on another surface) than eleven
    /// misses; recovering it in each of them builds a second object. Negative = off.
    pub guide_miss_margin: i64,
    /// Cell size of that test (m); a point counts as near when its cell or one of the 26
    /// around it holds a guide point, so "near" is between one and about 3.5 cells.
    pub surface_cell_m: f64,
}

impl Default for RefineParams {
    fn default() -> Self {
        Self {
            min_inside_fraction: 0.6,
            min_visible_fraction: 0.25,
            occlusion_tolerance_m: 0.1,
            detected_overlap: 0.3,
            min_matches: 4,
            match_reprojection_px: 8.0,
            extent_margin_m: 0.02,
            depth_noise: DepthNoise::STRUCTURED_LIGHT,
            cluster_gap_m: 0.05,
            min_mask_pixels: 15,
            max_projected_points: 400,
            match_box_growth: 0.25,
            min_source_points: 20,
            min_surface_agreement: 0.5,
            guide_border_px: -1.0,
            guide_miss_margin: 1,
            surface_cell_m: 0.05,
        }
    }
}

/// How the candidate box of a recovery was placed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BoxSource {
    /// From cross-frame matches out of the guiding frame's object region.
    Matches,
    /// From the projection of the object's points (too few consistent matches).
    Projection,
}

/// One recovered object.
#[derive(Debug, Clone, PartialEq)]
pub struct Recovery {
    /// Frame index that missed the object.
    pub frame: u64,
    /// Frame index whose segmentation guided the recovery.
    pub from_frame: u64,
    pub label: String,
    /// Box of the recovered mask.
    pub bbox: [f32; 4],
    pub box_source: BoxSource,
    /// Row-major pixel indices of the recovered mask in `frame`.
    pub mask: Vec<u32>,
}

/// Where an object from another frame should appear in a target frame.
#[derive(Debug, Clone, PartialEq)]
pub struct ProjectedObject {
    /// Box of the in-image projected points.
    pub bbox: [f32; 4],
    pub inside_fraction: f64,
    pub visible_fraction: f64,
    /// Median depth of the visible projected points in the target camera.
    pub depth_m: f64,
}

fn stride_sample(points: &[Point3<f64>], max: usize) -> impl Iterator<Item = &Point3<f64>> {
    let step = points.len().div_ceil(max.max(1)).max(1);
    points.iter().step_by(step)
}

/// Projects object points (given in the root frame) into a target frame and measures how
/// much of it lands in the image and is not hidden behind nearer depth.
pub fn project_into(
    points_in_root: &[Point3<f64>],
    target: &FrameObjects,
    params: &RefineParams,
) -> Option<ProjectedObject> {
    let target_from_root = target.root_from_camera?.inverse();
    let k = &target.intrinsics;
    let (mut total, mut inside, mut visible, mut occluded) = (0usize, 0usize, 0usize, 0usize);
    let mut bbox = [f32::MAX, f32::MAX, f32::MIN, f32::MIN];
    let mut depths = Vec::new();
    for p in stride_sample(points_in_root, params.max_projected_points) {
        total += 1;
        let q = target_from_root * p;
        let Some(uv) = project(k, &q) else { continue };
        if !in_image(k, uv) {
            continue;
        }
        inside += 1;
        let (x, y) = (uv[0] as f32, uv[1] as f32);
        bbox = [
            bbox[0].min(x),
            bbox[1].min(y),
            bbox[2].max(x),
            bbox[3].max(y),
        ];
        let px = (
            uv[0].round().max(0.0) as usize,
            uv[1].round().max(0.0) as usize,
        );
        match target.depth.at(px.0, px.1) {
            Some(d) if d < q.z - params.occlusion_tolerance_m => occluded += 1,
            Some(_) => {
                visible += 1;
                depths.push(q.z);
            }
            None => {}
        }
    }
    if total == 0 || inside == 0 || visible + occluded == 0 {
        return None;
    }
    depths.sort_by(f64::total_cmp);
    Some(ProjectedObject {
        bbox,
        inside_fraction: inside as f64 / total as f64,
        visible_fraction: visible as f64 / (visible + occluded) as f64,
        depth_m: depths.get(depths.len() / 2).copied().unwrap_or(0.0),
    })
}

/// Target pixels of matches that start in the source object's box and land where the poses
/// predict (so that a match onto a different object cannot place the box).
fn consistent_targets(
    source: &FrameObjects,
    target: &FrameObjects,
    object: &ObservedObject,
    matches: &[PixelMatch],
    params: &RefineParams,
) -> Vec<[f32; 2]> {
    let (Some(root_from_s), Some(root_from_t)) = (source.root_from_camera, target.root_from_camera)
    else {
        return Vec::new();
    };
    let t_from_s: Isometry3<f64> = root_from_t.inverse() * root_from_s;
    let b = object.bbox;
    matches
        .iter()
        .filter(|(ps, _, _)| ps[0] >= b[0] && ps[0] <= b[2] && ps[1] >= b[1] && ps[1] <= b[3])
        .filter_map(|(ps, pt, _)| {
            let (u, v) = (f64::from(ps[0]), f64::from(ps[1]));
            let z = source.depth.sample(u, v)?;
            let q = t_from_s * unproject(&source.intrinsics, u, v, z);
            let uv = project(&target.intrinsics, &q)?;
            let err =
                ((uv[0] - f64::from(pt[0])).powi(2) + (uv[1] - f64::from(pt[1])).powi(2)).sqrt();
            (err <= params.match_reprojection_px
                && in_image(&target.intrinsics, [f64::from(pt[0]), f64::from(pt[1])]))
            .then_some(*pt)
        })
        .collect()
}

fn bbox_of(points: &[[f32; 2]]) -> [f32; 4] {
    points
        .iter()
        .fold([f32::MAX, f32::MAX, f32::MIN, f32::MIN], |b, p| {
            [
                b[0].min(p[0]),
                b[1].min(p[1]),
                b[2].max(p[0]),
                b[3].max(p[1]),
            ]
        })
}

/// Mask of the object inside `region` of the target frame: pixels whose lifted 3D point lies
/// within the object's (grown) extent, then the largest depth cluster among them.
fn recover_mask(
    target: &FrameObjects,
    region: [f32; 4],
    bounds_in_root: ([f64; 3], [f64; 3]),
    params: &RefineParams,
) -> Vec<(u32, Point3<f64>)> {
    let Some(root_from_t) = target.root_from_camera else {
        return Vec::new();
    };
    let (w, h) = (target.depth.width(), target.depth.height());
    let x0 = region[0].floor().max(0.0) as usize;
    let y0 = region[1].floor().max(0.0) as usize;
    let x1 = (region[2].ceil().max(0.0) as usize).min(w - 1);
    let y1 = (region[3].ceil().max(0.0) as usize).min(h - 1);
    let (lo, hi) = bounds_in_root;
    let mut cand: Vec<(f64, u32, Point3<f64>)> = Vec::new();
    for y in y0..=y1 {
        for x in x0..=x1 {
            let Some(d) = target.depth.at(x, y) else {
                continue;
            };
            let p = unproject(&target.intrinsics, x as f64, y as f64, d);
            let r = root_from_t * p;
            let m = params.extent_margin_m + 2.0 * params.depth_noise.sigma(d);
            let inside = (0..3).all(|a| r[a] >= lo[a] - m && r[a] <= hi[a] + m);
            if inside {
                cand.push((d, (y * w + x) as u32, p));
            }
        }
    }
    if cand.is_empty() {
        return Vec::new();
    }
    cand.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut best = (0usize, 0usize);
    let mut start = 0;
    for i in 1..=cand.len() {
        if i == cand.len()
            || cand[i].0 - cand[i - 1].0
                > params.cluster_gap_m + params.depth_noise.sigma(cand[i].0)
        {
            if i - start > best.1 - best.0 {
                best = (start, i);
            }
            start = i;
        }
    }
    cand[best.0..best.1]
        .iter()
        .map(|(_, i, p)| (*i, *p))
        .collect()
}

/// Share of `points` whose cell, or one of the 26 around it, holds one of `guide` (cells of
/// `cell` metres); 0 for no points.
pub fn surface_agreement(points: &[Point3<f64>], guide: &[Point3<f64>], cell: f64) -> f64 {
    if points.is_empty() || cell.is_nan() || cell <= 0.0 {
        return 0.0;
    }
    let occupied: std::collections::HashSet<(i64, i64, i64)> =
        guide.iter().map(|p| voxel_of(p, cell)).collect();
    let near = points
        .iter()
        .filter(|p| {
            let (x, y, z) = voxel_of(p, cell);
            (-1..=1).any(|dx| {
                (-1..=1).any(|dy| (-1..=1).any(|dz| occupied.contains(&(x + dx, y + dy, z + dz))))
            })
        })
        .count();
    near as f64 / points.len() as f64
}

/// Recovers objects that a frame's detector missed although the poses say they are in view.
/// Recovered objects are appended to the target frame's `objects` (with `recovered_from`
/// set) and listed in the returned report. Only detected objects guide recoveries, so a
/// recovery never seeds another.
///
/// `matches(s, t)` gives pixel matches between frame positions `s` (first pixel) and `t`
/// (second pixel), or `None` when none are available; it is called at most once per pair.
pub fn refine_geometry<M>(
    frames: &mut [FrameObjects],
    params: &RefineParams,
    mut matches: M,
) -> Vec<Recovery>
where
    M: FnMut(usize, usize) -> Option<Vec<PixelMatch>>,
{
    let mut cache: HashMap<(usize, usize), Option<Vec<PixelMatch>>> = HashMap::new();
    let mut report = Vec::new();
    let n = frames.len();
    let trusted: Vec<Vec<bool>> = (0..n)
        .map(|s| {
            (0..frames[s].objects.len())
                .map(|o| guide_is_trusted(frames, s, o, params))
                .collect()
        })
        .collect();
    for t in 0..n {
        for s in 0..n {
            if s == t
                || frames[s].root_from_camera.is_none()
                || frames[t].root_from_camera.is_none()
            {
                continue;
            }
            for o in 0..frames[s].objects.len() {
                if !trusted[s].get(o).copied().unwrap_or(false) {
                    continue;
                }
                let found = {
                    let (src, tgt) = (&frames[s], &frames[t]);
                    let object = &src.objects[o];
                    recover_one(src, tgt, object, params, || {
                        cache.entry((s, t)).or_insert_with(|| matches(s, t)).clone()
                    })
                };
                if let Some((obj, rec)) = found {
                    frames[t].objects.push(obj);
                    report.push(rec);
                }
            }
        }
    }
    report
}

/// A guide's points in the root frame.
fn guide_in_root(src: &FrameObjects, object: &ObservedObject) -> Option<Vec<Point3<f64>>> {
    let root_from_s = src.root_from_camera?;
    Some(
        object
            .points_in_camera
            .iter()
            .map(|p| root_from_s * p)
            .collect(),
    )
}

/// Where a guide (`label`, its points in the root frame) should be seen in frame `tgt`: its
/// projection when enough of it is in view and unoccluded, and whether a same-label
/// detection of `tgt` covers it.
fn expected_view(
    in_root: &[Point3<f64>],
    label: &str,
    tgt: &FrameObjects,
    params: &RefineParams,
) -> Option<(ProjectedObject, bool)> {
    let proj = project_into(in_root, tgt, params)?;
    if proj.inside_fraction < params.min_inside_fraction
        || proj.visible_fraction < params.min_visible_fraction
    {
        return None;
    }
    // (A recovery made earlier in `tgt` counts: the object is not recovered twice there.)
    let detected = tgt.objects.iter().any(|d| {
        d.label == label && box_overlap_min(&d.bbox, &proj.bbox) >= params.detected_overlap
    });
    Some((proj, detected))
}

/// [`RefineParams::guide_miss_margin`]: frames that should see object `o` of frame `s`
/// and missed it against frames that saw it (before any recovery is added).
fn guide_is_trusted(frames: &[FrameObjects], s: usize, o: usize, params: &RefineParams) -> bool {
    if params.guide_miss_margin < 0 {
        return true;
    }
    let object = &frames[s].objects[o];
    let Some(in_root) = guide_in_root(&frames[s], object) else {
        return false;
    };
    let (mut seen, mut missed) = (0i64, 0i64);
    for (t, tgt) in frames.iter().enumerate() {
        if t == s || tgt.root_from_camera.is_none() {
            continue;
        }
        match expected_view(&in_root, &object.label, tgt, params) {
            Some((_, true)) => seen += 1,
            Some((_, false)) => missed += 1,
            None => {}
        }
    }
    missed <= seen + params.guide_miss_margin
}

fn recover_one<G>(
    src: &FrameObjects,
    tgt: &FrameObjects,
    object: &ObservedObject,
    params: &RefineParams,
    get_matches: G,
) -> Option<(ObservedObject, Recovery)>
where
    G: FnOnce() -> Option<Vec<PixelMatch>>,
{
    if object.recovered_from.is_some() || object.points_in_camera.len() < params.min_source_points {
        return None;
    }
    if params.guide_border_px >= 0.0 {
        let (w, h) = (src.intrinsics.width as f32, src.intrinsics.height as f32);
        let m = params.guide_border_px;
        let b = object.bbox;
        if b[0] <= m || b[1] <= m || b[2] >= w - 1.0 - m || b[3] >= h - 1.0 - m {
            return None;
        }
    }
    let in_root = guide_in_root(src, object)?;
    let (proj, detected) = expected_view(&in_root, &object.label, tgt, params)?;
    if detected {
        return None;
    }
    let targets = get_matches()
        .map(|m| consistent_targets(src, tgt, object, &m, params))
        .unwrap_or_default();
    let (region, box_source) = if targets.len() >= params.min_matches {
        let b = bbox_of(&targets);
        let gx = (b[2] - b[0]).max(4.0) * params.match_box_growth;
        let gy = (b[3] - b[1]).max(4.0) * params.match_box_growth;
        // Matches see only what both views share; the projection adds the parts only the
        // guiding view saw. The 3D extent and depth cluster then trim the union.
        let p = proj.bbox;
        (
            [
                (b[0] - gx).min(p[0]),
                (b[1] - gy).min(p[1]),
                (b[2] + gx).max(p[2]),
                (b[3] + gy).max(p[3]),
            ],
            BoxSource::Matches,
        )
    } else {
        (proj.bbox, BoxSource::Projection)
    };
    let bounds = trimmed_bounds(&in_root, 0.02)?;
    let mask = recover_mask(tgt, region, bounds, params);
    if mask.len() < params.min_mask_pixels {
        return None;
    }
    if params.min_surface_agreement > 0.0 {
        let root_from_t = tgt.root_from_camera?;
        let recovered: Vec<Point3<f64>> = mask.iter().map(|(_, p)| root_from_t * p).collect();
        if surface_agreement(&recovered, &in_root, params.surface_cell_m)
            < params.min_surface_agreement
        {
            return None;
        }
    }
    let w = tgt.depth.width() as u32;
    let pix: Vec<[f32; 2]> = mask
        .iter()
        .map(|(i, _)| [(i % w) as f32, (i / w) as f32])
        .collect();
    let bbox = bbox_of(&pix);
    let obj = ObservedObject {
        label: object.label.clone(),
        score: object.score,
        bbox,
        points_in_camera: mask.iter().map(|(_, p)| *p).collect(),
        recovered_from: Some(src.index),
    };
    let rec = Recovery {
        frame: tgt.index,
        from_frame: src.index,
        label: object.label.clone(),
        bbox,
        box_source,
        mask: mask.iter().map(|(i, _)| *i).collect(),
    };
    Some((obj, rec))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn surface_agreement_counts_points_within_a_cell_of_the_guide() {
        // The guide: a 50 cm square of a vertical face at y = 2, every 2 cm.
        let guide: Vec<Point3<f64>> = (0..25)
            .flat_map(|i| (0..25).map(move |k| Point3::new(0.02 * i as f64, 2.0, 0.02 * k as f64)))
            .collect();
        // Half of the points lie on the face, half on the floor 40 cm in front of it.
        let mut points: Vec<Point3<f64>> = (0..10)
            .map(|i| Point3::new(0.05 * i as f64, 2.01, 0.3))
            .collect();
        points.extend((0..10).map(|i| Point3::new(0.05 * i as f64, 1.6, 0.0)));
        assert_eq!(surface_agreement(&points, &guide, 0.05), 0.5);
        assert_eq!(surface_agreement(&points[..10], &guide, 0.05), 1.0);
        assert_eq!(surface_agreement(&points[10..], &guide, 0.05), 0.0);
        assert_eq!(surface_agreement(&[], &guide, 0.05), 0.0);
        assert_eq!(surface_agreement(&points, &guide, 0.0), 0.0);
    }
}
