//! Per-frame objects as refinement and fusion see them.

use nalgebra::{Isometry3, Point3};
use sm_messages::{CameraIntrinsics, ObjectPointsEntry};

use crate::camera::DepthView;
use crate::error::AlignError;

/// One object segmented (or recovered) in one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct ObservedObject {
    pub label: String,
    pub score: f32,
    /// `[x1, y1, x2, y2]` in pixels.
    pub bbox: [f32; 4],
    /// The object's points in this frame's camera coordinates.
    pub points_in_camera: Vec<Point3<f64>>,
    /// Frame index of the view whose segmentation guided the recovery, when this object was
    /// recovered by refinement rather than detected.
    pub recovered_from: Option<u64>,
}

impl ObservedObject {
    /// Builds an object from an `ObjectPoints` entry and the message's binary xyz triples.
    pub fn from_entry(entry: &ObjectPointsEntry, xyz: &[f32]) -> Result<Self, AlignError> {
        let start = usize::try_from(entry.offset)
            .ok()
            .and_then(|o| o.checked_mul(3))
            .ok_or_else(|| AlignError::InvalidInput("points offset overflows".into()))?;
        let len = usize::try_from(entry.count)
            .ok()
            .and_then(|c| c.checked_mul(3))
            .ok_or_else(|| AlignError::InvalidInput("points count overflows".into()))?;
        let end = start
            .checked_add(len)
            .filter(|&e| e <= xyz.len())
            .ok_or_else(|| {
                AlignError::InvalidInput(format!(
                    "object {} points [{start}, {start}+{len}) beyond {} floats",
                    entry.label,
                    xyz.len()
                ))
            })?;
        let points_in_camera = xyz[start..end]
            .chunks_exact(3)
            .map(|c| Point3::new(f64::from(c[0]), f64::from(c[1]), f64::from(c[2])))
            .filter(|p| p.coords.iter().all(|x| x.is_finite()))
            .collect();
        Ok(Self {
            label: entry.label.clone(),
            score: entry.score,
            bbox: entry.bbox,
            points_in_camera,
            recovered_from: None,
        })
    }
}

/// One key frame with its pose and objects.
#[derive(Debug, Clone)]
pub struct FrameObjects<'a> {
    /// Input-video frame index.
    pub index: u64,
    pub intrinsics: CameraIntrinsics,
    pub depth: DepthView<'a>,
    /// `None` for frames alignment left out; refinement and fusion skip them.
    pub root_from_camera: Option<Isometry3<f64>>,
    pub objects: Vec<ObservedObject>,
}

/// Axis-aligned bounds of points, trimmed by `trim` (fraction per side, per axis) so that a
/// few depth outliers at object edges do not inflate the extent.
pub fn trimmed_bounds(points: &[Point3<f64>], trim: f64) -> Option<([f64; 3], [f64; 3])> {
    if points.is_empty() {
        return None;
    }
    let mut lo = [0.0; 3];
    let mut hi = [0.0; 3];
    for axis in 0..3 {
        let mut v: Vec<f64> = points.iter().map(|p| p[axis]).collect();
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let k = ((n as f64) * trim.clamp(0.0, 0.49)).floor() as usize;
        lo[axis] = v[k.min(n - 1)];
        hi[axis] = v[(n - 1 - k).max(k.min(n - 1))];
    }
    Some((lo, hi))
}

/// The `cell`-metre voxel holding `p` (fusion's copy test and refinement's surface test).
pub fn voxel_of(p: &Point3<f64>, cell: f64) -> (i64, i64, i64) {
    (
        (p.x / cell).floor() as i64,
        (p.y / cell).floor() as i64,
        (p.z / cell).floor() as i64,
    )
}

/// Intersection over the smaller box's area of two pixel boxes; 0 for empty boxes.
pub fn box_overlap_min(a: &[f32; 4], b: &[f32; 4]) -> f64 {
    let area = |r: &[f32; 4]| f64::from((r[2] - r[0]).max(0.0)) * f64::from((r[3] - r[1]).max(0.0));
    let iw = f64::from((a[2].min(b[2]) - a[0].max(b[0])).max(0.0));
    let ih = f64::from((a[3].min(b[3]) - a[1].max(b[1])).max(0.0));
    let m = area(a).min(area(b));
    if m <= 0.0 {
        0.0
    } else {
        iw * ih / m
    }
}
