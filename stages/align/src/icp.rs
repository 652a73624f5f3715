//! Dense refinement of a pairwise transform on the two depth maps (projective
//! point-to-plane ICP).
//!
//! RANSAC fits `b_from_a` to matches inside a few object boxes: points bunched on one
//! object pin its position but leave the rotation loose, and a 3-6 degree tilt moves a
//! room-sized scene by decimetres. The depth maps overlap over walls, floor and furniture
//! far from those boxes; aligning those surfaces fixes the lever arm. The fit starts from
//! the RANSAC transform and only associates points within a shrinking distance of it, so
//! it refines a right transform and cannot jump to a look-alike one.

use nalgebra::{Isometry3, Matrix6, Point3, Translation3, UnitQuaternion, Vector3, Vector6};

use sm_messages::CameraIntrinsics;

use crate::camera::{in_image, project, unproject, DepthView};
use crate::view::{DepthNoise, FrameView};

/// Tuning of [`refine_icp`].
#[derive(Debug, Clone, PartialEq)]
pub struct IcpParams {
    /// Both depth maps are first averaged over cells of this many pixels square (1 = as
    /// they are). Structured-light depth at 4 m is off by a decimetre per pixel; a plane
    /// through 5 x 5 such pixels points anywhere, through 5 x 5 cells it is degrees true.
    pub cell_px: usize,
    /// Stride over frame a's (averaged) depth map.
    pub stride_px: usize,
    /// Association distance per round (metres); one Gauss-Newton step per round, the
    /// last distance repeated until the step is below `converged_step`.
    pub max_distance_m: Vec<f64>,
    /// Extra steps at the last distance.
    pub extra_steps: usize,
    /// Fewer associated points than this (in the last step) is no refinement.
    pub min_points: usize,
    /// A direction of motion is constrained when the fit's standard deviation along it
    /// (from the depth noise model; rotation scaled to metres at a 2 m lever) is below
    /// this; others are not stepped.
    pub max_direction_sigma_m: f64,
    /// More unconstrained directions than this is no refinement (the overlap is one plane).
    pub max_free_directions: usize,
    /// Step size (radians + metres) below which the fit has converged.
    pub converged_step: f64,
    /// The refined transform may move a from the start by at most this (degrees, metres);
    /// a bigger move means the association slid along look-alike surfaces.
    pub max_rotation_deg: f64,
    pub max_translation_m: f64,
    /// Spacing (in averaged cells) of the 5 x 5 patch that gives frame b's surface plane.
    pub normal_offset_px: usize,
    /// The caller keeps the refinement only if the matches' inliers under it are at least
    /// this share of those under the start.
    pub min_match_support: f64,
    /// The caller refuses the pair when a converged refinement keeps fewer than this share
    /// of the matches' inliers (0: never; the matches' transform is kept instead).
    pub refuse_below_support: f64,
}

impl Default for IcpParams {
    fn default() -> Self {
        Self {
            cell_px: 8,
            stride_px: 1,
            max_distance_m: vec![0.5, 0.3, 0.2, 0.12, 0.08, 0.05],
            extra_steps: 10,
            min_points: 400,
            max_direction_sigma_m: 0.02,
            max_free_directions: 3,
            converged_step: 2e-3,
            max_rotation_deg: 8.0,
            max_translation_m: 0.4,
            normal_offset_px: 1,
            min_match_support: 0.7,
            refuse_below_support: 0.0,
        }
    }
}

/// A converged refinement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IcpFit {
    pub b_from_a: Isometry3<f64>,
    /// Points associated in the last step.
    pub points: usize,
    /// Weighted RMS of the point-to-plane residuals in the last step (metres).
    pub rmse_m: f64,
    pub steps: usize,
    /// Directions of motion the surfaces left unconstrained (kept as started).
    pub free_directions: usize,
}

/// Plane of frame b's surface around an integer pixel: centroid and normal (facing the
/// camera) of the depth points on a 5 x 5 grid `off` pixels apart, fitted by PCA so that
/// sensor noise averages out. `None` at the image border, where too few neighbours lie
/// near the pixel's depth (a discontinuity), and where the points are not flat (a wall
/// meeting the ceiling): a normal mixing two planes would pull the fit off both.
fn plane_at(b: &FrameView, x: usize, y: usize, off: usize) -> Option<(Point3<f64>, Vector3<f64>)> {
    const R: usize = 2;
    let (w, h) = (b.depth.width(), b.depth.height());
    let reach = R * off.max(1);
    if x < reach || y < reach || x + reach >= w || y + reach >= h {
        return None;
    }
    let z = b.depth.at(x, y)?;
    let mut pts = [Point3::origin(); (2 * R + 1) * (2 * R + 1)];
    let mut n = 0;
    for dy in 0..=2 * R {
        for dx in 0..=2 * R {
            let (xx, yy) = (x + dx * off - reach, y + dy * off - reach);
            if let Some(zz) = b.depth.at(xx, yy) {
                if (zz - z).abs() <= (0.1 * z).max(0.05) {
                    pts[n] = unproject(&b.intrinsics, xx as f64, yy as f64, zz);
                    n += 1;
                }
            }
        }
    }
    if n < 15 {
        return None;
    }
    let pts = &pts[..n];
    let centroid = Point3::from(pts.iter().map(|p| p.coords).sum::<Vector3<f64>>() / n as f64);
    let cov = pts.iter().fold(nalgebra::Matrix3::zeros(), |m, p| {
        let d = p - centroid;
        m + d * d.transpose()
    });
    let eig = cov.symmetric_eigen();
    let mut order = [0usize, 1, 2];
    order.sort_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]));
    let (thin, mid) = (eig.eigenvalues[order[0]], eig.eigenvalues[order[1]]);
    if mid.is_nan() || mid <= 0.0 || thin > MAX_THICKNESS * mid {
        return None;
    }
    let mut normal: Vector3<f64> = eig.eigenvectors.column(order[0]).into_owned();
    if normal.dot(&centroid.coords) > 0.0 {
        normal = -normal;
    }
    Some((centroid, normal))
}

/// Smallest over middle eigenvalue of a patch's scatter above which it is not a plane
/// (0.1: the points spread across the plane by a third of their spread along it).
const MAX_THICKNESS: f64 = 0.1;

/// One Gauss-Newton step's normal equations over the associated points.
struct Normals {
    jtj: Matrix6<f64>,
    jtr: Vector6<f64>,
    points: usize,
    weighted_sq: f64,
    weight_sum: f64,
}

fn accumulate(
    a: &FrameView,
    b: &FrameView,
    b_from_a: &Isometry3<f64>,
    noise: &DepthNoise,
    params: &IcpParams,
    max_distance: f64,
) -> Normals {
    let s = params.stride_px.max(1);
    let mut acc = Normals {
        jtj: Matrix6::zeros(),
        jtr: Vector6::zeros(),
        points: 0,
        weighted_sq: 0.0,
        weight_sum: 0.0,
    };
    for y in (s / 2..a.depth.height()).step_by(s) {
        for x in (s / 2..a.depth.width()).step_by(s) {
            let Some(z) = a.depth.at(x, y) else {
                continue;
            };
            let q = b_from_a * unproject(&a.intrinsics, x as f64, y as f64, z);
            if q.z <= 0.0 {
                continue;
            }
            let Some(uv) = project(&b.intrinsics, &q) else {
                continue;
            };
            if !in_image(&b.intrinsics, uv) {
                continue;
            }
            let (px, py) = (uv[0].round() as usize, uv[1].round() as usize);
            let Some((p, n)) = plane_at(b, px, py, params.normal_offset_px) else {
                continue;
            };
            if (q - p).norm() > max_distance {
                continue;
            }
            let r = n.dot(&(q - p));
            let sigma2 = noise.sigma(z).powi(2) + noise.sigma(p.z).powi(2) + 1e-6;
            let w = 1.0 / sigma2;
            // d(n . (q + w x q + t - p)) / d(w, t) = (q x n, n).
            let qxn = q.coords.cross(&n);
            let j = Vector6::new(qxn.x, qxn.y, qxn.z, n.x, n.y, n.z);
            acc.jtj += w * j * j.transpose();
            acc.jtr += w * r * j;
            acc.points += 1;
            acc.weighted_sq += w * r * r;
            acc.weight_sum += w;
        }
    }
    acc
}

/// Typical distance of indoor depth points from the camera: a rotation of one radian moves
/// them about this far, which puts rotation and translation on one scale.
const LEVER_M: f64 = 2.0;

/// The Gauss-Newton step restricted to the directions the surfaces constrain, and how many
/// directions were left free. A single wall or a corridor leaves some motion unobserved;
/// stepping there would follow noise, so those components keep the start's value
/// (degeneracy-aware ICP: eigen-decompose the noise-weighted normal equations, whose
/// eigenvalues are inverse variances, and solve only where the standard deviation is below
/// `max_sigma`). Rotation is scaled by [`LEVER_M`] first so that all six are metres.
fn constrained_step(
    jtj: &Matrix6<f64>,
    jtr: &Vector6<f64>,
    max_sigma: f64,
) -> Option<(Vector6<f64>, usize)> {
    let d = Vector6::new(1.0 / LEVER_M, 1.0 / LEVER_M, 1.0 / LEVER_M, 1.0, 1.0, 1.0);
    let dm = Matrix6::from_diagonal(&d);
    let scaled = dm * jtj * dm;
    let g = dm * jtr;
    let eig = scaled.symmetric_eigen();
    let hi = eig.eigenvalues.iter().copied().fold(0.0f64, f64::max);
    if !(hi.is_finite() && hi > 0.0) {
        return None;
    }
    let mut y = Vector6::zeros();
    let mut free = 0;
    for k in 0..6 {
        let l = eig.eigenvalues[k];
        if l > 0.0 && l.sqrt().recip() <= max_sigma {
            let v = eig.eigenvectors.column(k);
            y -= v * (v.dot(&g) / l);
        } else {
            free += 1;
        }
    }
    Some((dm * y, free))
}

/// Depth averaged over `cell` x `cell` pixel blocks, with the intrinsics of the smaller
/// image. A block's value is the mean of its valid pixels within 10 % of their median
/// (so a block straddling a foreground edge takes the side most of it shows); blocks
/// less than half valid are holes.
pub fn block_depth(view: &FrameView, cell: usize) -> (CameraIntrinsics, Vec<f32>) {
    let cell = cell.max(1);
    let (w, h) = (view.depth.width() / cell, view.depth.height() / cell);
    let k = view.intrinsics;
    let c = cell as f64;
    let small = CameraIntrinsics {
        fx: k.fx / c,
        fy: k.fy / c,
        cx: (k.cx + 0.5) / c - 0.5,
        cy: (k.cy + 0.5) / c - 0.5,
        width: w as u32,
        height: h as u32,
    };
    let mut out = vec![0f32; w * h];
    let mut vals: Vec<f64> = Vec::with_capacity(cell * cell);
    for by in 0..h {
        for bx in 0..w {
            vals.clear();
            for y in by * cell..(by + 1) * cell {
                for x in bx * cell..(bx + 1) * cell {
                    if let Some(z) = view.depth.at(x, y) {
                        vals.push(z);
                    }
                }
            }
            if 2 * vals.len() < cell * cell {
                continue;
            }
            vals.sort_by(f64::total_cmp);
            let med = vals[vals.len() / 2];
            let (sum, n) = vals
                .iter()
                .filter(|&&z| (z - med).abs() <= 0.1 * med)
                .fold((0.0, 0usize), |(s, n), &z| (s + z, n + 1));
            if n > 0 {
                out[by * w + bx] = (sum / n as f64) as f32;
            }
        }
    }
    (small, out)
}

/// Refines `b_from_a` so that frame a's depth points lie on frame b's surfaces, in the
/// directions those surfaces constrain. Refused ([`IcpRefusal`]) when the overlap is too small, more than
/// `max_free_directions` are unconstrained, the fit does not converge, or it moved
/// further than a refinement may.
pub fn refine_icp(
    a: &FrameView,
    b: &FrameView,
    b_from_a: Isometry3<f64>,
    noise: &DepthNoise,
    params: &IcpParams,
) -> Result<IcpFit, IcpRefusal> {
    if params.cell_px <= 1 {
        return refine_on(a, b, b_from_a, noise, params);
    }
    let (ka, da) = block_depth(a, params.cell_px);
    let (kb, db) = block_depth(b, params.cell_px);
    // The only way the averaged map is not a valid view is an image smaller than one cell:
    // no cells, so no points.
    fn coarse(k: CameraIntrinsics, d: &[f32]) -> Result<FrameView<'_>, IcpRefusal> {
        Ok(FrameView {
            intrinsics: k,
            depth: DepthView::new(k.width, k.height, d)
                .map_err(|_| IcpRefusal::TooFewPoints { points: 0 })?,
            boxes: &[],
            rgb: None,
            labelled: &[],
        })
    }
    // Averaging n pixels divides their independent noise by sqrt(n).
    let c = params.cell_px as f64;
    let averaged = DepthNoise {
        abs_m: noise.abs_m / c,
        rel: noise.rel / c,
        quad_per_m: noise.quad_per_m / c,
        per_pixel: noise.per_pixel,
    };
    refine_on(
        &coarse(ka, &da)?,
        &coarse(kb, &db)?,
        b_from_a,
        &averaged,
        params,
    )
}

fn refine_on(
    a: &FrameView,
    b: &FrameView,
    b_from_a: Isometry3<f64>,
    noise: &DepthNoise,
    params: &IcpParams,
) -> Result<IcpFit, IcpRefusal> {
    let last = *params.max_distance_m.last().ok_or(IcpRefusal::NoSchedule)?;
    let schedule = params
        .max_distance_m
        .iter()
        .copied()
        .chain(std::iter::repeat_n(last, params.extra_steps));
    let mut t = b_from_a;
    let mut fit = None;
    for (k, d) in schedule.enumerate() {
        let acc = accumulate(a, b, &t, noise, params, d);
        if acc.points < params.min_points.max(6) {
            return Err(IcpRefusal::TooFewPoints { points: acc.points });
        }
        let (delta, free) = constrained_step(&acc.jtj, &acc.jtr, params.max_direction_sigma_m)
            .ok_or(IcpRefusal::Unconstrained { free: 6 })?;
        if free > params.max_free_directions {
            return Err(IcpRefusal::Unconstrained { free });
        }
        let rot = UnitQuaternion::from_scaled_axis(Vector3::new(delta[0], delta[1], delta[2]));
        let step = Isometry3::from_parts(Translation3::new(delta[3], delta[4], delta[5]), rot);
        t = step * t;
        let current = IcpFit {
            b_from_a: t,
            points: acc.points,
            rmse_m: (acc.weighted_sq / acc.weight_sum.max(1e-300)).sqrt(),
            steps: k + 1,
            free_directions: free,
        };
        if k + 1 >= params.max_distance_m.len() && delta.norm() < params.converged_step {
            fit = Some(current);
            break;
        }
        if k + 1 == params.max_distance_m.len() + params.extra_steps {
            return Err(IcpRefusal::NotConverged {
                last_step: delta.norm(),
            });
        }
    }
    let fit = fit.ok_or(IcpRefusal::NoSchedule)?;
    let moved = b_from_a.inverse() * fit.b_from_a;
    let (rotation_deg, translation_m) = (
        moved.rotation.angle().to_degrees(),
        moved.translation.vector.norm(),
    );
    if rotation_deg > params.max_rotation_deg || translation_m > params.max_translation_m {
        return Err(IcpRefusal::MovedTooFar {
            rotation_deg,
            translation_m,
        });
    }
    Ok(fit)
}

/// Why [`refine_icp`] kept the start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum IcpRefusal {
    /// `max_distance_m` is empty.
    NoSchedule,
    /// Too few of a's points landed near b's surfaces.
    TooFewPoints { points: usize },
    /// The overlapping surfaces leave this many directions of motion free.
    Unconstrained { free: usize },
    /// The last step was still this large (radians + metres).
    NotConverged { last_step: f64 },
    /// The fit ended this far from the start.
    MovedTooFar {
        rotation_deg: f64,
        translation_m: f64,
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    const K: CameraIntrinsics = CameraIntrinsics {
        fx: 120.0,
        fy: 120.0,
        cx: 79.5,
        cy: 59.5,
        width: 160,
        height: 120,
    };

    /// Depth of a box room [-3, 3] x [-1.5, 1.5] x [-2, 4] (y down, floor at 1.5) with a
    /// table-sized box on the floor, seen from `world_from_camera`; `walls` false leaves
    /// only the floor.
    fn room_depth(world_from_camera: &Isometry3<f64>, walls: bool) -> Vec<f32> {
        room_depth_seen_by(&K, world_from_camera, walls)
    }

    fn room_depth_seen_by(
        k: &CameraIntrinsics,
        world_from_camera: &Isometry3<f64>,
        walls: bool,
    ) -> Vec<f32> {
        let (lo, hi) = ([-3.0, -1.5, -2.0], [3.0, 1.5, 4.0]);
        let (clo, chi) = ([1.2, 0.7, 0.8], [2.2, 1.5, 1.8]);
        let c = world_from_camera.translation.vector;
        let mut out = Vec::with_capacity((k.width * k.height) as usize);
        for v in 0..k.height {
            for u in 0..k.width {
                let d_cam = Vector3::new(
                    (f64::from(u) - k.cx) / k.fx,
                    (f64::from(v) - k.cy) / k.fy,
                    1.0,
                );
                let d = world_from_camera.rotation * d_cam;
                // Inside the room: nearest exit through a wall.
                let mut t = if walls {
                    (0..3)
                        .filter(|&k| d[k].abs() > 1e-12)
                        .map(|k| ((if d[k] > 0.0 { hi[k] } else { lo[k] }) - c[k]) / d[k])
                        .fold(f64::INFINITY, f64::min)
                } else {
                    // Only a floor (y = 1.5 is down).
                    if d.y > 1e-9 {
                        (1.5 - c.y) / d.y
                    } else {
                        f64::INFINITY
                    }
                };
                if walls {
                    // Slab intersection with the cube.
                    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
                    for k in 0..3 {
                        if d[k].abs() < 1e-12 {
                            if c[k] < clo[k] || c[k] > chi[k] {
                                t1 = -1.0;
                            }
                            continue;
                        }
                        let (a, b) = ((clo[k] - c[k]) / d[k], (chi[k] - c[k]) / d[k]);
                        t0 = t0.max(a.min(b));
                        t1 = t1.min(a.max(b));
                    }
                    if t1 >= t0 && t0 > 0.0 {
                        t = t.min(t0);
                    }
                }
                // Depth is z in the camera, not distance along the ray.
                out.push(if t.is_finite() { t as f32 } else { 0.0 });
            }
        }
        out
    }

    /// A camera at head height near the back of the room, turned by `yaw_deg` and looking
    /// 25 degrees down.
    fn camera(x: f64, yaw_deg: f64) -> Isometry3<f64> {
        let yaw = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), yaw_deg.to_radians());
        let pitch = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), (-10f64).to_radians());
        Isometry3::from_parts(Translation3::new(x, 0.0, -1.0), yaw * pitch)
    }

    fn view(depth: &[f32]) -> FrameView<'_> {
        view_of(K, depth)
    }

    /// A depth-only view (no boxes, pixels or labels: ICP reads none of them).
    fn view_of(k: CameraIntrinsics, depth: &[f32]) -> FrameView<'_> {
        FrameView {
            intrinsics: k,
            depth: DepthView::new(k.width, k.height, depth).unwrap(),
            boxes: &[],
            rgb: None,
            labelled: &[],
        }
    }

    /// The test images are 160 x 120: finer grid and normals than the default's for 640 x 480.
    fn params() -> IcpParams {
        IcpParams {
            cell_px: 1,
            stride_px: 2,
            normal_offset_px: 1,
            ..IcpParams::default()
        }
    }

    fn error(want: &Isometry3<f64>, got: &Isometry3<f64>) -> (f64, f64) {
        let d = want.inverse() * got;
        (d.rotation.angle().to_degrees(), d.translation.vector.norm())
    }

    fn tilt(t: Isometry3<f64>, deg: f64, metres: f64) -> Isometry3<f64> {
        let axis = nalgebra::Unit::new_normalize(Vector3::new(0.3, 1.0, 0.2));
        Isometry3::from_parts(
            Translation3::new(metres, -0.5 * metres, 0.3 * metres),
            UnitQuaternion::from_axis_angle(&axis, deg.to_radians()),
        ) * t
    }

    #[test]
    fn a_tilted_start_converges_to_the_true_transform_in_a_furnished_room() {
        let (wa, wb) = (camera(-0.3, 35.0), camera(0.3, 50.0));
        let (da, db) = (room_depth(&wa, true), room_depth(&wb, true));
        let truth = wb.inverse() * wa;
        let start = tilt(truth, 5.0, 0.12);
        let (r0, t0) = error(&truth, &start);
        assert!(r0 > 4.9 && t0 > 0.1);
        let fit = refine_icp(&view(&da), &view(&db), start, &DepthNoise::EXACT, &params()).unwrap();
        let (r, t) = error(&truth, &fit.b_from_a);
        assert!(r < 0.1 && t < 0.005, "{r} deg, {t} m: {fit:?}");
        assert!(fit.points >= 400 && fit.rmse_m < 0.01, "{fit:?}");
    }

    #[test]
    fn the_true_transform_stays_put() {
        let (wa, wb) = (camera(0.0, 0.0), camera(0.4, 20.0));
        let (da, db) = (room_depth(&wa, true), room_depth(&wb, true));
        let truth = wb.inverse() * wa;
        let fit = refine_icp(&view(&da), &view(&db), truth, &DepthNoise::EXACT, &params()).unwrap();
        let (r, t) = error(&truth, &fit.b_from_a);
        assert!(r < 0.05 && t < 0.002, "{r} deg, {t} m");
    }

    #[test]
    fn a_lone_floor_fixes_height_and_tilt_and_leaves_the_rest_as_started() {
        let (wa, wb) = (camera(0.0, 0.0), camera(0.3, 5.0));
        let (da, db) = (room_depth(&wa, false), room_depth(&wb, false));
        let truth = wb.inverse() * wa;
        // The start is off in every direction: 2-3 degrees about two axes, 6-10 cm.
        let err = Isometry3::from_parts(
            Translation3::new(0.10, 0.06, 0.0),
            UnitQuaternion::from_euler_angles(2f64.to_radians(), 3f64.to_radians(), 0.0),
        );
        let start = err * truth;
        let fit = refine_icp(&view(&da), &view(&db), start, &DepthNoise::EXACT, &params()).unwrap();
        assert_eq!(fit.free_directions, 3, "{fit:?}");
        // What is left maps b's true view to its fitted one: it must keep the floor where it
        // is (normal unturned, no offset along it)...
        let left = fit.b_from_a * truth.inverse();
        let down = wb.rotation.inverse() * Vector3::y();
        let turned = (left.rotation * down).angle(&down).to_degrees();
        assert!(turned < 0.05, "floor normal turned by {turned} deg");
        let lift = left.translation.vector.dot(&down);
        assert!(lift.abs() < 0.002, "floor moved by {lift} m");
        // ...and keep the start's motion along the floor, which the floor cannot see.
        let along =
            |t: &Isometry3<f64>| t.translation.vector - t.translation.vector.dot(&down) * down;
        let spin = |t: &Isometry3<f64>| t.rotation.scaled_axis().dot(&down).to_degrees();
        assert!(
            (along(&left) - along(&err)).norm() < 0.01,
            "{left:?} vs {err:?}"
        );
        assert!(
            (spin(&left) - spin(&err)).abs() < 0.2,
            "{left:?} vs {err:?}"
        );
        assert!(along(&err).norm() > 0.08 && spin(&err).abs() > 1.0);
        // Allowing no free direction refuses the floor outright.
        let strict = IcpParams {
            max_free_directions: 0,
            ..params()
        };
        assert_eq!(
            refine_icp(&view(&da), &view(&db), start, &DepthNoise::EXACT, &strict),
            Err(IcpRefusal::Unconstrained { free: 3 })
        );
    }

    #[test]
    fn blocks_average_noise_away_and_keep_to_one_side_of_an_edge() {
        // 16 x 8 pixels: a wall at 4 m with +-15 cm quantised noise on the left block,
        // a block half at 1 m and half at 3 m on the right.
        let k = CameraIntrinsics {
            fx: 10.0,
            fy: 10.0,
            cx: 7.5,
            cy: 3.5,
            width: 16,
            height: 8,
        };
        let mut d = vec![0f32; 16 * 8];
        for y in 0..8 {
            for x in 0..8 {
                d[y * 16 + x] = 4.0 + if (x + y) % 2 == 0 { 0.15 } else { -0.15 };
            }
            for x in 8..16 {
                d[y * 16 + x] = if x < 13 { 1.0 } else { 3.0 };
            }
        }
        let (small, z) = block_depth(&view_of(k, &d), 8);
        assert_eq!((small.width, small.height), (2, 1));
        assert!((small.fx - 1.25).abs() < 1e-12 && (small.cx - 0.5).abs() < 1e-12);
        assert!((z[0] - 4.0).abs() < 1e-4, "{z:?}");
        // Five of eight columns are at 1 m: the block is the near side, not 1.6 m between.
        assert!((z[1] - 1.0).abs() < 1e-4, "{z:?}");
    }

    #[test]
    fn averaged_cells_refine_a_tilted_start_on_decimetre_noise() {
        let k = CameraIntrinsics {
            fx: 525.0,
            fy: 525.0,
            cx: 319.5,
            cy: 239.5,
            width: 640,
            height: 480,
        };
        let (wa, wb) = (camera(-0.3, 35.0), camera(0.3, 50.0));
        // Noise of a structured-light sensor at these ranges: uniform within +-3 % of z
        // (+-12 cm at 4 m), from a fixed linear congruential sequence.
        let mut seed = 12345u64;
        let mut noisy = |w: &Isometry3<f64>| {
            room_depth_seen_by(&k, w, true)
                .into_iter()
                .map(|z| {
                    seed = seed
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    let u = (seed >> 11) as f64 / (1u64 << 53) as f64;
                    if z > 0.0 {
                        z * (1.0 + 0.06 * (u as f32 - 0.5))
                    } else {
                        z
                    }
                })
                .collect::<Vec<f32>>()
        };
        let (da, db) = (noisy(&wa), noisy(&wb));
        let truth = wb.inverse() * wa;
        let start = tilt(truth, 4.0, 0.10);
        let noise = DepthNoise::STRUCTURED_LIGHT;
        let fit = refine_icp(
            &view_of(k, &da),
            &view_of(k, &db),
            start,
            &noise,
            &IcpParams::default(),
        )
        .unwrap();
        let (r, t) = error(&truth, &fit.b_from_a);
        assert!(r < 0.5 && t < 0.03, "{r} deg, {t} m: {fit:?}");
    }

    #[test]
    fn too_little_overlap_refines_nothing() {
        // Facing opposite walls: nothing of a lands in b's view on a surface near it.
        let (wa, wb) = (camera(0.0, 0.0), camera(0.0, 180.0));
        let (da, db) = (room_depth(&wa, true), room_depth(&wb, true));
        let truth = wb.inverse() * wa;
        let got = refine_icp(&view(&da), &view(&db), truth, &DepthNoise::EXACT, &params());
        assert!(
            matches!(got, Err(IcpRefusal::TooFewPoints { .. })),
            "{got:?}"
        );
    }
}
