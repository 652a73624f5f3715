//! Scoring a graph's run on a real walk: a scene directory that has ground-truth poses
//! (`gt/poses.json`) but none of a rendered scene's other truth. Pure functions; the
//! `smrun bench real` verb (`bench_real.rs`) runs the graph and feeds them its files.

use std::ops::Range;

use nalgebra::{Isometry3, Point3, Vector3};
use serde::{Deserialize, Serialize};

/// Consecutive frames whose capture times differ by more than this are in different
/// fragments: a recording cut, not a step of the walk.
pub const FRAGMENT_GAP_S: f64 = 0.5;

/// Frame ranges of the walk's fragments, split where the timestamps jump.
pub fn fragments(timestamps_s: &[f64], max_gap_s: f64) -> Vec<Range<u64>> {
    let mut out = Vec::new();
    let mut start = 0u64;
    for i in 1..timestamps_s.len() {
        if timestamps_s[i] - timestamps_s[i - 1] > max_gap_s {
            out.push(start..i as u64);
            start = i as u64;
        }
    }
    if !timestamps_s.is_empty() {
        out.push(start..timestamps_s.len() as u64);
    }
    out
}

/// Camera-centre error of an estimated trajectory after the best rigid fit (no scale).
#[derive(Debug, Clone)]
pub struct TrajectoryError {
    /// Per frame (ascending), the centre error in metres.
    pub per_frame: Vec<(u64, f64)>,
}

/// Umeyama without scale over the frames both trajectories have (sm-align's
/// `camera_centre_ate`): metric depth fixes the scale, so a scale fit would hide scale
/// errors. `None` with fewer than 3 such frames (a rigid fit of two centres leaves the
/// rotation about their line free).
pub fn trajectory_error(
    est: &[(u64, Isometry3<f64>)],
    gt: &[(u64, Isometry3<f64>)],
) -> Option<TrajectoryError> {
    let ate = sm_align::camera_centre_ate(est, gt).ok()?;
    if ate.matched < 3 {
        return None;
    }
    let gt_by: std::collections::HashMap<u64, &Isometry3<f64>> =
        gt.iter().map(|(i, t)| (*i, t)).collect();
    let mut per_frame: Vec<(u64, f64)> = est
        .iter()
        .filter_map(|(i, e)| {
            let g = gt_by.get(i)?;
            let moved = ate.gt_from_est * Point3::from(e.translation.vector);
            Some((*i, (moved - Point3::from(g.translation.vector)).norm()))
        })
        .collect();
    per_frame.sort_by_key(|p| p.0);
    Some(TrajectoryError { per_frame })
}

/// How the estimated path's scale compares with the truth's: Umeyama's similarity of the
/// camera centres both trajectories have. A metric pipeline should need none, so this is
/// a diagnostic, not the score: `scale` 1.18 says the estimate's steps are 15 % short
/// (depth, intrinsics or the pair estimates are off), and the ATE after it says how much of
/// the rigid ATE that explains.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathScale {
    pub scale: f64,
    pub ate_mean_m: f64,
}

/// [`PathScale`]; `None` with fewer than 3 common frames or all centres at one place.
pub fn path_scale(
    est: &[(u64, Isometry3<f64>)],
    gt: &[(u64, Isometry3<f64>)],
) -> Option<PathScale> {
    let gt_by: std::collections::HashMap<u64, &Isometry3<f64>> =
        gt.iter().map(|(i, t)| (*i, t)).collect();
    let (a, b): (Vec<Point3<f64>>, Vec<Point3<f64>>) = est
        .iter()
        .filter_map(|(i, e)| {
            let g = gt_by.get(i)?;
            Some((
                Point3::from(e.translation.vector),
                Point3::from(g.translation.vector),
            ))
        })
        .unzip();
    let fit = sm_align::kabsch::fit_similarity(&a, &b)?;
    let errors: f64 = a
        .iter()
        .zip(&b)
        .map(|(p, q)| (fit.apply(&p.coords) - q.coords).norm())
        .sum();
    Some(PathScale {
        scale: fit.scale,
        ate_mean_m: errors / a.len() as f64,
    })
}

/// Ground-truth world from the estimate's, fitted to the cameras' full poses: each camera
/// adds its centre and the tips of its three axes at 1 m, so the fit is held by the
/// cameras' orientations as well as their centres. A short walk's centres lie nearly on a
/// line and leave the rotation about it loose (degrees of tilt, tens of centimetres at
/// the objects); where the objects are is what this fit is for. `None` with no common
/// frame.
pub fn pose_fit(
    est: &[(u64, Isometry3<f64>)],
    gt: &[(u64, Isometry3<f64>)],
) -> Option<Isometry3<f64>> {
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for (i, e) in est {
        let Some((_, g)) = gt.iter().find(|(j, _)| j == i) else {
            continue;
        };
        for tip in [Vector3::zeros(), Vector3::x(), Vector3::y(), Vector3::z()] {
            a.push(e * Point3::from(tip));
            b.push(g * Point3::from(tip));
        }
    }
    if a.is_empty() {
        return None;
    }
    sm_align::kabsch::fit_rigid(&a, &b).ok().map(|f| f.b_from_a)
}

/// Mean, median and root mean square of a set of errors (`None` when empty).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ErrorStats {
    pub mean: f64,
    pub median: f64,
    pub rmse: f64,
}

pub fn error_stats(errors: &[f64]) -> Option<ErrorStats> {
    if errors.is_empty() {
        return None;
    }
    let n = errors.len() as f64;
    let mut sorted = errors.to_vec();
    sorted.sort_by(f64::total_cmp);
    let mid = sorted.len() / 2;
    let median = if sorted.len().is_multiple_of(2) {
        0.5 * (sorted[mid - 1] + sorted[mid])
    } else {
        sorted[mid]
    };
    Some(ErrorStats {
        mean: errors.iter().sum::<f64>() / n,
        median,
        rmse: (errors.iter().map(|e| e * e).sum::<f64>() / n).sqrt(),
    })
}

/// A measured object of a real walk's reference file (`objects.json` under
/// `data/real-reference/`), in the reference's levelled frame (z up, floor at z = 0).
#[derive(Debug, Clone, Deserialize)]
pub struct ReferenceObject {
    pub name: String,
    pub label: String,
    /// Other labels a detector may fairly give it (an armchair is a COCO chair or couch).
    #[serde(default)]
    pub also: Vec<String>,
    pub centre: [f64; 3],
    pub size: [f64; 3],
    pub yaw: f64,
    /// Only part of it was seen, so its size is a lower bound.
    #[serde(default)]
    pub partial: bool,
}

impl ReferenceObject {
    fn accepts(&self, label: &str) -> bool {
        self.label == label || self.also.iter().any(|l| l == label)
    }

    /// How far (in the floor plane) a memory object's centre may be from this one's and
    /// still be taken for it: half the footprint's diagonal plus a margin.
    fn reach_m(&self) -> f64 {
        0.5 * self.size[0].hypot(self.size[1]) + REACH_MARGIN_M
    }
}

/// Slack added to a reference object's half diagonal when assigning memory objects to it.
pub const REACH_MARGIN_M: f64 = 0.3;

/// A real walk's reference objects.
#[derive(Debug, Clone, Deserialize)]
pub struct ReferenceFile {
    /// The reference's levelled frame from the ground-truth poses' world.
    pub reference_from_world: [[f64; 4]; 4],
    pub objects: Vec<ReferenceObject>,
}

/// A memory object moved into the reference frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlacedObject {
    pub label: String,
    pub centre: [f64; 3],
    pub size: [f64; 3],
    pub yaw: f64,
}

/// Moves a memory box (a prism about the memory's +z) by `reference_from_memory`: the
/// centre is transformed, the yaw turns with the transform's rotation about z.
pub fn place(
    reference_from_memory: &Isometry3<f64>,
    label: &str,
    centre: [f64; 3],
    size: [f64; 3],
    yaw: f64,
) -> PlacedObject {
    let c = reference_from_memory * Point3::from(centre);
    let axis = reference_from_memory.rotation * Vector3::new(yaw.cos(), yaw.sin(), 0.0);
    PlacedObject {
        label: label.to_string(),
        centre: [c.x, c.y, c.z],
        size,
        yaw: axis.y.atan2(axis.x),
    }
}

/// One reference object against the memory objects assigned to it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReferenceScore {
    pub name: String,
    pub label: String,
    pub partial: bool,
    /// Memory objects assigned to it (one physical object should be exactly one).
    pub found: usize,
    /// The nearest of them.
    pub size: Option<[f64; 3]>,
    pub centre: Option<[f64; 3]>,
    /// (memory's longest side - reference's) / reference's.
    pub longest_side_rel_err: Option<f64>,
    /// Distance between the centres, metres.
    pub centre_err_m: Option<f64>,
    /// Angle between the boxes' axes, degrees, modulo 90 (a box's x and y axes are
    /// interchangeable): 0 to 45.
    pub yaw_err_deg: Option<f64>,
}

/// Smallest angle between two boxes' floor-plane axes, degrees (0 to 45).
pub fn axis_angle_deg(yaw_a: f64, yaw_b: f64) -> f64 {
    let quarter = std::f64::consts::FRAC_PI_2;
    let d = (yaw_a - yaw_b).rem_euclid(quarter);
    d.min(quarter - d).to_degrees()
}

/// Each memory object goes to the nearest reference object (floor-plane distance) that
/// accepts its label and is within reach; then each reference object is scored against
/// the nearest of those it received. Returns the scores and the memory objects that went
/// nowhere although a reference object has their label (candidates for duplicates or
/// false detections).
pub fn score_objects(
    placed: &[PlacedObject],
    reference: &[ReferenceObject],
) -> (Vec<ReferenceScore>, Vec<PlacedObject>) {
    let floor_dist = |a: &[f64; 3], b: &[f64; 3]| (a[0] - b[0]).hypot(a[1] - b[1]);
    let mut assigned: Vec<Vec<&PlacedObject>> = vec![Vec::new(); reference.len()];
    let mut stray = Vec::new();
    for m in placed {
        let best = reference
            .iter()
            .enumerate()
            .filter(|(_, r)| r.accepts(&m.label))
            .map(|(i, r)| (i, floor_dist(&m.centre, &r.centre), r.reach_m()))
            .filter(|(_, d, reach)| d <= reach)
            .min_by(|a, b| a.1.total_cmp(&b.1));
        match best {
            Some((i, _, _)) => assigned[i].push(m),
            None if reference.iter().any(|r| r.accepts(&m.label)) => stray.push(m.clone()),
            None => {}
        }
    }
    let longest = |s: &[f64; 3]| s.iter().copied().fold(0.0, f64::max);
    let scores = reference
        .iter()
        .zip(&assigned)
        .map(|(r, ms)| {
            let nearest = ms.iter().min_by(|a, b| {
                floor_dist(&a.centre, &r.centre).total_cmp(&floor_dist(&b.centre, &r.centre))
            });
            let centre_err =
                nearest.map(|m| (Point3::from(m.centre) - Point3::from(r.centre)).norm());
            ReferenceScore {
                name: r.name.clone(),
                label: r.label.clone(),
                partial: r.partial,
                found: ms.len(),
                size: nearest.map(|m| m.size),
                centre: nearest.map(|m| m.centre),
                longest_side_rel_err: nearest
                    .map(|m| (longest(&m.size) - longest(&r.size)) / longest(&r.size)),
                centre_err_m: centre_err,
                yaw_err_deg: nearest.map(|m| axis_angle_deg(m.yaw, r.yaw)),
            }
        })
        .collect();
    (scores, stray)
}

/// Where the memory's floor (its z = 0 plane) lies in the reference frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FloorAgreement {
    /// Angle between the memory's up and the reference's, degrees.
    pub tilt_deg: f64,
    /// Heights of the memory's floor plane above the reference floor, under the reference
    /// objects' centres: mean and largest magnitude, metres.
    pub height_mean_m: f64,
    pub height_max_abs_m: f64,
}

pub fn floor_agreement(
    reference_from_memory: &Isometry3<f64>,
    at: &[[f64; 3]],
) -> Option<FloorAgreement> {
    let n = reference_from_memory.rotation * Vector3::z();
    if n.z.abs() < 1e-6 || at.is_empty() {
        return None;
    }
    let q = reference_from_memory.translation.vector;
    let heights: Vec<f64> = at
        .iter()
        .map(|c| q.z - (n.x * (c[0] - q.x) + n.y * (c[1] - q.y)) / n.z)
        .collect();
    Some(FloorAgreement {
        tilt_deg: n.z.clamp(-1.0, 1.0).acos().to_degrees(),
        height_mean_m: heights.iter().sum::<f64>() / heights.len() as f64,
        height_max_abs_m: heights.iter().map(|h| h.abs()).fold(0.0, f64::max),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    #[test]
    fn fragments_split_where_the_clock_jumps() {
        let t = [0.0, 0.033, 0.067, 10.0, 10.033];
        assert_eq!(fragments(&t, FRAGMENT_GAP_S), vec![0..3, 3..5]);
        assert_eq!(fragments(&[], FRAGMENT_GAP_S), Vec::<Range<u64>>::new());
    }

    #[test]
    fn path_scale_finds_steps_that_are_too_short() {
        let gt: Vec<(u64, Isometry3<f64>)> = (0..6)
            .map(|i| {
                let f = i as f64;
                (i, Isometry3::translation(f * 0.3, (f * 0.7).sin(), 0.1 * f))
            })
            .collect();
        let moved = Isometry3::translation(0.5, 0.0, -1.0);
        let short: Vec<_> = gt
            .iter()
            .map(|(i, g)| {
                (
                    *i,
                    moved * Isometry3::from_parts((g.translation.vector * 0.8).into(), g.rotation),
                )
            })
            .collect();
        let s = path_scale(&short, &gt).expect("fit");
        assert!((s.scale - 1.25).abs() < 1e-9, "{s:?}");
        assert!(s.ate_mean_m < 1e-9, "{s:?}");
        assert!(path_scale(&short[..2], &gt).is_none());
    }

    #[test]
    fn trajectory_error_is_zero_for_a_rigidly_moved_copy_and_sees_a_displaced_frame() {
        let moved = Isometry3::from_parts(
            Translation3::new(1.0, -2.0, 0.5),
            UnitQuaternion::from_euler_angles(0.1, -0.4, 1.2),
        );
        let gt: Vec<(u64, Isometry3<f64>)> = (0..6)
            .map(|i| {
                let f = i as f64;
                (i, Isometry3::translation(f * 0.3, (f * 0.7).sin(), 0.1 * f))
            })
            .collect();
        let est: Vec<_> = gt.iter().map(|(i, g)| (*i, moved * g)).collect();
        let e = trajectory_error(&est, &gt).unwrap();
        assert!(e.per_frame.iter().all(|(_, d)| *d < 1e-9));
        let mut bad = est.clone();
        bad[2].1 = Isometry3::translation(0.0, 0.0, 0.2) * bad[2].1;
        let e = trajectory_error(&bad, &gt).unwrap();
        let worst = e
            .per_frame
            .iter()
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap();
        assert_eq!(worst.0, 2);
        assert!(trajectory_error(&est[..2], &gt).is_none());
    }

    #[test]
    fn the_pose_fit_recovers_a_transform_from_cameras_on_a_line() {
        let moved = Isometry3::from_parts(
            Translation3::new(0.3, 1.0, -0.2),
            UnitQuaternion::from_euler_angles(0.2, 0.1, -0.7),
        );
        // Centres on one line: only the orientations fix the roll about it.
        let gt: Vec<(u64, Isometry3<f64>)> = (0..4)
            .map(|i| {
                let r = UnitQuaternion::from_euler_angles(0.0, 0.1 * i as f64, 0.0);
                (
                    i,
                    Isometry3::from_parts(Translation3::new(0.1 * i as f64, 0.0, 0.0), r),
                )
            })
            .collect();
        let est: Vec<_> = gt.iter().map(|(i, g)| (*i, moved.inverse() * g)).collect();
        let fit = pose_fit(&est, &gt).unwrap();
        assert!((fit.to_homogeneous() - moved.to_homogeneous()).abs().max() < 1e-9);
        assert!(pose_fit(&est, &[]).is_none());
    }

    #[test]
    fn error_stats_of_four_values() {
        let s = error_stats(&[1.0, 3.0, 2.0, 10.0]).unwrap();
        assert_eq!((s.mean, s.median), (4.0, 2.5));
        assert!((s.rmse - (114.0f64 / 4.0).sqrt()).abs() < 1e-12);
        assert!(error_stats(&[]).is_none());
    }

    fn chair(name: &str, x: f64) -> ReferenceObject {
        ReferenceObject {
            name: name.into(),
            label: "chair".into(),
            also: vec![],
            centre: [x, 0.0, 0.4],
            size: [0.5, 0.5, 0.8],
            yaw: 0.0,
            partial: false,
        }
    }

    fn placed(label: &str, x: f64, size: [f64; 3]) -> PlacedObject {
        PlacedObject {
            label: label.into(),
            centre: [x, 0.0, 0.4],
            size,
            yaw: 0.0,
        }
    }

    #[test]
    fn objects_go_to_the_nearest_reference_in_reach_and_duplicates_are_counted() {
        let refs = [chair("a", 0.0), chair("b", 2.0)];
        let mem = [
            placed("chair", 0.1, [0.5, 0.5, 1.0]),
            placed("chair", 1.9, [0.5, 0.5, 0.8]),
            placed("chair", 2.2, [1.2, 0.5, 0.8]),
            placed("chair", 5.0, [0.5, 0.5, 0.8]),
            placed("tv", 0.0, [0.5, 0.1, 0.3]),
        ];
        let (scores, stray) = score_objects(&mem, &refs);
        assert_eq!((scores[0].found, scores[1].found), (1, 2));
        assert!((scores[0].longest_side_rel_err.unwrap() - 0.25).abs() < 1e-12);
        assert!((scores[0].centre_err_m.unwrap() - 0.1).abs() < 1e-12);
        // b's nearest is the one at 1.9 (exact size), not the oversized one at 2.2.
        assert!(scores[1].longest_side_rel_err.unwrap().abs() < 1e-12);
        assert_eq!(stray.len(), 1);
        assert_eq!(stray[0].centre[0], 5.0);
    }

    #[test]
    fn placing_turns_the_yaw_and_the_floor_agreement_sees_height_and_tilt() {
        let t = Isometry3::from_parts(
            Translation3::new(1.0, 0.0, 0.03),
            UnitQuaternion::from_euler_angles(0.0, 0.0, 0.5),
        );
        let p = place(&t, "chair", [1.0, 0.0, 0.0], [1.0, 1.0, 1.0], 0.2);
        assert!((p.yaw - 0.7).abs() < 1e-12);
        assert!((axis_angle_deg(0.1, 0.1 + std::f64::consts::PI) - 0.0).abs() < 1e-9);
        assert!((axis_angle_deg(0.0, 100f64.to_radians()) - 10.0).abs() < 1e-9);
        assert!((p.centre[0] - (1.0 + 0.5f64.cos())).abs() < 1e-12);
        let f = floor_agreement(&t, &[[0.0, 0.0, 0.0], [3.0, 1.0, 0.0]]).unwrap();
        assert!(f.tilt_deg.abs() < 1e-6);
        assert!((f.height_mean_m - 0.03).abs() < 1e-12);
        let tilted = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 0.0),
            UnitQuaternion::from_euler_angles(0.1, 0.0, 0.0),
        );
        let f = floor_agreement(&tilted, &[[0.0, 1.0, 0.0]]).unwrap();
        assert!((f.tilt_deg - 0.1f64.to_degrees()).abs() < 1e-9);
        assert!((f.height_mean_m - 0.1f64.tan()).abs() < 1e-9);
    }
}
