//! Box carving: a fused object's points that its other views' detection boxes contradict.
//!
//! A mask without a learned segmenter (the depth layer in a box) takes the wall or floor
//! pixels at the object's depth next to it, and which pixels those are changes from view to
//! view. Fused, every view's spill joins the object and its box grows (a 0.7 m wide bathtub
//! against a wall measured 1.3 m). The detection boxes are tighter than the masks: a point
//! of the object projects inside the box of every view that saw it, while a spill point
//! seen from another direction projects beside that view's box. So each point is projected
//! into the object's other views, and a point that lands visible but outside the (slightly
//! grown) box in too many of them is dropped.

use nalgebra::Point3;

use crate::camera::{in_image, project};
use crate::objects::FrameObjects;

/// Tuning of [`carve`].
#[derive(Debug, Clone, PartialEq)]
pub struct CarveParams {
    /// A point is kept when at least this share of the views that see it have it inside
    /// their box (0 = no carving).
    pub min_share: f64,
    /// Boxes are grown by this many pixels per side, plus `box_margin_frac` of their size:
    /// the poses are a few centimetres off and the boxes a few pixels loose.
    pub box_margin_px: f32,
    pub box_margin_frac: f32,
    /// A view sees a point unless its depth there is this much nearer (something in front).
    pub occlusion_tolerance_m: f64,
    /// Points seen by fewer views than this (their own included) are kept as they are.
    pub min_views: usize,
    /// When carving would keep less than this share of the points, it keeps them all: so
    /// much disagreement means the poses, not the masks, are off.
    pub min_kept: f64,
}

impl Default for CarveParams {
    fn default() -> Self {
        Self {
            min_share: 0.0,
            box_margin_px: 4.0,
            box_margin_frac: 0.05,
            occlusion_tolerance_m: 0.15,
            min_views: 3,
            min_kept: 0.3,
        }
    }
}

/// One view of an object: the frame and the object's box in it.
#[derive(Debug, Clone, Copy)]
pub struct BoxView<'f, 'a> {
    pub frame: &'f FrameObjects<'a>,
    pub bbox: [f32; 4],
}

/// Per point (given in the root frame), whether the views' boxes keep it.
pub fn carve(points_in_root: &[Point3<f64>], views: &[BoxView], params: &CarveParams) -> Vec<bool> {
    let all = vec![true; points_in_root.len()];
    if params.min_share <= 0.0 || views.len() + 1 < params.min_views.max(1) {
        return all;
    }
    let cameras: Vec<_> = views
        .iter()
        .filter_map(|v| {
            let camera_from_root = v.frame.root_from_camera?.inverse();
            let (w, h) = (v.bbox[2] - v.bbox[0], v.bbox[3] - v.bbox[1]);
            let gx = params.box_margin_px + params.box_margin_frac * w.max(0.0);
            let gy = params.box_margin_px + params.box_margin_frac * h.max(0.0);
            let grown = [
                f64::from(v.bbox[0] - gx),
                f64::from(v.bbox[1] - gy),
                f64::from(v.bbox[2] + gx),
                f64::from(v.bbox[3] + gy),
            ];
            Some((camera_from_root, grown, v.frame))
        })
        .collect();
    let keep: Vec<bool> = points_in_root
        .iter()
        .map(|p| {
            let (mut seen, mut inside) = (0usize, 0usize);
            for (camera_from_root, b, frame) in &cameras {
                let q = camera_from_root * p;
                let Some(uv) = project(&frame.intrinsics, &q) else {
                    continue;
                };
                if !in_image(&frame.intrinsics, uv) {
                    continue;
                }
                let (x, y) = (
                    uv[0].round().max(0.0) as usize,
                    uv[1].round().max(0.0) as usize,
                );
                match frame.depth.at(x, y) {
                    Some(d) if d >= q.z - params.occlusion_tolerance_m => {
                        seen += 1;
                        inside += usize::from(
                            uv[0] >= b[0] && uv[0] <= b[2] && uv[1] >= b[1] && uv[1] <= b[3],
                        );
                    }
                    _ => {}
                }
            }
            seen < params.min_views || inside as f64 >= params.min_share * seen as f64
        })
        .collect();
    let kept = keep.iter().filter(|k| **k).count();
    if (kept as f64) < params.min_kept * points_in_root.len() as f64 {
        all
    } else {
        keep
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::DepthView;
    use crate::objects::ObservedObject;
    use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
    use sm_messages::CameraIntrinsics;

    const K: CameraIntrinsics = CameraIntrinsics {
        fx: 100.0,
        fy: 100.0,
        cx: 79.5,
        cy: 59.5,
        width: 160,
        height: 120,
    };

    /// A camera 3 m from the origin at `yaw_deg` about the vertical (y, down) axis, looking
    /// at the origin.
    fn camera(yaw_deg: f64) -> Isometry3<f64> {
        let yaw = yaw_deg.to_radians();
        let centre = Vector3::new(-3.0 * yaw.sin(), 0.0, -3.0 * yaw.cos());
        Isometry3::from_parts(
            Translation3::from(centre),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), yaw),
        )
    }

    /// The box a camera sees around a 0.6 m cube at the origin.
    fn cube_box(root_from_camera: &Isometry3<f64>) -> [f32; 4] {
        let mut b = [f32::MAX, f32::MAX, f32::MIN, f32::MIN];
        for i in 0..8 {
            let c = Point3::new(
                if i & 1 == 0 { -0.3 } else { 0.3 },
                if i & 2 == 0 { -0.3 } else { 0.3 },
                if i & 4 == 0 { -0.3 } else { 0.3 },
            );
            let uv = project(&K, &(root_from_camera.inverse() * c)).expect("in front");
            b = [
                b[0].min(uv[0] as f32),
                b[1].min(uv[1] as f32),
                b[2].max(uv[0] as f32),
                b[3].max(uv[1] as f32),
            ];
        }
        b
    }

    #[test]
    fn a_spill_beside_the_object_is_carved_and_the_object_kept() {
        // Depth far behind everything: nothing occludes the points.
        let depth = vec![10.0f32; 160 * 120];
        let poses: Vec<Isometry3<f64>> = [-40.0, -15.0, 0.0, 20.0, 45.0]
            .iter()
            .map(|&y| camera(y))
            .collect();
        let frames: Vec<FrameObjects> = poses
            .iter()
            .enumerate()
            .map(|(i, p)| FrameObjects {
                index: i as u64,
                intrinsics: K,
                depth: DepthView::new(160, 120, &depth).expect("depth"),
                root_from_camera: Some(*p),
                objects: vec![ObservedObject {
                    label: "cube".into(),
                    score: 1.0,
                    bbox: cube_box(p),
                    points_in_camera: Vec::new(),
                    recovered_from: None,
                }],
            })
            .collect();
        let views: Vec<BoxView> = frames
            .iter()
            .map(|f| BoxView {
                frame: f,
                bbox: f.objects[0].bbox,
            })
            .collect();
        // Points on the cube, and a strip of "wall" 0.5 m to its side that a mask took.
        let mut points: Vec<Point3<f64>> = (0..100)
            .map(|k| {
                let t = k as f64 / 100.0;
                Point3::new(0.6 * t - 0.3, 0.5 * (t * 7.0).sin() * 0.5, 0.29)
            })
            .collect();
        let spill: Vec<Point3<f64>> = (0..20)
            .map(|k| Point3::new(0.8, 0.01 * k as f64 - 0.1, 0.3))
            .collect();
        points.extend(&spill);
        let params = CarveParams {
            min_share: 0.5,
            ..CarveParams::default()
        };
        let keep = carve(&points, &views, &params);
        assert_eq!(keep[..100].iter().filter(|k| **k).count(), 100);
        assert_eq!(keep[100..].iter().filter(|k| **k).count(), 0);
        // Off: everything stays.
        let off = carve(&points, &views, &CarveParams::default());
        assert!(off.iter().all(|k| *k));
    }
}
