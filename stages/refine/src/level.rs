//! The scene's up axis and the levelling transform `world_from_root`, so that the top-down
//! memory is level: a floor plane fitted to the depth points when one is found, otherwise the
//! mean of the cameras' up vectors (camera -y).

use std::collections::HashSet;

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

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
    /// A floor needs at least this fraction of the sampled points.
    pub min_fraction: f64,
    /// Only depth up to this range is sampled: far depth is too noisy to fit a plane to.
    pub max_depth_m: f64,
    /// A plane with more than `max_below_fraction` of the points further than
    /// `below_margin_m` beneath it is not the floor.
    pub below_margin_m: f64,
    pub max_below_fraction: f64,
    /// Height histogram bin of the floor search.
    pub bin_m: f64,
    /// The floor is the lowest height peak with at least this share of the largest peak.
    pub floor_peak_fraction: f64,
    /// Plane re-fits after the first peak.
    pub refine_rounds: usize,
}

impl Default for FloorParams {
    fn default() -> Self {
        Self {
            stride_px: 8,
            inlier_m: 0.04,
            max_tilt_deg: 25.0,
            min_fraction: 0.015,
            max_depth_m: 4.0,
            below_margin_m: 0.15,
            max_below_fraction: 0.01,
            bin_m: 0.03,
            floor_peak_fraction: 0.1,
            refine_rounds: 3,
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
    /// `"floor_plane"`, `"lowest_points"` (no floor plane fitted), `"camera_mean"` (no depth
    /// points) or `"given"`.
    pub source: &'static str,
    /// Area of the observed floor (10 cm cells), when a floor was fitted.
    pub floor_area_m2: Option<f64>,
}

/// The cameras' up direction in root coordinates.
///
/// A handheld or robot camera keeps its horizon nearly level while it pitches freely, so
/// each camera's right axis (`+x`) is close to horizontal: the up axis is the direction
/// most perpendicular to all of them (the smallest eigenvector of `Σ x xᵀ`), signed to
/// agree with the cameras' mean `-y`. The plain mean of `-y` is biased by the mean pitch
/// (a walk that looks down at tables tilts it by tens of degrees), so it is only the
/// fallback when the right axes do not span the horizontal plane (a camera that never
/// turns).
pub fn camera_mean_up<'a, I>(root_from_cameras: I) -> Option<Vector3<f64>>
where
    I: IntoIterator<Item = &'a Isometry3<f64>>,
{
    let mut sum_up = Vector3::zeros();
    let mut scatter = Matrix3::zeros();
    for t in root_from_cameras {
        sum_up += t.rotation * Vector3::new(0.0, -1.0, 0.0);
        let x = t.rotation * Vector3::x();
        scatter += x * x.transpose();
    }
    let mean_up = sum_up.try_normalize(1e-9)?;
    let eig = scatter.symmetric_eigen();
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let (smallest, middle) = (eig.eigenvalues[order[0]], eig.eigenvalues[order[1]]);
    // The right axes must turn by more than ~15 degrees for the plane they span to be
    // well defined (middle eigenvalue ≈ n·sin²(spread)).
    let total: f64 = eig.eigenvalues.iter().sum();
    if total <= 0.0 || middle < 0.07 * total || smallest > 0.5 * middle {
        return Some(mean_up);
    }
    let mut up: Vector3<f64> = eig.eigenvectors.column(order[0]).into_owned();
    if up.dot(&mean_up) < 0.0 {
        up = -up;
    }
    up.try_normalize(1e-9)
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

/// Fits the floor: the lowest dense level of the points along the up axis, refined to a
/// least-squares plane.
///
/// Heights along `up_guess` are binned; walls spread over every bin while level surfaces
/// (floor, table tops, beds) make peaks, and the floor is the lowest peak with at least
/// `floor_peak_fraction` of the highest one's mass (nothing stands under it). The peak's
/// points are then fitted by a plane whose normal becomes the new up guess, for
/// `refine_rounds` rounds, so that a guess a few degrees off still finds the floor. Planes
/// tilted more than `max_tilt_deg` from the guess, with too little support, or with many
/// points beneath them are rejected (`None`).
pub fn fit_floor(
    points: &[Point3<f64>],
    up_guess: &Vector3<f64>,
    params: &FloorParams,
) -> Option<Plane> {
    let n = points.len();
    if n < 30 {
        return None;
    }
    let guess = up_guess.try_normalize(1e-9)?;
    let cos_tilt = params.max_tilt_deg.to_radians().cos();
    let mut up = guess;
    let mut offset = floor_peak(points, &up, params)?;
    for round in 0..params.refine_rounds.max(1) {
        // The first band is wider: a guess a few degrees off smears the floor's heights.
        let band = if round == 0 { 2.0 } else { 1.0 } * params.inlier_m;
        let near: Vec<usize> = (0..n)
            .filter(|&i| (up.dot(&points[i].coords) - offset).abs() < band)
            .collect();
        if near.len() < 3 {
            return None;
        }
        let (normal, c) = plane_fit(points, &near)?;
        let normal = if normal.dot(&guess) < 0.0 {
            -normal
        } else {
            normal
        };
        if normal.dot(&guess) < cos_tilt {
            tracing::debug!(
                round,
                tilt_deg = normal.dot(&guess).clamp(-1.0, 1.0).acos().to_degrees(),
                "floor refused: plane tilted past max_tilt_deg from the cameras' up"
            );
            return None;
        }
        up = normal;
        offset = up.dot(&c);
        // Re-find the peak along the refined axis: the first guess may have smeared it.
        offset = floor_peak(points, &up, params).unwrap_or(offset);
    }
    let inliers: Vec<usize> = (0..n)
        .filter(|&i| (up.dot(&points[i].coords) - offset).abs() < params.inlier_m)
        .collect();
    if (inliers.len() as f64) < params.min_fraction * n as f64 {
        tracing::debug!(
            inliers = inliers.len(),
            points = n,
            "floor refused: fewer inliers than min_fraction"
        );
        return None;
    }
    let below = points
        .iter()
        .filter(|p| up.dot(&p.coords) < offset - params.below_margin_m)
        .count();
    if below as f64 > params.max_below_fraction * n as f64 {
        tracing::debug!(
            below,
            points = n,
            "floor refused: more points than max_below_fraction beneath it"
        );
        return None;
    }
    Some(Plane {
        normal: up,
        offset,
        inliers,
    })
}

/// Height (along `up`) of the lowest histogram peak holding at least `floor_peak_fraction`
/// of the largest peak's mass; the peak's height is the mean of its points.
fn floor_peak(points: &[Point3<f64>], up: &Vector3<f64>, params: &FloorParams) -> Option<f64> {
    let heights: Vec<f64> = points.iter().map(|p| up.dot(&p.coords)).collect();
    let lo = heights.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = heights.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !(lo.is_finite() && hi.is_finite()) {
        return None;
    }
    let bin = params.bin_m.max(1e-3);
    let bins = (((hi - lo) / bin).floor() as usize + 1).min(100_000);
    let mut count = vec![0usize; bins];
    for h in &heights {
        count[(((h - lo) / bin) as usize).min(bins - 1)] += 1;
    }
    // Three-bin window sums, so that a plane straddling a bin edge is one peak.
    let window: Vec<usize> = (0..bins)
        .map(|i| count[i.saturating_sub(1)..(i + 2).min(bins)].iter().sum())
        .collect();
    let best = *window.iter().max()?;
    let need = (params.floor_peak_fraction * best as f64)
        .max(params.min_fraction * points.len() as f64)
        .ceil() as usize;
    let peak = (0..bins).find(|&i| {
        window[i] >= need
            && window[i] >= window[i.saturating_sub(1)]
            && window[i] >= window[(i + 1).min(bins - 1)]
    })?;
    let (a, b) = (
        lo + (peak as f64 - 1.5) * bin,
        lo + (peak as f64 + 1.5) * bin,
    );
    let sel: Vec<f64> = heights.into_iter().filter(|h| *h >= a && *h < b).collect();
    (!sel.is_empty()).then(|| sel.iter().sum::<f64>() / sel.len() as f64)
}

/// Least-squares plane of the selected points: `(unit normal, centroid)`.
fn plane_fit(points: &[Point3<f64>], sel: &[usize]) -> Option<(Vector3<f64>, Vector3<f64>)> {
    let c: Vector3<f64> =
        sel.iter().map(|&i| points[i].coords).sum::<Vector3<f64>>() / sel.len() as f64;
    let mut cov = Matrix3::zeros();
    for &i in sel {
        let d = points[i].coords - c;
        cov += d * d.transpose();
    }
    let eig = cov.symmetric_eigen();
    let min_i = (0..3).min_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]))?;
    let normal: Vector3<f64> = eig.eigenvectors.column(min_i).into_owned();
    Some((normal.try_normalize(1e-9)?, c))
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

/// Share of the depth points below the height that becomes z = 0 when no floor plane fits.
pub const LOWEST_QUANTILE: f64 = 0.01;

/// The height (along `up`) below which `quantile` of the points lie (`None` for fewer
/// than 30 points, too few to say where the bottom of the scene is).
pub fn lowest_height(points: &[Point3<f64>], up: &Vector3<f64>, quantile: f64) -> Option<f64> {
    if points.len() < 30 {
        return None;
    }
    let mut h: Vec<f64> = points.iter().map(|p| up.dot(&p.coords)).collect();
    h.sort_by(f64::total_cmp);
    let i = ((quantile.clamp(0.0, 1.0) * (h.len() - 1) as f64).round() as usize).min(h.len() - 1);
    Some(h[i])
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
    if up == UpSource::Auto {
        // No floor plane: objects still stand on z = 0 if the floor was seen at all, so
        // z = 0 goes to the lowest depth points (a low quantile, not the minimum, against
        // stray points); the memory says so in `up_source`.
        let pts = sample_scene_points(frames, params.stride_px, params.max_depth_m);
        if let Some(offset) = lowest_height(&pts, &up_vec, LOWEST_QUANTILE) {
            tracing::info!(
                "no floor plane found: z = 0 at the lowest depth points, up from the cameras"
            );
            return Ok(Levelling {
                world_from_root: levelling_transform(&up_vec, Some(offset))?,
                up_in_root: up_vec,
                source: "lowest_points",
                floor_area_m2: None,
            });
        }
    }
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

    /// One camera at the root looking at a 45° ramp (`y + z = 3` in camera coordinates):
    /// no plane within `max_tilt_deg` of the cameras' up, so no floor.
    #[test]
    fn without_a_floor_plane_z_0_goes_to_the_lowest_points_and_says_so() {
        let (w, h) = (64u32, 48u32);
        let intrinsics = sm_messages::CameraIntrinsics {
            fx: 60.0,
            fy: 60.0,
            cx: 31.5,
            cy: 23.5,
            width: w,
            height: h,
        };
        let depth: Vec<f32> = (0..h)
            .flat_map(|y| {
                let v = (y as f64 - intrinsics.cy) / intrinsics.fy;
                (0..w).map(move |_| (3.0 / (1.0 + v)) as f32)
            })
            .collect();
        let frame = FrameObjects {
            index: 0,
            intrinsics,
            depth: crate::camera::DepthView::new(w, h, &depth).expect("depth"),
            root_from_camera: Some(Isometry3::identity()),
            objects: Vec::new(),
        };
        let params = FloorParams {
            stride_px: 2,
            ..FloorParams::default()
        };
        let l = estimate_levelling(std::slice::from_ref(&frame), UpSource::Auto, &params)
            .expect("levelling");
        assert_eq!(l.source, "lowest_points");
        assert!((l.up_in_root - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-9);
        let pts = sample_scene_points(std::slice::from_ref(&frame), 2, params.max_depth_m);
        let levelled: Vec<Point3<f64>> = pts.iter().map(|p| l.world_from_root * p).collect();
        let z0 = lowest_height(&levelled, &Vector3::z(), LOWEST_QUANTILE).expect("points");
        assert!(z0.abs() < 1e-9, "lowest points at z = {z0}");
    }

    #[test]
    fn the_lowest_height_ignores_a_few_stray_points_below() {
        let up = Vector3::z();
        let mut pts: Vec<Point3<f64>> = (0..200)
            .map(|i| Point3::new(i as f64 * 0.01, 0.0, 0.5 + (i % 10) as f64 * 0.1))
            .collect();
        // One stray point far below: under the 1 % quantile's reach (2 of 201).
        pts.push(Point3::new(0.0, 0.0, -3.0));
        assert_eq!(lowest_height(&pts, &up, LOWEST_QUANTILE), Some(0.5));
        assert_eq!(lowest_height(&pts[..10], &up, LOWEST_QUANTILE), None);
    }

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

#[cfg(test)]
mod floor_tests {
    use super::*;

    fn camera(yaw: f64, pitch: f64) -> Isometry3<f64> {
        // World z up; camera forward (z) horizontal at yaw, then pitched down by `pitch`.
        let level = Rotation3::from_matrix_unchecked(Matrix3::new(
            1.0, 0.0, 0.0, //
            0.0, 0.0, 1.0, //
            0.0, -1.0, 0.0,
        ));
        let r = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw)
            * level
            * Rotation3::from_axis_angle(&Vector3::x_axis(), -pitch);
        Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 1.5),
            UnitQuaternion::from_rotation_matrix(&r),
        )
    }

    #[test]
    fn up_from_level_horizons_ignores_the_mean_pitch() {
        // Every camera looks 35 degrees down: the mean of their -y axes is tilted by 35
        // degrees, the horizon constraint is not.
        let cams: Vec<_> = (0..12)
            .map(|i| camera(i as f64 * 0.5, 35f64.to_radians() + 0.05 * (i % 3) as f64))
            .collect();
        let up = camera_mean_up(&cams).expect("up");
        assert!(up.angle(&Vector3::z()).to_degrees() < 0.5, "up {up:?}");
        // A camera that never turns: the fallback is the mean -y (tilted by the pitch).
        let still: Vec<_> = (0..5).map(|_| camera(0.2, 0.3)).collect();
        let up = camera_mean_up(&still).expect("up");
        assert!((up.angle(&Vector3::z()) - 0.3).abs() < 1e-6);
    }

    /// Floor at z = 0 with a sixth of the points, a large bed top at 0.55 m, walls, noise.
    fn room_points() -> Vec<Point3<f64>> {
        let mut pts = Vec::new();
        let mut k = 0u64;
        let mut noise = || {
            k = k
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((k >> 33) as f64 / (1u64 << 31) as f64 - 0.5) * 0.02
        };
        for i in 0..40 {
            for j in 0..30 {
                pts.push(Point3::new(i as f64 * 0.1, j as f64 * 0.1, noise()));
            }
        }
        for i in 0..60 {
            for j in 0..40 {
                pts.push(Point3::new(
                    0.5 + i as f64 * 0.03,
                    1.5 + j as f64 * 0.04,
                    0.55 + noise(),
                ));
            }
        }
        for i in 0..80 {
            for h in 0..50 {
                pts.push(Point3::new(
                    i as f64 * 0.05,
                    4.0 + noise(),
                    0.05 + h as f64 * 0.05,
                ));
            }
        }
        pts
    }

    #[test]
    fn floor_is_the_lowest_level_not_the_largest() {
        let pts = room_points();
        let guess = (Vector3::z() + Vector3::x() * 0.05).normalize();
        let plane = fit_floor(&pts, &guess, &FloorParams::default()).expect("floor");
        assert!(
            plane.normal.angle(&Vector3::z()).to_degrees() < 1.0,
            "{:?}",
            plane.normal
        );
        assert!(plane.offset.abs() < 0.02, "offset {}", plane.offset);
    }

    #[test]
    fn a_level_with_points_below_is_not_a_floor() {
        // Without the floor the lowest level is the bed top, and the wall goes below it.
        let pts: Vec<_> = room_points()
            .into_iter()
            .filter(|p| p.z > 0.3 || p.y > 3.9)
            .collect();
        let found = fit_floor(&pts, &Vector3::z(), &FloorParams::default());
        assert!(found.as_ref().is_none_or(|p| p.offset < 0.1), "{found:?}");
    }
}
