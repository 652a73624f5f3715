//! Object fusion: same-label detections across frames whose 3D extents overlap become one
//! object, in the levelled memory frame, and the result is an `sm_memory::Memory`.

use std::collections::{BTreeSet, HashSet};

use nalgebra::Point3;
use sm_memory::geometry::{footprint_overlap_area, interval_overlap};
use sm_memory::{Memory, MemoryObject, OrientedBox, RoomExtent, MEMORY_VERSION};

use crate::carve::{carve, BoxView, CarveParams};
use crate::error::AlignError;
use crate::footprint::{oriented_box, YawFit};
use crate::kabsch::to_mat4;
use crate::level::{estimate_levelling, sample_scene_points, FloorParams, Levelling, UpSource};
use crate::objects::{trimmed_bounds, voxel_of, FrameObjects};
use crate::room::{room_footprint, Footprint, RoomParams};

/// Tuning of [`fuse_objects`].
#[derive(Debug, Clone, PartialEq)]
pub struct FusionParams {
    /// Two extents overlap when their intersection is this fraction of the smaller volume.
    pub min_overlap: f64,
    /// Extents are padded to at least this size per axis, so that a thin surface seen
    /// face-on still has a volume to overlap with.
    pub min_extent_m: f64,
    /// Extents are grown by this much per side before the overlap test: partial views of
    /// one object (a sofa's two ends, a table's legs seen past chairs) and depth noise
    /// leave its views' extents apart by up to a few tens of centimetres. Distinct
    /// same-label neighbours still stay apart where a key frame sees both (see
    /// `shares_a_frame_with`), which is what lets the margin be this wide.
    pub merge_margin_m: f64,
    /// Fraction trimmed per side and axis when measuring an extent.
    pub trim: f64,
    /// A box whose bottom is less than this above a fitted floor is extended down to it.
    pub snap_to_floor_m: f64,
    /// Fraction of points ignored at each end of each box axis.
    pub box_trim: f64,
    /// Fraction of points ignored at the bottom of the box.
    pub box_bottom_trim: f64,
    /// How the box's yaw is chosen ([`YawFit`]).
    pub box_yaw: YawFit,
    /// Voxel size that joins points the box's distance cut dropped back to the object's
    /// body ([`crate::footprint::with_connected_body`]); 0 keeps the distance cut alone.
    pub box_body_voxel_m: f64,
    /// Detections with fewer points are ignored.
    pub min_points: usize,
    /// Points kept per fused object (evenly strided).
    pub max_points: usize,
    /// Points kept per detection before fusing (evenly strided). Each view is capped on
    /// entry rather than the object being re-thinned after every merge, which would
    /// decimate the earliest views geometrically and bias the box towards the last ones.
    pub max_points_per_view: usize,
    pub up: UpSource,
    pub floor: FloorParams,
    /// An object the detector saw in fewer key frames than this is dropped when objects of
    /// its label it saw in at least this many exist: a one-view object beside multi-view
    /// ones of the same label is most often a fragment (a mask that took part of a
    /// neighbour, a view a few centimetres off), while the only object of its label is kept
    /// however rarely seen. Views refinement recovered do not count (they are placed from
    /// the detected ones). 1 = keep everything.
    pub min_views: usize,
    /// The room's footprint from the walls the depth saw (`stride_px = 0`: the floor
    /// cells seen, which miss the floor under furniture and out of view).
    pub room: RoomParams,
    /// An object with at least this fraction of its points on another label's object (in
    /// `copy_cell_m` voxels), which in turn has at least 0.8 of that fraction on it, is
    /// dropped when another object of its label exists: one mask took the other object's
    /// pixels (the table in front of a toilet segmented as the toilet) in several views.
    /// Of two such objects, the one more inside the other goes. One-sided containment is not
    /// a copy: a table whose mask swallowed the chairs under it contains them, but the
    /// chairs are real. 0 = off.
    pub copy_fraction: f64,
    pub copy_cell_m: f64,
    /// An object more of whose members refinement recovered than the detector found is
    /// dropped when another object of its label exists: refinement recovers missed views of
    /// objects the detector saw, so an object that is mostly recoveries is where recovered
    /// masks landed on something else (a wall strip, a chair behind the table). On since
    /// session 8 (counting 50.0 -> 56.9 on the 20 evaluation layouts, nothing else moved);
    /// in session 4, before the representative instance was the most-viewed one, it broke
    /// an appearance order and a size.
    pub drop_mostly_recovered: bool,
    /// A recovered view does not keep two same-label objects apart. Two detections of a
    /// label in one frame are two objects (the detector suppressed duplicates), so objects
    /// that share a frame are not merged; but refinement recovers an object in a frame
    /// where the detector's box of it sat too far from the projection (poses a little off),
    /// and that recovery then shares the frame with the detector's own view of the object.
    /// On: only frames where both objects have a detector view keep them apart.
    pub recoveries_share_frames: bool,
    /// Points of a fused object that its views' boxes contradict are dropped before its
    /// box is fitted ([`crate::carve`]; `min_share` 0 = off).
    pub carve: CarveParams,
    /// Two same-label objects whose fitted boxes overlap by at least this fraction of the
    /// smaller footprint (and by half the smaller height) become one, even when a key frame
    /// saw both: no two real chairs stand on one patch of floor, while a frame's second
    /// mask of one object (a seat cushion, a part cut off by a nearer object) and a view
    /// placed a few centimetres off leave such pairs. Before session 9 every same-label
    /// pair of the 20 evaluation layouts' demo memories that overlapped this much was one
    /// object split in two (0.79-0.99), and the distinct pairs overlapped 0.2 at most.
    /// 0 = off.
    pub footprint_merge: f64,
}

impl Default for FusionParams {
    fn default() -> Self {
        Self {
            min_overlap: 0.2,
            min_extent_m: 0.05,
            merge_margin_m: 0.3,
            box_trim: 0.02,
            box_bottom_trim: 0.005,
            box_yaw: YawFit::Edges { trim: 0.05 },
            box_body_voxel_m: 0.06,
            snap_to_floor_m: 0.35,
            trim: 0.05,
            min_points: 10,
            max_points: 5000,
            max_points_per_view: 3000,
            up: UpSource::Auto,
            floor: FloorParams::default(),
            room: RoomParams::default(),
            min_views: 2,
            copy_fraction: 0.75,
            copy_cell_m: 0.06,
            drop_mostly_recovered: true,
            recoveries_share_frames: false,
            carve: CarveParams::default(),
            footprint_merge: 0.5,
        }
    }
}

/// One fused object.
#[derive(Debug, Clone, PartialEq)]
pub struct FusedObject {
    pub label: String,
    /// Points in the root camera's frame.
    pub points_in_root: Vec<Point3<f64>>,
    /// Box in the levelled memory frame.
    pub bbox: OrientedBox,
    /// Sorted input-video frame indices that saw it.
    pub frames_seen: Vec<u64>,
    pub first_seen_frame: u64,
    /// `(frame index, object position in that frame)` of every detection fused.
    pub members: Vec<(u64, usize)>,
    /// How many of the members came from refinement.
    pub recovered_members: usize,
}

/// The fused scene.
#[derive(Debug, Clone, PartialEq)]
pub struct Fusion {
    pub levelling: Levelling,
    pub objects: Vec<FusedObject>,
    /// Camera centres in the memory frame, for the room extent.
    pub camera_centres: Vec<[f64; 3]>,
    /// The room's footprint in the memory frame, when the depth saw enough structure.
    pub footprint: Option<Footprint>,
}

struct Cluster {
    label: String,
    world: Vec<Point3<f64>>,
    root: Vec<Point3<f64>>,
    lo: [f64; 3],
    hi: [f64; 3],
    frames: BTreeSet<u64>,
    /// Frames with a member the detector found (not a recovery).
    detected_frames: BTreeSet<u64>,
    members: Vec<(u64, usize)>,
    recovered: usize,
}

fn padded_bounds(
    points: &[Point3<f64>],
    trim: f64,
    min_extent: f64,
) -> Option<([f64; 3], [f64; 3])> {
    let (mut lo, mut hi) = trimmed_bounds(points, trim)?;
    for a in 0..3 {
        let grow = (min_extent - (hi[a] - lo[a])).max(0.0) * 0.5;
        lo[a] -= grow;
        hi[a] += grow;
    }
    Some((lo, hi))
}

/// Intersection over the smaller volume of two boxes, each grown by `margin` per side.
fn overlap(a: (&[f64; 3], &[f64; 3]), b: (&[f64; 3], &[f64; 3]), margin: f64) -> f64 {
    let mut inter = 1.0;
    let mut va = 1.0;
    let mut vb = 1.0;
    for i in 0..3 {
        let (a0, a1, b0, b1) = (
            a.0[i] - margin,
            a.1[i] + margin,
            b.0[i] - margin,
            b.1[i] + margin,
        );
        inter *= (a1.min(b1) - a0.max(b0)).max(0.0);
        va *= a1 - a0;
        vb *= b1 - b0;
    }
    let m = f64::min(va, vb);
    if m <= 0.0 {
        0.0
    } else {
        inter / m
    }
}

fn thin(points: Vec<Point3<f64>>, max: usize) -> Vec<Point3<f64>> {
    if points.len() <= max {
        return points;
    }
    let step = points.len().div_ceil(max.max(1));
    points.into_iter().step_by(step).collect()
}

impl Cluster {
    fn refresh(&mut self, p: &FusionParams) {
        if let Some((lo, hi)) = padded_bounds(&self.world, p.trim, p.min_extent_m) {
            self.lo = lo;
            self.hi = hi;
        }
    }

    /// Whether a view in `frame` must not join this object: it has a view there already
    /// (with [`FusionParams::recoveries_share_frames`], only detector views of both count).
    fn kept_apart_by(&self, frame: u64, recovered: bool, p: &FusionParams) -> bool {
        if p.recoveries_share_frames {
            !recovered && self.detected_frames.contains(&frame)
        } else {
            self.frames.contains(&frame)
        }
    }

    /// Whether the two objects share a frame that keeps them apart (as above).
    fn shares_a_frame_with(&self, other: &Cluster, p: &FusionParams) -> bool {
        if p.recoveries_share_frames {
            !self.detected_frames.is_disjoint(&other.detected_frames)
        } else {
            !self.frames.is_disjoint(&other.frames)
        }
    }

    fn absorb(&mut self, other: Cluster, p: &FusionParams) {
        self.world.extend(other.world);
        self.root.extend(other.root);
        self.frames.extend(other.frames);
        self.detected_frames.extend(other.detected_frames);
        self.members.extend(other.members);
        self.recovered += other.recovered;
        self.refresh(p);
    }
}

/// Removes objects with more recovered than detected members (see
/// [`FusionParams::drop_mostly_recovered`]) whose label has another object.
fn drop_mostly_recovered(clusters: &mut Vec<Cluster>) {
    let mostly = |c: &Cluster| 2 * c.recovered > c.members.len();
    let kept_labels: BTreeSet<String> = clusters
        .iter()
        .filter(|c| !mostly(c))
        .map(|c| c.label.clone())
        .collect();
    clusters.retain(|c| !mostly(c) || !kept_labels.contains(&c.label));
}

/// Removes objects the detector saw in fewer than `min_views` key frames when objects of
/// their label it saw in that many exist (see [`FusionParams::min_views`]). Recovered views
/// do not count: refinement places them from the object's own detected views, so they add
/// no evidence that the object exists (a sofa box whose depth mask took the chair in front
/// of it was detected once and recovered once, and counted a third sofa).
fn drop_unconfirmed(clusters: &mut Vec<Cluster>, min_views: usize) {
    let confirmed: BTreeSet<String> = clusters
        .iter()
        .filter(|c| c.detected_frames.len() >= min_views)
        .map(|c| c.label.clone())
        .collect();
    clusters.retain(|c| c.detected_frames.len() >= min_views || !confirmed.contains(&c.label));
}

/// Removes objects whose points mostly lie on an object of another label (see
/// [`FusionParams::copy_fraction`]).
fn drop_label_copies(clusters: &mut Vec<Cluster>, params: &FusionParams) {
    let cell = params.copy_cell_m.max(1e-3);
    let grids: Vec<HashSet<(i64, i64, i64)>> = clusters
        .iter()
        .map(|c| c.world.iter().map(|p| voxel_of(p, cell)).collect())
        .collect();
    let inside = |a: usize, b: usize| {
        let pts = &clusters[a].world;
        let on = pts
            .iter()
            .filter(|p| grids[b].contains(&voxel_of(p, cell)))
            .count();
        on as f64 / pts.len().max(1) as f64
    };
    let mut dropped = vec![false; clusters.len()];
    for a in 0..clusters.len() {
        for b in 0..clusters.len() {
            if a == b || dropped[a] || dropped[b] || clusters[a].label == clusters[b].label {
                continue;
            }
            let (fa, fb) = (inside(a, b), inside(b, a));
            let a_is_copy = fa >= params.copy_fraction
                && fb >= 0.8 * params.copy_fraction
                && (fa > fb || (fa == fb && clusters[a].frames.len() < clusters[b].frames.len()));
            let another_of_label = (0..clusters.len())
                .any(|c| c != a && !dropped[c] && clusters[c].label == clusters[a].label);
            if a_is_copy && another_of_label {
                dropped[a] = true;
            }
        }
    }
    let mut k = 0;
    clusters.retain(|_| {
        k += 1;
        !dropped[k - 1]
    });
}

/// The object's box in the levelled frame (`None` for too few points).
fn fitted_box(c: &Cluster, params: &FusionParams, on_floor: bool) -> Option<OrientedBox> {
    let mut bbox = oriented_box(
        &c.world,
        0.01,
        params.box_trim,
        params.box_bottom_trim,
        params.box_yaw,
        params.box_body_voxel_m,
    )?;
    let bottom = bbox.centre[2] - 0.5 * bbox.size[2];
    if on_floor && bottom < params.snap_to_floor_m {
        // Objects rest on the floor (and nothing is below it); their lowest part is the
        // most often hidden.
        let top = bbox.centre[2] + 0.5 * bbox.size[2];
        bbox.centre[2] = 0.5 * top;
        bbox.size[2] = top;
    }
    Some(bbox)
}

/// The share of the smaller footprint two boxes have in common, when they also share half
/// the smaller height (`None` otherwise); see [`FusionParams::footprint_merge`].
fn footprint_share(a: &OrientedBox, b: &OrientedBox) -> Option<f64> {
    let smaller = a.footprint_area().min(b.footprint_area());
    let lower = a.size[2].min(b.size[2]);
    (smaller > 0.0 && lower > 0.0 && interval_overlap(a.z_range(), b.z_range()) >= 0.5 * lower)
        .then(|| footprint_overlap_area(a, b) / smaller)
}

/// Merges same-label objects that share a footprint, most-overlapping first, refitting the
/// merged box each time, until no such pair is left.
fn merge_on_one_footprint(
    boxed: &mut Vec<(Cluster, OrientedBox)>,
    params: &FusionParams,
    on_floor: bool,
) {
    loop {
        let mut best: Option<(usize, usize, f64)> = None;
        for i in 0..boxed.len() {
            for j in i + 1..boxed.len() {
                let ((ca, a), (cb, b)) = (&boxed[i], &boxed[j]);
                if ca.label != cb.label {
                    continue;
                }
                let Some(share) = footprint_share(a, b) else {
                    continue;
                };
                if share >= params.footprint_merge && best.is_none_or(|(_, _, s)| share > s) {
                    best = Some((i, j, share));
                }
            }
        }
        let Some((i, j, _)) = best else { break };
        let (other, _) = boxed.swap_remove(j);
        boxed[i].0.absorb(other, params);
        // More points than either part had, so a box fits; the old one stays if not.
        if let Some(b) = fitted_box(&boxed[i].0, params, on_floor) {
            boxed[i].1 = b;
        }
    }
}

/// Fuses the objects of all posed frames. Frames are visited in frame-index order; each
/// detection joins the most-overlapping same-label object that no detection of its own
/// frame is already part of (two chairs side by side in one view stay two chairs); then
/// objects that still overlap are merged until none do.
pub fn fuse_objects(frames: &[FrameObjects], params: &FusionParams) -> Result<Fusion, AlignError> {
    let levelling = estimate_levelling(frames, params.up, &params.floor)?;
    let world_from_root = levelling.world_from_root;
    let mut order: Vec<usize> = (0..frames.len())
        .filter(|&i| frames[i].root_from_camera.is_some())
        .collect();
    order.sort_by_key(|&i| frames[i].index);
    let mut clusters: Vec<Cluster> = Vec::new();
    let mut camera_centres = Vec::new();
    for &fi in &order {
        let f = &frames[fi];
        let Some(root_from_cam) = f.root_from_camera else {
            continue;
        };
        let c = world_from_root * root_from_cam * Point3::origin();
        camera_centres.push([c.x, c.y, c.z]);
        for (oi, o) in f.objects.iter().enumerate() {
            if o.points_in_camera.len() < params.min_points {
                continue;
            }
            let step = o
                .points_in_camera
                .len()
                .div_ceil(params.max_points_per_view.max(1));
            let root: Vec<Point3<f64>> = o
                .points_in_camera
                .iter()
                .step_by(step.max(1))
                .map(|p| root_from_cam * p)
                .collect();
            let world: Vec<Point3<f64>> = root.iter().map(|p| world_from_root * p).collect();
            let Some((lo, hi)) = padded_bounds(&world, params.trim, params.min_extent_m) else {
                continue;
            };
            let recovered = o.recovered_from.is_some();
            let mut best: Option<(usize, f64)> = None;
            for (ci, c) in clusters.iter().enumerate() {
                if c.label != o.label || c.kept_apart_by(f.index, recovered, params) {
                    continue;
                }
                let ov = overlap((&lo, &hi), (&c.lo, &c.hi), params.merge_margin_m);
                if ov >= params.min_overlap && best.is_none_or(|(_, b)| ov > b) {
                    best = Some((ci, ov));
                }
            }
            let single = Cluster {
                label: o.label.clone(),
                world,
                root,
                lo,
                hi,
                frames: BTreeSet::from([f.index]),
                detected_frames: if recovered {
                    BTreeSet::new()
                } else {
                    BTreeSet::from([f.index])
                },
                members: vec![(f.index, oi)],
                recovered: usize::from(recovered),
            };
            match best {
                Some((ci, _)) => clusters[ci].absorb(single, params),
                None => {
                    let mut s = single;
                    s.refresh(params);
                    clusters.push(s);
                }
            }
        }
    }
    // Merge objects that the greedy order left apart.
    loop {
        let mut pair = None;
        'outer: for i in 0..clusters.len() {
            for j in i + 1..clusters.len() {
                let (a, b) = (&clusters[i], &clusters[j]);
                if a.label == b.label
                    && !a.shares_a_frame_with(b, params)
                    && overlap((&a.lo, &a.hi), (&b.lo, &b.hi), params.merge_margin_m)
                        >= params.min_overlap
                {
                    pair = Some((i, j));
                    break 'outer;
                }
            }
        }
        let Some((i, j)) = pair else { break };
        let other = clusters.swap_remove(j);
        clusters[i].absorb(other, params);
    }
    if params.carve.min_share > 0.0 {
        let by_index: std::collections::HashMap<u64, &FrameObjects> =
            frames.iter().map(|f| (f.index, f)).collect();
        for c in &mut clusters {
            let views: Vec<BoxView> = c
                .members
                .iter()
                .filter_map(|&(fi, oi)| {
                    let frame = *by_index.get(&fi)?;
                    Some(BoxView {
                        frame,
                        bbox: frame.objects.get(oi)?.bbox,
                    })
                })
                .collect();
            let keep = carve(&c.root, &views, &params.carve);
            if keep.iter().all(|k| *k) {
                continue;
            }
            let mut flags = keep.iter();
            c.root.retain(|_| flags.next().copied().unwrap_or(true));
            let mut flags = keep.iter();
            c.world.retain(|_| flags.next().copied().unwrap_or(true));
            c.refresh(params);
        }
    }
    if params.copy_fraction > 0.0 {
        drop_label_copies(&mut clusters, params);
    }
    if params.drop_mostly_recovered {
        drop_mostly_recovered(&mut clusters);
    }
    if params.min_views > 1 {
        drop_unconfirmed(&mut clusters, params.min_views);
    }
    let on_floor = levelling.source == "floor_plane";
    let mut boxed: Vec<(Cluster, OrientedBox)> = clusters
        .into_iter()
        .filter_map(|c| {
            let b = fitted_box(&c, params, on_floor)?;
            Some((c, b))
        })
        .collect();
    if params.footprint_merge > 0.0 {
        merge_on_one_footprint(&mut boxed, params, on_floor);
    }
    let mut objects = Vec::new();
    for (c, bbox) in boxed {
        let frames_seen: Vec<u64> = c.frames.iter().copied().collect();
        let first_seen_frame = frames_seen.first().copied().unwrap_or(0);
        let mut members = c.members;
        members.sort_unstable();
        objects.push(FusedObject {
            label: c.label,
            points_in_root: thin(c.root, params.max_points),
            bbox,
            frames_seen,
            first_seen_frame,
            members,
            recovered_members: c.recovered,
        });
    }
    objects.sort_by(|a, b| {
        a.first_seen_frame
            .cmp(&b.first_seen_frame)
            .then_with(|| a.label.cmp(&b.label))
            .then_with(|| a.members.cmp(&b.members))
    });
    let footprint = if params.room.stride_px == 0 {
        None
    } else {
        let points: Vec<Point3<f64>> =
            sample_scene_points(frames, params.room.stride_px, params.room.max_depth_m)
                .into_iter()
                .map(|p| world_from_root * p)
                .collect();
        room_footprint(&points, &params.room)
    };
    Ok(Fusion {
        levelling,
        objects,
        camera_centres,
        footprint,
    })
}

/// Distinct, well-separated colours: golden-ratio hue steps at two brightness levels.
pub fn unique_colours(n: usize) -> Vec<[u8; 3]> {
    let mut out: Vec<[u8; 3]> = Vec::with_capacity(n);
    let mut k = 0usize;
    while out.len() < n {
        let h = (k as f64 * 0.618_033_988_749_895).fract();
        let v = if (k / 7).is_multiple_of(2) { 0.92 } else { 0.7 };
        let s = if (k / 14).is_multiple_of(2) {
            0.75
        } else {
            0.5
        };
        let c = hsv_to_rgb(h, s, v);
        if !out.contains(&c) && c != [0, 0, 0] && c != [255, 255, 255] {
            out.push(c);
        }
        k += 1;
        if k > 16 * n + 1000 {
            // Fall back to a bijective code so colours stay unique for any n.
            let i = out.len() as u32 + 1;
            out.push([(i >> 16) as u8, (i >> 8) as u8, i as u8]);
        }
    }
    out
}

fn hsv_to_rgb(h: f64, s: f64, v: f64) -> [u8; 3] {
    let i = (h * 6.0).floor();
    let f = h * 6.0 - i;
    let (p, q, t) = (v * (1.0 - s), v * (1.0 - f * s), v * (1.0 - (1.0 - f) * s));
    let (r, g, b) = match (i as i64).rem_euclid(6) {
        0 => (v, t, p),
        1 => (q, v, p),
        2 => (p, v, t),
        3 => (p, q, v),
        4 => (t, p, v),
        _ => (v, p, q),
    };
    [
        (r * 255.0).round() as u8,
        (g * 255.0).round() as u8,
        (b * 255.0).round() as u8,
    ]
}

impl Fusion {
    /// The memory: levelled, +z up, one coloured object per fused object. `provenance`
    /// must name what produced it (and say `oracle` when an oracle stage was used).
    pub fn to_memory(&self, root_frame: u64, provenance: &str) -> Memory {
        let colours = unique_colours(self.objects.len());
        let objects: Vec<MemoryObject> = self
            .objects
            .iter()
            .zip(colours)
            .enumerate()
            .map(|(i, (o, colour))| MemoryObject {
                id: i as u32,
                label: o.label.clone(),
                colour,
                bbox: o.bbox,
                point_count: o.points_in_root.len() as u64,
                frames_seen: o.frames_seen.clone(),
                first_seen_frame: Some(o.first_seen_frame),
            })
            .collect();
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        let mut grow = |p: [f64; 3]| {
            for a in 0..3 {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        };
        for o in &self.objects {
            let (s, c) = o.bbox.yaw.sin_cos();
            for (dx, dy) in [(-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0)] {
                let (u, v) = (dx * 0.5 * o.bbox.size[0], dy * 0.5 * o.bbox.size[1]);
                for dz in [-0.5, 0.5] {
                    grow([
                        o.bbox.centre[0] + c * u - s * v,
                        o.bbox.centre[1] + s * u + c * v,
                        o.bbox.centre[2] + dz * o.bbox.size[2],
                    ]);
                }
            }
        }
        for c in &self.camera_centres {
            grow(*c);
        }
        if let Some(f) = &self.footprint {
            let (s, c) = f.yaw.sin_cos();
            for (du, dv) in [(-0.5, -0.5), (-0.5, 0.5), (0.5, -0.5), (0.5, 0.5)] {
                let (u, v) = (du * f.size[0], dv * f.size[1]);
                // The floor (z = 0 in a floor-levelled memory) under the footprint.
                grow([
                    f.centre[0] + c * u - s * v,
                    f.centre[1] + s * u + c * v,
                    0.0,
                ]);
            }
        }
        let room = lo[0].is_finite().then_some(RoomExtent {
            min: lo,
            max: hi,
            floor_area_m2: self
                .footprint
                .map(|f| f.area_m2)
                .or(self.levelling.floor_area_m2),
        });
        Memory {
            version: MEMORY_VERSION,
            provenance: provenance.to_string(),
            root_frame: Some(root_frame),
            up_axis: [0.0, 0.0, 1.0],
            world_from_root_camera: Some(to_mat4(&self.levelling.world_from_root)),
            objects,
            room,
            up_source: Some(self.levelling.source.to_string()),
            unplaced_frames: Vec::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::objects::ObservedObject;
    use nalgebra::Isometry3;

    /// A cluster of `label` from points, seen in `views` frames.
    fn cluster(label: &str, points: Vec<Point3<f64>>, views: u64) -> Cluster {
        Cluster {
            label: label.into(),
            root: points.clone(),
            world: points,
            lo: [0.0; 3],
            hi: [0.0; 3],
            frames: (0..views).collect(),
            detected_frames: (0..views).collect(),
            members: Vec::new(),
            recovered: 0,
        }
    }

    /// Points 2 cm apart on a horizontal rectangle at height `z`.
    fn slab(x0: f64, y0: f64, w: f64, d: f64, z: f64) -> Vec<Point3<f64>> {
        let (nx, ny) = ((w / 0.02) as usize, (d / 0.02) as usize);
        (0..nx * ny)
            .map(|i| Point3::new(x0 + 0.02 * (i % nx) as f64, y0 + 0.02 * (i / nx) as f64, z))
            .collect()
    }

    fn labels(clusters: &[Cluster]) -> Vec<&str> {
        clusters.iter().map(|c| c.label.as_str()).collect()
    }

    #[test]
    fn a_mask_that_took_another_object_is_dropped() {
        let table = slab(0.0, 0.0, 1.0, 0.6, 0.75);
        // The toilet's views segmented the table in front of it: the same surface, 1 cm off.
        let phantom: Vec<Point3<f64>> = table
            .iter()
            .map(|p| p + nalgebra::Vector3::new(0.01, 0.0, 0.0))
            .collect();
        let toilet = slab(2.0, 0.0, 0.4, 0.6, 0.4);
        let mut clusters = vec![
            cluster("table", table, 15),
            cluster("toilet", phantom, 12),
            cluster("toilet", toilet, 7),
        ];
        drop_label_copies(&mut clusters, &FusionParams::default());
        assert_eq!(labels(&clusters), ["table", "toilet"]);
        assert_eq!(clusters[1].frames.len(), 7, "the real toilet stays");
    }

    #[test]
    fn one_sided_containment_and_the_only_object_of_a_label_are_kept() {
        // A table whose mask swallowed the chair under it contains the chair's points, but
        // the chair holds little of the table: both are real.
        let seat = slab(0.3, 0.1, 0.4, 0.4, 0.45);
        let mut table = slab(0.0, 0.0, 1.2, 0.8, 0.75);
        table.extend(seat.iter().copied());
        let mut clusters = vec![
            cluster("table", table.clone(), 10),
            cluster("chair", seat, 8),
        ];
        drop_label_copies(&mut clusters, &FusionParams::default());
        assert_eq!(labels(&clusters), ["table", "chair"]);
        // A copy with no other object of its label is all the memory knows of it.
        let mut clusters = vec![
            cluster("table", table.clone(), 10),
            cluster("toilet", table, 3),
        ];
        drop_label_copies(&mut clusters, &FusionParams::default());
        assert_eq!(labels(&clusters), ["table", "toilet"]);
    }

    #[test]
    fn an_object_made_mostly_of_recoveries_goes_unless_it_is_its_labels_only_one() {
        let mut detected = cluster("table", slab(0.0, 0.0, 1.0, 0.6, 0.75), 4);
        detected.members = vec![(0, 0), (1, 0), (2, 0), (3, 0)];
        detected.recovered = 1;
        let mut sliver = cluster("table", slab(3.0, 0.0, 0.2, 0.1, 0.75), 3);
        sliver.members = vec![(4, 1), (5, 1), (6, 1)];
        sliver.recovered = 2;
        let mut lone = cluster("bed", slab(5.0, 0.0, 1.0, 1.0, 0.5), 2);
        lone.members = vec![(4, 2), (5, 2)];
        lone.recovered = 2;
        let mut clusters = vec![detected, sliver, lone];
        drop_mostly_recovered(&mut clusters);
        assert_eq!(labels(&clusters), ["table", "bed"]);
        assert_eq!(clusters[0].members.len(), 4, "the detected table stays");
    }

    #[test]
    fn a_view_refinement_recovered_does_not_confirm_a_one_view_object() {
        let sofa = |x: f64, detected: u64, recovered: u64| {
            let mut c = cluster("sofa", slab(x, 0.0, 1.0, 0.8, 0.4), detected + recovered);
            c.detected_frames = (0..detected).collect();
            c.recovered = recovered as usize;
            c
        };
        let mut lone = cluster("tv", slab(6.0, 0.0, 1.0, 0.1, 0.9), 2);
        lone.detected_frames = BTreeSet::from([0]);
        lone.recovered = 1;
        let mut clusters = vec![sofa(0.0, 5, 0), sofa(2.0, 2, 3), sofa(4.0, 1, 1), lone];
        drop_unconfirmed(&mut clusters, 2);
        let kept: Vec<(&str, usize)> = clusters
            .iter()
            .map(|c| (c.label.as_str(), c.detected_frames.len()))
            .collect();
        // The sofa detected once and recovered once goes; one detected twice stays however
        // many recoveries it has; the only tv stays.
        assert_eq!(kept, [("sofa", 5), ("sofa", 2), ("tv", 1)]);
    }

    /// Two key frames 0.5 m apart looking down +z at a table top 2 m away; in the second,
    /// refinement also recovered the table 3 cm off (its box sat too far from the
    /// detector's to count as detected).
    fn table_views(recovered_from: Option<u64>) -> (Vec<f32>, Vec<Vec<ObservedObject>>) {
        let depth = vec![2.0f32; 16 * 12];
        let view = |dx: f64, rec: Option<u64>| ObservedObject {
            label: "table".into(),
            score: 1.0,
            bbox: [0.0, 0.0, 8.0, 8.0],
            points_in_camera: slab(-0.4 + dx, -0.3, 0.8, 0.6, 2.0),
            recovered_from: rec,
        };
        let objects = vec![
            vec![view(0.0, None)],
            vec![view(-0.5, None), view(-0.47, recovered_from)],
        ];
        (depth, objects)
    }

    /// Fuses per-frame views; frame `i` has index `10 i` and sits 0.5 m along x per frame.
    fn fuse_views(objects: Vec<Vec<ObservedObject>>, params: &FusionParams) -> Fusion {
        let depth = vec![2.0f32; 16 * 12];
        let frames: Vec<FrameObjects> = objects
            .into_iter()
            .enumerate()
            .map(|(i, objects)| FrameObjects {
                index: i as u64 * 10,
                intrinsics: sm_messages::CameraIntrinsics {
                    fx: 10.0,
                    fy: 10.0,
                    cx: 7.5,
                    cy: 5.5,
                    width: 16,
                    height: 12,
                },
                depth: crate::camera::DepthView::new(16, 12, &depth).expect("depth"),
                root_from_camera: Some(Isometry3::translation(0.5 * i as f64, 0.0, 0.0)),
                objects,
            })
            .collect();
        fuse_objects(&frames, params).expect("fusion")
    }

    fn fused_tables(recovered_from: Option<u64>, share: bool) -> usize {
        let (_, objects) = table_views(recovered_from);
        let params = FusionParams {
            up: UpSource::CameraMean,
            min_views: 1,
            recoveries_share_frames: share,
            // (On, it would drop the recovered half the old rule splits off.)
            drop_mostly_recovered: false,
            // The two views of frame 10 lie on one footprint: this test is about frames.
            footprint_merge: 0.0,
            ..FusionParams::default()
        };
        let fusion = fuse_views(objects, &params);
        fusion.objects.iter().filter(|o| o.label == "table").count()
    }

    /// Points 4 cm apart filling a camera-frame block.
    fn block(lo: [f64; 3], hi: [f64; 3]) -> Vec<Point3<f64>> {
        let n = |a: usize| ((hi[a] - lo[a]) / 0.04).round() as usize + 1;
        let mut out = Vec::new();
        for i in 0..n(0) {
            for j in 0..n(1) {
                for k in 0..n(2) {
                    let t = |a: usize, m: usize| lo[a] + 0.04 * m as f64;
                    out.push(Point3::new(t(0, i), t(1, j), t(2, k)));
                }
            }
        }
        out
    }

    #[test]
    fn a_second_mask_on_one_footprint_merges_and_a_neighbour_does_not() {
        let chair = |lo, hi| ObservedObject {
            label: "chair".into(),
            score: 1.0,
            bbox: [0.0, 0.0, 8.0, 8.0],
            points_in_camera: block(lo, hi),
            recovered_from: None,
        };
        // One frame: two chairs 20 cm apart, and a second mask of the left one's lower half
        // (camera y points down).
        let views = vec![vec![
            chair([-0.6, -0.5, 2.0], [-0.1, 0.5, 2.5]),
            chair([0.1, -0.5, 2.0], [0.6, 0.5, 2.5]),
            chair([-0.6, 0.0, 2.0], [-0.1, 0.5, 2.5]),
        ]];
        let params = |footprint_merge| FusionParams {
            up: UpSource::CameraMean,
            min_views: 1,
            footprint_merge,
            ..FusionParams::default()
        };
        let apart = fuse_views(views.clone(), &params(0.0));
        assert_eq!(apart.objects.len(), 3);
        let merged = fuse_views(views, &params(0.5));
        assert_eq!(merged.objects.len(), 2);
        let mut members: Vec<usize> = merged.objects.iter().map(|o| o.members.len()).collect();
        members.sort_unstable();
        assert_eq!(members, vec![1, 2]);
        // The merged chair keeps the whole chair's height, 1 m.
        let left = merged
            .objects
            .iter()
            .find(|o| o.members.len() == 2)
            .expect("left");
        assert!((left.bbox.size[2] - 1.0).abs() < 0.05, "{:?}", left.bbox);
    }

    #[test]
    fn a_recovered_view_does_not_keep_one_object_apart() {
        // The old rule: the shared frame splits the table in two.
        assert_eq!(fused_tables(Some(0), false), 2);
        assert_eq!(fused_tables(Some(0), true), 1);
        // Two detections of a label in one frame stay two objects either way.
        assert_eq!(fused_tables(None, true), 2);
    }

    #[test]
    fn colours_are_unique() {
        let c = unique_colours(300);
        let set: std::collections::HashSet<_> = c.iter().collect();
        assert_eq!(set.len(), 300);
    }
}
