//! The scene's up axis and the levelling transform `world_from_root`, so that the top-down
//! memory is level: a floor plane fitted to the depth points when one is found, otherwise the
//! mean of the cameras' up vectors (camera -y).

use std::collections::HashSet;

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::camera::unproject;
use crate::error::AlignError;
use crate::objects::FrameObjects;

/// Where the up axis comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum UpSource {
    /// Floor plane near the cameras' mean up, falling back to the mean up.
    Auto,
    /// The mean of the cameras' up vectors.
    CameraMean,
    /// A given up vector in root-camera coordinates.
    Given([f64; 3]),
}

/// Tuning of the floor fit.
#[derive(Debug, Clone, PartialEq)]
pub struct FloorParams {
    /// Depth maps are sampled every this many pixels.
    pub stride_px: usize,
    pub inlier_m: f64,
    /// Planes tilted more than this from the cameras' mean up are not floors.
    pub max_tilt_deg: f64,
    pub iterations: usize,
    /// A floor needs at least this fraction of the sampled points.
    pub min_fraction: f64,
    /// Only depth up to this range is sampled: far depth is too noisy to fit a plane to.
    pub max_depth_m: f64,
    /// A plane with more than `max_below_fraction` of the points further than
    /// `below_margin_m` beneath it is not the floor.
    pub below_margin_m: f64,
    pub max_below_fraction: f64,
    pub seed: u64,
}

impl Default for FloorParams {
    fn default() -> Self {
        Self {
            stride_px: 8,
            inlier_m: 0.04,
            max_tilt_deg: 25.0,
            iterations: 300,
            min_fraction: 0.05,
            max_depth_m: 6.0,
            below_margin_m: 0.15,
            max_below_fraction: 0.1,
            seed: 0x00F1_000A,
        }
    }
}

/// How the memory frame relates to the root camera.
#[derive(Debug, Clone, PartialEq)]
pub struct Levelling {
    /// Memory (world, +z up, z = 0 on the floor when one was found) from root camera.
    pub world_from_root: Isometry3<f64>,
    /// Unit up vector in root-camera coordinates.
    pub up_in_root: Vector3<f64>,
    /// `"floor_plane"`, `"camera_mean"` or `"given"`.
    pub source: &'static str,
    /// Area of the observed floor (10 cm cells), when a floor was fitted.
    pub floor_area_m2: Option<f64>,
}

/// Mean of the cameras' up vectors (`-y` of each camera) in root coordinates.
pub fn camera_mean_up<'a, I>(root_from_cameras: I) -> Option<Vector3<f64>>
where
    I: IntoIterator<Item = &'a Isometry3<f64>>,
{
    let sum: Vector3<f64> = root_from_cameras
        .into_iter()
        .map(|t| t.rotation * Vector3::new(0.0, -1.0, 0.0))
        .sum();
    sum.try_normalize(1e-9)
}

/// Depth points of all posed frames in root coordinates, on a sparse pixel grid.
pub fn sample_scene_points(
    frames: &[FrameObjects],
    stride_px: usize,
    max_depth_m: f64,
) -> Vec<Point3<f64>> {
    let s = stride_px.max(1);
    let mut out = Vec::new();
    for f in frames {
        let Some(root_from_cam) = f.root_from_camera else {
            continue;
        };
        for y in (s / 2..f.depth.height()).step_by(s) {
            for x in (s / 2..f.depth.width()).step_by(s) {
                if let Some(d) = f.depth.at(x, y).filter(|d| *d <= max_depth_m) {
                    out.push(root_from_cam * unproject(&f.intrinsics, x as f64, y as f64, d));
                }
            }
        }
    }
    out
}

/// A plane `normal · p = offset` with its inliers.
#[derive(Debug, Clone, PartialEq)]
pub struct Plane {
    pub normal: Vector3<f64>,
    pub offset: f64,
    pub inliers: Vec<usize>,
}

/// Fits the floor: among planes within `max_tilt_deg` of `up_guess` with enough support, the
/// lowest one that has at least half the best support (tables and ceilings are also level;
/// the floor is the low one with most points under nothing).
pub fn fit_floor(
    points: &[Point3<f64>],
    up_guess: &Vector3<f64>,
    params: &FloorParams,
) -> Option<Plane> {
    let n = points.len();
    if n < 30 {
        return None;
    }
    let cos_tilt = params.max_tilt_deg.to_radians().cos();
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
    let mut hyps: Vec<(usize, f64, Vector3<f64>)> = Vec::new();
    for _ in 0..params.iterations {
        let (i, j, k) = (
            rng.random_range(0..n),
            rng.random_range(0..n),
            rng.random_range(0..n),
        );
        let Some(mut normal) = (points[j] - points[i])
            .cross(&(points[k] - points[i]))
            .try_normalize(1e-9)
        else {
            continue;
        };
        if normal.dot(up_guess) < 0.0 {
            normal = -normal;
        }
        if normal.dot(up_guess) < cos_tilt {
            continue;
        }
        let offset = normal.dot(&points[i].coords);
        let count = points
            .iter()
            .filter(|p| (normal.dot(&p.coords) - offset).abs() < params.inlier_m)
            .count();
        hyps.push((count, offset, normal));
    }
    let best = hyps.iter().map(|h| h.0).max()?;
    let min_count = ((params.min_fraction * n as f64).ceil() as usize)
        .max(best / 2)
        .max(3);
    let (_, _, normal0) = hyps
        .iter()
        .filter(|h| h.0 >= min_count)
        .min_by(|a, b| a.1.total_cmp(&b.1))?;
    let offset0 = hyps
        .iter()
        .filter(|h| h.0 >= min_count)
        .map(|h| h.1)
        .fold(f64::INFINITY, f64::min);
    let inliers: Vec<usize> = (0..n)
        .filter(|&i| (normal0.dot(&points[i].coords) - offset0).abs() < params.inlier_m)
        .collect();
    // Least-squares refinement of the normal on the inliers.
    let c: Vector3<f64> = inliers
        .iter()
        .map(|&i| points[i].coords)
        .sum::<Vector3<f64>>()
        / inliers.len() as f64;
    let mut cov = Matrix3::zeros();
    for &i in &inliers {
        let d = points[i].coords - c;
        cov += d * d.transpose();
    }
    let eig = cov.symmetric_eigen();
    let (mut min_i, mut min_v) = (0, f64::INFINITY);
    for (i, v) in eig.eigenvalues.iter().enumerate() {
        if *v < min_v {
            min_i = i;
            min_v = *v;
        }
    }
    let mut normal: Vector3<f64> = eig.eigenvectors.column(min_i).into_owned();
    if normal.dot(up_guess) < 0.0 {
        normal = -normal;
    }
    if normal.dot(up_guess) < cos_tilt {
        normal = *normal0;
    }
    let offset = normal.dot(&c);
    let below = points
        .iter()
        .filter(|p| normal.dot(&p.coords) < offset - params.below_margin_m)
        .count();
    if below as f64 > params.max_below_fraction * n as f64 {
        return None;
    }
    let inliers = (0..n)
        .filter(|&i| (normal.dot(&points[i].coords) - offset).abs() < params.inlier_m)
        .collect();
    Some(Plane {
        normal,
        offset,
        inliers,
    })
}

/// `world_from_root` with `up` -> +z, the root camera's forward (levelled) -> +y, its right
/// -> +x, the root camera above the origin and `z = 0` at `floor_offset` when given.
pub fn levelling_transform(
    up: &Vector3<f64>,
    floor_offset: Option<f64>,
) -> Result<Isometry3<f64>, AlignError> {
    let up = up
        .try_normalize(1e-9)
        .ok_or_else(|| AlignError::Degenerate("zero up vector".into()))?;
    let forward = Vector3::z();
    let mut y = forward - up * forward.dot(&up);
    if y.norm() < 1e-6 {
        // Camera looks straight along the up axis: use its -y (image up) as heading.
        let alt = -Vector3::y();
        y = alt - up * alt.dot(&up);
    }
    let y = y
        .try_normalize(1e-9)
        .ok_or_else(|| AlignError::Degenerate("no horizontal heading".into()))?;
    let x = y.cross(&up);
    let r = Matrix3::from_rows(&[x.transpose(), y.transpose(), up.transpose()]);
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    Ok(Isometry3::from_parts(
        Translation3::new(0.0, 0.0, -floor_offset.unwrap_or(0.0)),
        rotation,
    ))
}

/// Estimates the up axis of the scene and the levelling transform.
pub fn estimate_levelling(
    frames: &[FrameObjects],
    up: UpSource,
    params: &FloorParams,
) -> Result<Levelling, AlignError> {
    let poses: Vec<Isometry3<f64>> = frames.iter().filter_map(|f| f.root_from_camera).collect();
    if poses.is_empty() {
        return Err(AlignError::Empty("no posed frames to level".into()));
    }
    let mean_up = camera_mean_up(&poses)
        .ok_or_else(|| AlignError::Degenerate("camera up vectors cancel out".into()))?;
    let (up_vec, source) = match up {
        UpSource::Given(g) => (Vector3::from(g), "given"),
        UpSource::CameraMean => (mean_up, "camera_mean"),
        UpSource::Auto => (mean_up, "camera_mean"),
    };
    if up == UpSource::Auto {
        let pts = sample_scene_points(frames, params.stride_px, params.max_depth_m);
        if let Some(plane) = fit_floor(&pts, &mean_up, params) {
            let world_from_root = levelling_transform(&plane.normal, Some(plane.offset))?;
            let cells: HashSet<(i64, i64)> = plane
                .inliers
                .iter()
                .map(|&i| {
                    let w = world_from_root * pts[i];
                    ((w.x / 0.1).floor() as i64, (w.y / 0.1).floor() as i64)
                })
                .collect();
            return Ok(Levelling {
                world_from_root,
                up_in_root: plane.normal,
                source: "floor_plane",
                floor_area_m2: Some(cells.len() as f64 * 0.01),
            });
        }
    }
    let up_vec = up_vec
        .try_normalize(1e-9)
        .ok_or_else(|| AlignError::InvalidInput("zero up vector".into()))?;
    Ok(Levelling {
        world_from_root: levelling_transform(&up_vec, None)?,
        up_in_root: up_vec,
        source,
        floor_area_m2: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levelling_maps_up_to_z_and_forward_to_y() {
        // Root camera pitched down by 30 degrees: up in camera coordinates is tilted.
        let p = 30f64.to_radians();
        let up = Vector3::new(0.0, -p.cos(), p.sin());
        let t = levelling_transform(&up, Some(-1.5)).expect("levelling");
        assert!((t.rotation * up - Vector3::z()).norm() < 1e-9);
        let fwd = t.rotation * Vector3::z();
        assert!(fwd.x.abs() < 1e-9 && fwd.y > 0.0);
        let right = t.rotation * Vector3::x();
        assert!((right - Vector3::x()).norm() < 1e-9);
        // Camera 1.5 m above the floor (offset -1.5 along up) sits at z = 1.5.
        assert!(((t * Point3::origin()).z - 1.5).abs() < 1e-9);
    }
}
