//! Depth consistency of a pairwise transform: with the right `b_from_a`, frame a's depth
//! points land in frame b on b's observed surface or behind it (occluded); with a wrong one,
//! many land in the free space in front of what b saw. Matches on repeated texture can
//! support a wrong transform with a few dozen inliers; the whole depth maps cannot.

use nalgebra::Isometry3;

use crate::camera::{in_image, project, unproject};
use crate::view::{DepthNoise, FrameView};

/// Counts of one consistency check (both directions added up).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Consistency {
    /// Points that landed inside the other image with a valid depth there.
    pub checked: usize,
    /// Points on the other frame's surface (within the depth tolerance).
    pub agree: usize,
    /// Points in front of the other frame's surface (free-space violations).
    pub violate: usize,
    /// Of the agreeing points, those whose colour both frames have, and those whose
    /// colours match.
    pub colour_checked: usize,
    pub colour_agree: usize,
}

impl Consistency {
    /// `agree / (agree + violate)`; 0 when nothing was comparable.
    pub fn ratio(&self) -> f64 {
        let n = self.agree + self.violate;
        if n == 0 {
            0.0
        } else {
            self.agree as f64 / n as f64
        }
    }

    /// `colour_agree / colour_checked`; 1 when no colour was compared (no pixels given).
    pub fn colour_ratio(&self) -> f64 {
        if self.colour_checked == 0 {
            1.0
        } else {
            self.colour_agree as f64 / self.colour_checked as f64
        }
    }
}

/// Summed absolute RGB difference below which two pixels show the same surface.
const COLOUR_TOLERANCE: u32 = 60;

fn rgb_at(rgb: Option<&[u8]>, width: usize, x: usize, y: usize) -> Option<[u8; 3]> {
    let i = (y * width + x) * 3;
    let px = rgb?.get(i..i + 3)?;
    Some([px[0], px[1], px[2]])
}

fn one_way(
    from: &FrameView,
    to: &FrameView,
    to_from_from: &Isometry3<f64>,
    noise: &DepthNoise,
    stride_px: usize,
) -> Consistency {
    let s = stride_px.max(1);
    let mut c = Consistency::default();
    for y in (s / 2..from.depth.height()).step_by(s) {
        for x in (s / 2..from.depth.width()).step_by(s) {
            let Some(z) = from.depth.at(x, y) else {
                continue;
            };
            let q = to_from_from * unproject(&from.intrinsics, x as f64, y as f64, z);
            if q.z <= 0.0 {
                continue;
            }
            let Some(uv) = project(&to.intrinsics, &q) else {
                continue;
            };
            if !in_image(&to.intrinsics, uv) {
                continue;
            }
            let (px, py) = (uv[0].round() as usize, uv[1].round() as usize);
            // The 3x3 neighbourhood absorbs rounding at depth edges, where one pixel off
            // lands on the background behind a correctly placed foreground point.
            let (w_to, h_to) = (to.depth.width(), to.depth.height());
            let neighbours: Vec<(usize, usize, f64)> = (py.saturating_sub(1)
                ..=(py + 1).min(h_to - 1))
                .flat_map(|ny| {
                    (px.saturating_sub(1)..=(px + 1).min(w_to - 1)).map(move |nx| (nx, ny))
                })
                .filter_map(|(nx, ny)| to.depth.at(nx, ny).map(|z| (nx, ny, z)))
                .collect();
            if to.depth.at(px, py).is_none() || neighbours.is_empty() {
                continue;
            }
            c.checked += 1;
            let tol =
                |zt: f64| 3.0 * (noise.sigma(q.z).powi(2) + noise.sigma(zt).powi(2)).sqrt() + 0.02;
            let on_surface = neighbours
                .iter()
                .any(|(_, _, zt)| (q.z - zt).abs() <= tol(*zt));
            if on_surface {
                c.agree += 1;
                // Colour at the projected pixel itself: the neighbourhood would forgive a
                // wrong transform as readily as rounding.
                if let (Some(p), Some(t)) = (
                    rgb_at(from.rgb, from.depth.width(), x, y),
                    rgb_at(to.rgb, w_to, px, py),
                ) {
                    c.colour_checked += 1;
                    let d: u32 = (0..3).map(|k| u32::from(p[k].abs_diff(t[k]))).sum();
                    if d <= COLOUR_TOLERANCE {
                        c.colour_agree += 1;
                    }
                }
            } else if neighbours.iter().all(|(_, _, zt)| q.z < zt - tol(*zt)) {
                c.violate += 1;
            }
        }
    }
    c
}

/// Objects whose centre the transform puts in view of the other frame (visible, not
/// occluded), and those that land in a same-label box there.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LabelConsistency {
    pub checked: usize,
    pub agree: usize,
}

impl LabelConsistency {
    /// Whether the objects contradict the transform: identical objects in a symmetric room
    /// can carry a wrong transform past the geometric checks, the other objects cannot.
    pub fn contradicts(&self, min_ratio: f64) -> bool {
        self.checked > 0 && (self.agree as f64) < min_ratio * self.checked as f64
    }
}

/// Median valid depth of the central half of a box.
fn box_depth(view: &FrameView, b: &[f32; 4]) -> Option<(f64, f64, f64)> {
    let (cx, cy) = (0.5 * f64::from(b[0] + b[2]), 0.5 * f64::from(b[1] + b[3]));
    let (hw, hh) = (0.25 * f64::from(b[2] - b[0]), 0.25 * f64::from(b[3] - b[1]));
    let mut z: Vec<f64> = Vec::new();
    for i in 0..5 {
        for j in 0..5 {
            let u = cx + hw * (f64::from(i) / 2.0 - 1.0);
            let v = cy + hh * (f64::from(j) / 2.0 - 1.0);
            if u >= 0.0 && v >= 0.0 {
                if let Some(d) = view.depth.at(u.round() as usize, v.round() as usize) {
                    z.push(d);
                }
            }
        }
    }
    z.sort_by(f64::total_cmp);
    z.get(z.len() / 2).map(|&d| (cx, cy, d))
}

fn labels_one_way(
    from: &FrameView,
    to: &FrameView,
    to_from_from: &Isometry3<f64>,
) -> LabelConsistency {
    let mut c = LabelConsistency::default();
    for (b, label) in from.labelled {
        let Some((u, v, z)) = box_depth(from, b) else {
            continue;
        };
        let q = to_from_from * unproject(&from.intrinsics, u, v, z);
        let Some(uv) = project(&to.intrinsics, &q) else {
            continue;
        };
        if q.z <= 0.0 || !in_image(&to.intrinsics, uv) {
            continue;
        }
        let Some(zt) = to.depth.at(uv[0].round() as usize, uv[1].round() as usize) else {
            continue;
        };
        if (zt - q.z).abs() > (0.15 * q.z).max(0.3) {
            continue;
        }
        c.checked += 1;
        let hit = to.labelled.iter().any(|(tb, tl)| {
            let (mx, my) = (0.1 * (tb[2] - tb[0]), 0.1 * (tb[3] - tb[1]));
            tl == label
                && uv[0] >= f64::from(tb[0] - mx)
                && uv[0] <= f64::from(tb[2] + mx)
                && uv[1] >= f64::from(tb[1] - my)
                && uv[1] <= f64::from(tb[3] + my)
        });
        if hit {
            c.agree += 1;
        }
    }
    c
}

/// Both directions of the label check; empty unless both frames carry labelled boxes. A
/// frame without detections (an ordinary frame a bridge passes through, or a key frame the
/// detector found nothing in) says nothing about where labels should land: counting every
/// projected object as a disagreement there would refuse correct transforms.
pub fn label_consistency(
    a: &FrameView,
    b: &FrameView,
    b_from_a: &Isometry3<f64>,
) -> LabelConsistency {
    if a.labelled.is_empty() || b.labelled.is_empty() {
        return LabelConsistency::default();
    }
    let ab = labels_one_way(a, b, b_from_a);
    let ba = labels_one_way(b, a, &b_from_a.inverse());
    LabelConsistency {
        checked: ab.checked + ba.checked,
        agree: ab.agree + ba.agree,
    }
}

/// Both directions of the check on a `stride_px` pixel grid.
pub fn depth_consistency(
    a: &FrameView,
    b: &FrameView,
    b_from_a: &Isometry3<f64>,
    noise: &DepthNoise,
    stride_px: usize,
) -> Consistency {
    let ab = one_way(a, b, b_from_a, noise, stride_px);
    let ba = one_way(b, a, &b_from_a.inverse(), noise, stride_px);
    Consistency {
        checked: ab.checked + ba.checked,
        agree: ab.agree + ba.agree,
        violate: ab.violate + ba.violate,
        colour_checked: ab.colour_checked + ba.colour_checked,
        colour_agree: ab.colour_agree + ba.colour_agree,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::DepthView;
    use nalgebra::{Translation3, UnitQuaternion};
    use sm_messages::CameraIntrinsics;

    const K: CameraIntrinsics = CameraIntrinsics {
        fx: 60.0,
        fy: 60.0,
        cx: 39.5,
        cy: 29.5,
        width: 80,
        height: 60,
    };

    /// Depth of a camera at `x` metres looking down +z at a wall 3 m away with a box
    /// (1 m nearer) in its middle, so that a wrong pose puts points in free space.
    fn scene_depth(cam_x: f64) -> Vec<f32> {
        let mut d = vec![0.0f32; 80 * 60];
        for y in 0..60 {
            for x in 0..80 {
                let ray_x = (x as f64 - K.cx) / K.fx;
                let wall = 3.0;
                let world_x = cam_x + ray_x * 2.0;
                let z = if world_x.abs() < 0.4 && (y as f64 - K.cy).abs() < 12.0 {
                    2.0
                } else {
                    wall
                };
                d[y * 80 + x] = z as f32;
            }
        }
        d
    }

    #[test]
    fn right_transform_agrees_and_wrong_one_violates_free_space() {
        let (da, db) = (scene_depth(0.0), scene_depth(0.3));
        let a = FrameView {
            intrinsics: K,
            depth: DepthView::new(80, 60, &da).unwrap(),
            boxes: &[],
            rgb: None,
            labelled: &[],
        };
        let b = FrameView {
            intrinsics: K,
            depth: DepthView::new(80, 60, &db).unwrap(),
            boxes: &[],
            rgb: None,
            labelled: &[],
        };
        // Camera b sits 0.3 m to the right of a: b_from_a moves points 0.3 m left.
        let right = Isometry3::from_parts(
            Translation3::new(-0.3, 0.0, 0.0),
            UnitQuaternion::identity(),
        );
        let wrong = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, -1.2),
            UnitQuaternion::from_euler_angles(0.0, 0.5, 0.0),
        );
        let noise = DepthNoise::EXACT;
        let good = depth_consistency(&a, &b, &right, &noise, 2);
        let bad = depth_consistency(&a, &b, &wrong, &noise, 2);
        assert!(good.checked > 500, "{good:?}");
        assert!(good.ratio() > 0.9, "{good:?}");
        assert!(bad.ratio() < 0.5, "{bad:?}");
    }

    #[test]
    fn objects_must_land_on_their_label() {
        let (da, db) = (scene_depth(0.0), scene_depth(0.3));
        // The box (x in [-0.4, 0.4] m at 2 m) in each view's pixels.
        let in_a = vec![([27.5, 17.5, 51.5, 41.5], "table".to_string())];
        let in_b_same = vec![([18.5, 17.5, 42.5, 41.5], "table".to_string())];
        let in_b_other = vec![([18.5, 17.5, 42.5, 41.5], "chair".to_string())];
        let view = |d: &'static [f32], labelled: &'static [([f32; 4], String)]| FrameView {
            intrinsics: K,
            depth: DepthView::new(80, 60, d).unwrap(),
            boxes: &[],
            rgb: None,
            labelled,
        };
        let leak = |v: Vec<f32>| -> &'static [f32] { Box::leak(v.into_boxed_slice()) };
        let leak_l = |v: Vec<([f32; 4], String)>| -> &'static [([f32; 4], String)] {
            Box::leak(v.into_boxed_slice())
        };
        let (da, db) = (leak(da), leak(db));
        let a = view(da, leak_l(in_a));
        let right = Isometry3::from_parts(
            Translation3::new(-0.3, 0.0, 0.0),
            UnitQuaternion::identity(),
        );
        let same = label_consistency(&a, &view(db, leak_l(in_b_same)), &right);
        assert_eq!(
            same,
            LabelConsistency {
                checked: 2,
                agree: 2
            }
        );
        assert!(!same.contradicts(0.6));
        let other = label_consistency(&a, &view(db, leak_l(in_b_other)), &right);
        assert_eq!(other.agree, 0);
        assert!(other.contradicts(0.6));
        // Nothing in view: no evidence either way.
        assert!(!LabelConsistency::default().contradicts(0.6));
        // A frame without detections (a bridge's ordinary frame) is not checked at all.
        let unlabelled = label_consistency(&a, &view(db, &[]), &right);
        assert_eq!(unlabelled, LabelConsistency::default());
    }
}
