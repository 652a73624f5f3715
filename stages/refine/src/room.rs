//! The room's footprint from the structure the key frames' depth saw.
//!
//! A room-size question asks for the floor area of the whole room, but a walk rarely covers
//! it: the camera centres span a fraction of the room and the floor visible between the
//! furniture less still. The walls, however, are in almost every depth map. Their points,
//! levelled, bound the room from outside; for the usual rectangular room the floor area is
//! the smallest rectangle (any orientation about the up axis) that holds them, after
//! trimming the few points seen through an opening or misplaced by depth noise.

use nalgebra::Point3;

use crate::footprint::smallest_trimmed_rectangle;

/// Tuning of [`room_footprint`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoomParams {
    /// Depth pixel stride of the points sampled per key frame (0 = no footprint).
    pub stride_px: usize,
    /// Depth beyond this is not used (far readings are the noisiest).
    pub max_depth_m: f64,
    /// Fraction of points ignored at each end of both rectangle axes.
    pub trim: f64,
    /// Orientation search step about the up axis, degrees.
    pub yaw_step_deg: f64,
    /// When > 0, each wall is moved inward from the trimmed extreme on its side, to the wall
    /// itself, searched within this distance: depth noise and a slightly misaligned view
    /// spread a thin tail outward that the quantile follows (about +10 % of area on the
    /// rendered layouts). The wall is the density peak reached by climbing inward from the
    /// outermost `wall_bin_m` bin whose density is at least `wall_min_density` of the
    /// window's densest bin: the tail is sparse, the wall dense, and a far wall that few key
    /// frames saw is still outermost even when an object's face nearer in is denser (the
    /// densest bin alone, `wall_min_density` = 1, measured a 29.5 m² room 19.3 m²).
    pub wall_window_m: f64,
    pub wall_bin_m: f64,
    pub wall_min_density: f64,
}

impl Default for RoomParams {
    fn default() -> Self {
        Self {
            stride_px: 16,
            max_depth_m: 8.0,
            trim: 0.01,
            yaw_step_deg: 1.0,
            wall_window_m: 1.0,
            wall_bin_m: 0.05,
            wall_min_density: 0.4,
        }
    }
}

/// The smallest trimmed rectangle holding the points, in the levelled frame (z up).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Footprint {
    /// Rotation of the rectangle's first axis from the frame's x axis, radians.
    pub yaw: f64,
    /// Extent along the rectangle's two axes, metres.
    pub size: [f64; 2],
    /// Centre in the frame's x, y.
    pub centre: [f64; 2],
    pub area_m2: f64,
}

/// The footprint of `points` (levelled frame, z up); `None` with fewer than 100 points.
pub fn room_footprint(points: &[Point3<f64>], params: &RoomParams) -> Option<Footprint> {
    if points.len() < 100 || params.yaw_step_deg <= 0.0 {
        return None;
    }
    let xy: Vec<[f64; 2]> = points.iter().map(|p| [p.x, p.y]).collect();
    let (yaw, mut lo, mut hi) = smallest_trimmed_rectangle(&xy, params.trim, params.yaw_step_deg)?;
    let (s, c) = yaw.sin_cos();
    if params.wall_window_m > 0.0 && params.wall_bin_m > 0.0 {
        let u: Vec<f64> = xy.iter().map(|p| c * p[0] + s * p[1]).collect();
        let v: Vec<f64> = xy.iter().map(|p| -s * p[0] + c * p[1]).collect();
        for (axis, values) in [(0, &u), (1, &v)] {
            let (qlo, qhi, w) = (lo[axis], hi[axis], params.wall_window_m);
            // Distances inward from each trimmed extreme.
            let in_lo: Vec<f64> = values
                .iter()
                .map(|&x| x - qlo)
                .filter(|&d| (0.0..=w).contains(&d))
                .collect();
            let in_hi: Vec<f64> = values
                .iter()
                .map(|&x| qhi - x)
                .filter(|&d| (0.0..=w).contains(&d))
                .collect();
            if let Some(d) = wall_depth(&in_lo, w, params.wall_bin_m, params.wall_min_density) {
                lo[axis] = qlo + d;
            }
            if let Some(d) = wall_depth(&in_hi, w, params.wall_bin_m, params.wall_min_density) {
                hi[axis] = qhi - d;
            }
        }
    }
    let area = (hi[0] - lo[0]) * (hi[1] - lo[1]);
    let (mu, mv) = (0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]));
    Some(Footprint {
        yaw,
        size: [hi[0] - lo[0], hi[1] - lo[1]],
        centre: [c * mu - s * mv, s * mu + c * mv],
        area_m2: area,
    })
}

/// How far inward from the trimmed extreme the wall lies, from `inward` (distances in
/// `[0, window]`): the density peak climbed to from the outermost bin at least `min_density`
/// of the densest (bins lightly smoothed). `None` with too few points to judge.
fn wall_depth(inward: &[f64], window: f64, bin: f64, min_density: f64) -> Option<f64> {
    if inward.len() < 50 || bin <= 0.0 {
        return None;
    }
    let bins = ((window / bin).floor() as usize + 1).min(100_000);
    let mut counts = vec![0.0f64; bins];
    for &d in inward {
        counts[((d / bin).floor() as usize).min(bins - 1)] += 1.0;
    }
    let smooth: Vec<f64> = (0..bins)
        .map(|i| {
            let at = |j: Option<usize>| j.and_then(|j| counts.get(j)).copied().unwrap_or(0.0);
            0.25 * (at(i.checked_sub(1)) + 2.0 * counts[i] + at(Some(i + 1)))
        })
        .collect();
    let peak = smooth.iter().copied().fold(0.0, f64::max);
    let mut i = smooth.iter().position(|&c| c >= min_density * peak)?;
    while i + 1 < bins && smooth[i + 1] >= smooth[i] {
        i += 1;
    }
    Some((i as f64 + 0.5) * bin)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points on the walls of a `w x l` room rotated by `yaw`, centred at `(cx, cy)`, with a
    /// few stray points far outside (seen through a door).
    fn walls(w: f64, l: f64, yaw: f64, cx: f64, cy: f64) -> Vec<Point3<f64>> {
        let mut local = Vec::new();
        let n = 200;
        for i in 0..=n {
            let t = i as f64 / n as f64;
            for z in [0.3, 1.2, 2.1] {
                local.push((-w / 2.0 + t * w, -l / 2.0, z));
                local.push((-w / 2.0 + t * w, l / 2.0, z));
                local.push((-w / 2.0, -l / 2.0 + t * l, z));
                local.push((w / 2.0, -l / 2.0 + t * l, z));
            }
        }
        for k in 0..5 {
            local.push((w / 2.0 + 3.0 + k as f64, 0.0, 1.0));
        }
        let (s, c) = f64::sin_cos(yaw);
        local
            .into_iter()
            .map(|(x, y, z)| Point3::new(cx + c * x - s * y, cy + s * x + c * y, z))
            .collect()
    }

    #[test]
    fn a_rotated_room_is_measured_by_its_walls() {
        let pts = walls(6.2, 4.2, 0.5, 1.0, -2.0);
        let f = room_footprint(&pts, &RoomParams::default()).unwrap();
        // The axis-aligned box of these walls would be 2.2 times larger.
        assert!((f.area_m2 - 6.2 * 4.2).abs() < 0.04 * 6.2 * 4.2, "{f:?}");
        let (a, b) = (f.size[0].max(f.size[1]), f.size[0].min(f.size[1]));
        assert!((a - 6.2).abs() < 0.1 && (b - 4.2).abs() < 0.1, "{f:?}");
        assert!((f.centre[0] - 1.0).abs() < 0.05 && (f.centre[1] + 2.0).abs() < 0.05);
        // The rectangle's axis is the room's, modulo a quarter turn.
        let d = (f.yaw - 0.5).rem_euclid(std::f64::consts::FRAC_PI_2);
        assert!(
            d.min(std::f64::consts::FRAC_PI_2 - d) < 1.5f64.to_radians(),
            "{f:?}"
        );
    }

    #[test]
    fn a_view_off_by_a_few_centimetres_does_not_move_the_walls() {
        let mut pts = walls(5.0, 4.0, 0.0, 0.0, 0.0);
        // One view saw the +x wall 25 cm too far out (a pose error): 30 % of that wall.
        let stray: Vec<Point3<f64>> = pts
            .iter()
            .filter(|p| (p.x - 2.5).abs() < 1e-9)
            .step_by(3)
            .map(|p| Point3::new(p.x + 0.25, p.y, p.z))
            .collect();
        pts.extend(stray);
        let f = room_footprint(&pts, &RoomParams::default()).unwrap();
        let (a, b) = (f.size[0].max(f.size[1]), f.size[0].min(f.size[1]));
        assert!((a - 5.0).abs() < 0.06 && (b - 4.0).abs() < 0.06, "{f:?}");
        // The trimmed extreme alone follows the stray view out.
        let plain = room_footprint(&pts, &QUANTILE_ONLY).unwrap();
        assert!(plain.size[0].max(plain.size[1]) > 5.2, "{plain:?}");
    }

    const QUANTILE_ONLY: RoomParams = RoomParams {
        stride_px: 16,
        max_depth_m: 8.0,
        trim: 0.01,
        yaw_step_deg: 1.0,
        wall_window_m: 0.0,
        wall_bin_m: 0.05,
        wall_min_density: 0.4,
    };

    /// Walls of a `w x l` room whose points are spread along each wall's normal by a depth
    /// noise that grows towards the tail (a few far readings 0.3 m out).
    fn noisy_walls(w: f64, l: f64) -> Vec<Point3<f64>> {
        let mut pts = walls(w, l, 0.0, 0.0, 0.0);
        let mut k = 0u64;
        for p in pts.iter_mut() {
            // Deterministic spread in [-0.1, 0.1] m, plus an outward tail on every 12th point.
            k = k
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let mut d = ((k >> 33) as f64 / (1u64 << 31) as f64 - 0.5) * 0.2;
            if (k >> 40).is_multiple_of(12) {
                d = d.abs() + 0.2;
            }
            if (p.x.abs() - w / 2.0).abs() < 1e-9 {
                p.x += d * p.x.signum();
            } else {
                p.y += d * p.y.signum();
            }
        }
        pts
    }

    #[test]
    fn the_noise_tail_outside_the_walls_is_not_room() {
        let pts = noisy_walls(5.0, 4.0);
        let plain = room_footprint(&pts, &QUANTILE_ONLY).unwrap();
        let f = room_footprint(&pts, &RoomParams::default()).unwrap();
        let truth = 5.0 * 4.0;
        assert!(plain.area_m2 > 1.05 * truth, "{plain:?}");
        assert!((f.area_m2 - truth).abs() < 0.03 * truth, "{f:?}");
    }

    #[test]
    fn a_far_wall_few_views_saw_beats_a_denser_face_in_front_of_it() {
        // The +x wall seen by few frames (every other point), a wardrobe face 0.6 m in front
        // of it twice as dense as that wall.
        let mut pts: Vec<Point3<f64>> = walls(5.0, 4.0, 0.0, 0.0, 0.0)
            .into_iter()
            .enumerate()
            .filter(|(i, p)| (p.x - 2.5).abs() > 1e-9 || i % 8 < 4)
            .map(|(_, p)| p)
            .collect();
        for i in 0..=120 {
            for z in [0.3, 0.8, 1.2, 1.7] {
                pts.push(Point3::new(1.9, -1.2 + 0.02 * i as f64, z));
            }
        }
        let f = room_footprint(&pts, &RoomParams::default()).unwrap();
        let (a, b) = (f.size[0].max(f.size[1]), f.size[0].min(f.size[1]));
        assert!((a - 5.0).abs() < 0.06 && (b - 4.0).abs() < 0.06, "{f:?}");
    }

    #[test]
    fn too_few_points_give_nothing() {
        let pts = vec![Point3::new(0.0, 0.0, 0.0); 10];
        assert!(room_footprint(&pts, &RoomParams::default()).is_none());
    }
}
