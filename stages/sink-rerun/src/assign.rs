//! Which fused memory object a per-frame detection cloud belongs to.
//!
//! The memory (sm-memory) keeps fused boxes but not the points, and per-frame
//! `ObjectPoints` know their detection but not the fused object. To draw every object's
//! points in its memory colour the sink matches them here: same label, then the box that
//! contains most of the cloud (slightly inflated, since fusion trims outliers), falling back
//! to the nearest same-label object that the memory says was seen in that frame. A cloud
//! that matches nothing is reported as unassigned, never silently dropped.

use sm_memory::{Memory, MemoryObject, OrientedBox};
use sm_messages::Mat4;

use crate::geometry::transform_point;

/// Relative growth of a box before the inside test.
const BOX_MARGIN_FRACTION: f64 = 0.10;
/// Absolute growth of a box before the inside test, metres per side.
const BOX_MARGIN_M: f64 = 0.05;

/// One detection's points in the root camera frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Cloud {
    /// Key frame that observed it.
    pub frame: u64,
    /// Index of the detection within that frame.
    pub detection: u32,
    /// Detector label.
    pub label: String,
    /// `points_in_root`, metres.
    pub points_in_root: Vec<[f32; 3]>,
}

/// Memory object ids per cloud (same order as the input); `None` = unassigned.
pub fn assign_clouds(clouds: &[Cloud], memory: &Memory) -> Vec<Option<u32>> {
    let world_from_root = memory
        .world_from_root_camera
        .unwrap_or(crate::geometry::IDENTITY);
    clouds
        .iter()
        .map(|cloud| assign_one(cloud, &memory.objects, &world_from_root))
        .collect()
}

fn assign_one(cloud: &Cloud, objects: &[MemoryObject], world_from_root: &Mat4) -> Option<u32> {
    if cloud.points_in_root.is_empty() {
        return None;
    }
    let points_in_world: Vec<[f64; 3]> = cloud
        .points_in_root
        .iter()
        .map(|p| transform_point(world_from_root, [p[0] as f64, p[1] as f64, p[2] as f64]))
        .collect();
    let centroid = centroid(&points_in_world);
    let candidates = objects
        .iter()
        .filter(|o| o.label.eq_ignore_ascii_case(&cloud.label));

    let mut best: Option<(f64, f64, u32)> = None; // (inside fraction, -distance, id)
    let mut nearest_seen: Option<(f64, u32)> = None;
    for object in candidates {
        let inside = points_in_world
            .iter()
            .filter(|p| inside_inflated(&object.bbox, **p))
            .count() as f64
            / points_in_world.len() as f64;
        let distance = dist(centroid, object.bbox.centre);
        if inside > 0.0 {
            let key = (inside, -distance, object.id);
            if best.is_none_or(|b| (key.0, key.1) > (b.0, b.1)) {
                best = Some(key);
            }
        }
        if object.frames_seen.contains(&cloud.frame)
            && nearest_seen.is_none_or(|(d, _)| distance < d)
        {
            nearest_seen = Some((distance, object.id));
        }
    }
    best.map(|b| b.2).or(nearest_seen.map(|n| n.1))
}

/// Point inside the box grown by [`BOX_MARGIN_FRACTION`] and [`BOX_MARGIN_M`].
fn inside_inflated(b: &OrientedBox, p: [f64; 3]) -> bool {
    let d = [p[0] - b.centre[0], p[1] - b.centre[1], p[2] - b.centre[2]];
    let (s, c) = b.yaw.sin_cos();
    let local = [d[0] * c + d[1] * s, -d[0] * s + d[1] * c, d[2]];
    local
        .iter()
        .zip(b.size)
        .all(|(l, size)| l.abs() <= size * (0.5 + BOX_MARGIN_FRACTION) + BOX_MARGIN_M)
}

fn centroid(points: &[[f64; 3]]) -> [f64; 3] {
    let n = points.len().max(1) as f64;
    let mut c = [0.0; 3];
    for p in points {
        for i in 0..3 {
            c[i] += p[i] / n;
        }
    }
    c
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use sm_memory::MEMORY_VERSION;

    fn object(id: u32, label: &str, centre: [f64; 3], yaw: f64, seen: Vec<u64>) -> MemoryObject {
        MemoryObject {
            id,
            label: label.into(),
            colour: [200, 10, 10],
            bbox: OrientedBox {
                centre,
                size: [2.0, 0.4, 1.0],
                yaw,
            },
            point_count: 10,
            frames_seen: seen,
            first_seen_frame: None,
        }
    }

    fn memory(objects: Vec<MemoryObject>, world_from_root: Option<Mat4>) -> Memory {
        Memory {
            version: MEMORY_VERSION,
            provenance: "test".into(),
            root_frame: Some(0),
            up_axis: [0.0, 0.0, 1.0],
            world_from_root_camera: world_from_root,
            objects,
            room: None,
            up_source: None,
            unplaced_frames: Vec::new(),
        }
    }

    fn cloud(frame: u64, label: &str, around: [f32; 3]) -> Cloud {
        let points_in_root = (0..20)
            .map(|i| {
                let o = (i as f32 - 10.0) * 0.01;
                [around[0] + o, around[1] - o, around[2] + o * 0.5]
            })
            .collect();
        Cloud {
            frame,
            detection: 0,
            label: label.into(),
            points_in_root,
        }
    }

    #[test]
    fn picks_the_containing_box_of_the_same_label() {
        let m = memory(
            vec![
                object(1, "chair", [0.0, 0.0, 0.0], 0.0, vec![]),
                object(2, "chair", [5.0, 0.0, 0.0], 0.0, vec![]),
                object(3, "table", [5.0, 0.0, 0.0], 0.0, vec![]),
            ],
            None,
        );
        let clouds = [
            cloud(0, "chair", [5.1, 0.0, 0.0]),
            cloud(0, "table", [4.9, 0.1, 0.0]),
        ];
        assert_eq!(assign_clouds(&clouds, &m), vec![Some(2), Some(3)]);
    }

    #[test]
    fn respects_yaw_and_the_levelling_transform() {
        // A long thin box along world y (yaw 90 degrees) at (0, 3, 0); the root camera is
        // shifted by +3 m along world y, so a cloud at the root origin lies in the box.
        let mut world_from_root = crate::geometry::IDENTITY;
        world_from_root[1][3] = 3.0;
        let m = memory(
            vec![object(
                7,
                "sofa",
                [0.0, 3.0, 0.0],
                std::f64::consts::FRAC_PI_2,
                vec![],
            )],
            Some(world_from_root),
        );
        // 0.8 m along world y is inside a 2 m box rotated onto y, not inside its 0.4 m width.
        assert_eq!(
            assign_clouds(&[cloud(0, "sofa", [0.0, 0.8, 0.0])], &m),
            vec![Some(7)]
        );
        assert_eq!(
            assign_clouds(&[cloud(0, "sofa", [0.8, 0.0, 0.0])], &m),
            vec![None]
        );
    }

    #[test]
    fn falls_back_to_frames_seen_and_otherwise_unassigned() {
        let m = memory(vec![object(4, "bed", [10.0, 0.0, 0.0], 0.0, vec![5])], None);
        assert_eq!(
            assign_clouds(&[cloud(5, "bed", [0.0, 0.0, 0.0])], &m),
            vec![Some(4)]
        );
        assert_eq!(
            assign_clouds(&[cloud(6, "bed", [0.0, 0.0, 0.0])], &m),
            vec![None]
        );
        assert_eq!(
            assign_clouds(&[cloud(5, "lamp", [10.0, 0.0, 0.0])], &m),
            vec![None]
        );
    }
}
