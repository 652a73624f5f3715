//! Handheld-like camera walks through a room.
//!
//! The walk visits a viewpoint in front of every object (in order around the room), turns
//! to look at it and pans across it, walks between viewpoints on a free-space grid (A*),
//! glances at bare walls now and then (frames with no object, as real video has), and at the
//! end comes back to where it started (a revisit: temporally distant, visually similar).
//! Heading changes are rate-limited and everything is low-pass filtered; small
//! seeded sinusoidal jitter gives the hand-held look. The eye height stays in 1.2–1.7 m.

use std::cmp::Ordering;
use std::collections::BinaryHeap;
use std::f64::consts::PI;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::format::Camera;
use crate::layout::SceneModel;
use crate::math::{wrap_angle, Rigid};
use crate::raster::{rasterise, Face, Raster};

/// Grid cell size for path planning, metres.
const CELL: f64 = 0.1;
/// Walking step per frame bounds, metres.
const MIN_STEP: f64 = 0.01;
const MAX_STEP: f64 = 0.3;

/// Camera pose per frame and the parameters that produced it.
#[derive(Debug, Clone)]
pub struct Walk {
    pub world_from_camera: Vec<Rigid>,
    /// Frames in which the camera deliberately looks at a bare wall.
    pub wall_glances: usize,
    /// Metres walked.
    pub length_m: f64,
    /// Walking step per frame, metres.
    pub step_m: f64,
}

#[derive(Debug, Clone, Copy)]
struct Stop {
    pos: [f64; 2],
    yaw: f64,
    pitch: f64,
    wall: bool,
}

struct Grid {
    nx: usize,
    ny: usize,
    x0: f64,
    y0: f64,
    free: Vec<bool>,
}

impl Grid {
    fn centre(&self, c: usize) -> [f64; 2] {
        let (ix, iy) = (c % self.nx, c / self.nx);
        [
            self.x0 + (ix as f64 + 0.5) * CELL,
            self.y0 + (iy as f64 + 0.5) * CELL,
        ]
    }

    fn cell_of(&self, p: [f64; 2]) -> Option<usize> {
        let ix = ((p[0] - self.x0) / CELL).floor();
        let iy = ((p[1] - self.y0) / CELL).floor();
        if ix < 0.0 || iy < 0.0 || ix >= self.nx as f64 || iy >= self.ny as f64 {
            return None;
        }
        Some(iy as usize * self.nx + ix as usize)
    }

    fn nearest_free(&self, p: [f64; 2]) -> usize {
        let mut best = (f64::INFINITY, 0);
        for c in 0..self.free.len() {
            if self.free[c] {
                let q = self.centre(c);
                let d = (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2);
                if d < best.0 {
                    best = (d, c);
                }
            }
        }
        best.1
    }
}

/// Free floor for walking: away from walls and from objects taller than `min_top`.
fn build_grid(model: &SceneModel, wall: f64, clearance: f64, min_top: f64) -> Grid {
    let x0 = model.room_min[0];
    let y0 = model.room_min[1];
    let nx = ((model.room_max[0] - x0) / CELL).ceil().max(1.0) as usize;
    let ny = ((model.room_max[1] - y0) / CELL).ceil().max(1.0) as usize;
    let mut g = Grid {
        nx,
        ny,
        x0,
        y0,
        free: vec![false; nx * ny],
    };
    for c in 0..nx * ny {
        let p = g.centre(c);
        let inside = p[0] - model.room_min[0] >= wall
            && model.room_max[0] - p[0] >= wall
            && p[1] - model.room_min[1] >= wall
            && model.room_max[1] - p[1] >= wall;
        let clear = model.objects.iter().all(|o| {
            if o.centre[2] + o.size[2] / 2.0 < min_top {
                return true;
            }
            footprint_distance(o, p) > clearance
        });
        g.free[c] = inside && clear;
    }
    keep_largest_component(&mut g);
    g
}

fn footprint_distance(o: &crate::format::GtObject, p: [f64; 2]) -> f64 {
    let (s, c) = o.yaw.sin_cos();
    let d = [p[0] - o.centre[0], p[1] - o.centre[1]];
    let lx = (d[0] * c + d[1] * s).abs() - o.size[0] / 2.0;
    let ly = (-d[0] * s + d[1] * c).abs() - o.size[1] / 2.0;
    let (ox, oy) = (lx.max(0.0), ly.max(0.0));
    (ox * ox + oy * oy).sqrt()
}

fn neighbours(g: &Grid, c: usize) -> impl Iterator<Item = (usize, f64)> + '_ {
    let (ix, iy) = ((c % g.nx) as i64, (c / g.nx) as i64);
    const D: [(i64, i64, f64); 8] = [
        (1, 0, 1.0),
        (-1, 0, 1.0),
        (0, 1, 1.0),
        (0, -1, 1.0),
        (1, 1, std::f64::consts::SQRT_2),
        (1, -1, std::f64::consts::SQRT_2),
        (-1, 1, std::f64::consts::SQRT_2),
        (-1, -1, std::f64::consts::SQRT_2),
    ];
    D.iter().filter_map(move |&(dx, dy, w)| {
        let (x, y) = (ix + dx, iy + dy);
        if x < 0 || y < 0 || x >= g.nx as i64 || y >= g.ny as i64 {
            return None;
        }
        let n = y as usize * g.nx + x as usize;
        g.free[n].then_some((n, w * CELL))
    })
}

fn keep_largest_component(g: &mut Grid) {
    let mut label = vec![usize::MAX; g.free.len()];
    let mut best = (0, usize::MAX);
    let mut next = 0;
    for s in 0..g.free.len() {
        if !g.free[s] || label[s] != usize::MAX {
            continue;
        }
        let mut stack = vec![s];
        label[s] = next;
        let mut size = 0;
        while let Some(c) = stack.pop() {
            size += 1;
            let ns: Vec<usize> = neighbours(g, c).map(|(n, _)| n).collect();
            for n in ns {
                if label[n] == usize::MAX {
                    label[n] = next;
                    stack.push(n);
                }
            }
        }
        if size > best.0 {
            best = (size, next);
        }
        next += 1;
    }
    for (f, l) in g.free.iter_mut().zip(&label) {
        *f = *f && *l == best.1;
    }
}

#[derive(PartialEq)]
struct Open(f64, usize);
impl Eq for Open {}
impl PartialOrd for Open {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Open {
    fn cmp(&self, o: &Self) -> Ordering {
        o.0.total_cmp(&self.0).then(o.1.cmp(&self.1))
    }
}

/// A* between two free cells; the straight segment when no path exists.
fn astar(g: &Grid, a: usize, b: usize) -> Vec<[f64; 2]> {
    let target = g.centre(b);
    let h = |c: usize| {
        let p = g.centre(c);
        ((p[0] - target[0]).powi(2) + (p[1] - target[1]).powi(2)).sqrt()
    };
    let mut cost = vec![f64::INFINITY; g.free.len()];
    let mut prev = vec![usize::MAX; g.free.len()];
    let mut open = BinaryHeap::new();
    cost[a] = 0.0;
    open.push(Open(h(a), a));
    while let Some(Open(_, c)) = open.pop() {
        if c == b {
            break;
        }
        let ns: Vec<(usize, f64)> = neighbours(g, c).collect();
        for (n, w) in ns {
            let nc = cost[c] + w;
            if nc < cost[n] {
                cost[n] = nc;
                prev[n] = c;
                open.push(Open(nc + h(n), n));
            }
        }
    }
    if a != b && prev[b] == usize::MAX {
        return vec![g.centre(a), g.centre(b)];
    }
    let mut path = vec![b];
    let mut c = b;
    while c != a {
        c = prev[c];
        path.push(c);
    }
    path.reverse();
    path.into_iter().map(|c| g.centre(c)).collect()
}

/// Moving-average smoothing (endpoints fixed), then resampling every `step` metres.
fn smooth_resample(path: &[[f64; 2]], step: f64) -> Vec<[f64; 2]> {
    if path.len() < 2 {
        return path.to_vec();
    }
    let k = 3usize;
    let mut sm = Vec::with_capacity(path.len());
    for i in 0..path.len() {
        if i == 0 || i + 1 == path.len() {
            sm.push(path[i]);
            continue;
        }
        let lo = i.saturating_sub(k);
        let hi = (i + k).min(path.len() - 1);
        let n = (hi - lo + 1) as f64;
        let mut s = [0.0, 0.0];
        for p in &path[lo..=hi] {
            s[0] += p[0];
            s[1] += p[1];
        }
        sm.push([s[0] / n, s[1] / n]);
    }
    let mut out = vec![sm[0]];
    let mut carry = 0.0;
    for w in sm.windows(2) {
        let (p, q) = (w[0], w[1]);
        let len = ((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2)).sqrt();
        let mut t = step - carry;
        while t <= len {
            let f = t / len;
            out.push([p[0] + f * (q[0] - p[0]), p[1] + f * (q[1] - p[1])]);
            t += step;
        }
        carry = len - (t - step);
    }
    out
}

fn path_length(p: &[[f64; 2]]) -> f64 {
    p.windows(2)
        .map(|w| ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt())
        .sum()
}

/// Pixels of `target` (or of any object when `None`) seen from `pos` looking along
/// `yaw` at `pitch` in a small probe render.
#[allow(clippy::too_many_arguments)]
fn object_pixels(
    camera: &Camera,
    faces: &[Face],
    pos: [f64; 2],
    eye: f64,
    yaw: f64,
    pitch: f64,
    target: Option<u16>,
    probe: &mut Raster,
) -> usize {
    let s = probe.width as f64 / camera.width as f64;
    let cam = Camera {
        fx: camera.fx * s,
        fy: camera.fy * s,
        cx: (probe.width as f64 - 1.0) / 2.0,
        cy: (probe.height as f64 - 1.0) / 2.0,
        width: probe.width as u32,
        height: probe.height as u32,
        ..*camera
    };
    let pose = Rigid::world_from_camera([pos[0], pos[1], eye], yaw, pitch, 0.0);
    rasterise(&cam, &pose, faces, probe);
    probe
        .face
        .iter()
        .filter(|&&f| {
            f != crate::raster::NO_FACE && {
                let inst = faces[f as usize].instance;
                match target {
                    Some(t) => inst == t,
                    None => inst != 0,
                }
            }
        })
        .count()
}

/// Plans `frames` camera poses through the room.
pub fn plan_walk(
    model: &SceneModel,
    faces: &[Face],
    camera: &Camera,
    frames: usize,
    seed: u64,
) -> Walk {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x7a1c_0000_0000_0001);
    let eye_base: f64 = rng.random_range(1.35..1.6);
    let levels = [
        (0.45, 0.35, 0.15),
        (0.35, 0.2, 0.15),
        (0.3, 0.15, 1.0),
        (0.25, 0.0, f64::INFINITY),
    ];
    let mut grid = build_grid(model, levels[0].0, levels[0].1, levels[0].2);
    for &(w, c, t) in &levels[1..] {
        if grid.free.iter().filter(|f| **f).count() >= 100 {
            break;
        }
        grid = build_grid(model, w, c, t);
    }
    if !grid.free.iter().any(|f| *f) {
        // Degenerate room: allow the whole floor.
        grid.free.fill(true);
    }
    let centre = [
        (model.room_min[0] + model.room_max[0]) / 2.0,
        (model.room_min[1] + model.room_max[1]) / 2.0,
    ];

    // A viewpoint per object: among free spots 0.9-2.8 m from it, the first (in order of
    // preference: facing it from the room centre, at 1.6 m) from which a probe render shows
    // enough of it, else the one that shows most.
    let mut probe = Raster::new(64, 48);
    let good = probe.width * probe.height / 25;
    let mut stops: Vec<(f64, Stop)> = Vec::new();
    for o in &model.objects {
        let oc = [o.centre[0], o.centre[1]];
        let radius = 0.5 * (o.size[0].powi(2) + o.size[1].powi(2)).sqrt();
        let base = (centre[1] - oc[1]).atan2(centre[0] - oc[0]);
        let view_from = |pos: [f64; 2]| {
            let yaw = (oc[1] - pos[1]).atan2(oc[0] - pos[0]);
            let horiz = ((oc[0] - pos[0]).powi(2) + (oc[1] - pos[1]).powi(2))
                .sqrt()
                .max(0.3);
            let pitch = (o.centre[2] - eye_base).atan2(horiz).clamp(-0.7, 0.1);
            (yaw, pitch)
        };
        let inst = o.id.min(u16::MAX as u32) as u16;
        let mut best: Option<(usize, usize)> = None;
        'search: for d in [1.6, 1.2, 2.2, 0.9, 2.8] {
            for k in [0i32, 1, -1, 2, -2, 3, -3, 4, -4, 5, -5, 6] {
                let a = base + k as f64 * PI / 6.0;
                let p = [
                    oc[0] + (radius + d) * a.cos(),
                    oc[1] + (radius + d) * a.sin(),
                ];
                let Some(c) = grid.cell_of(p).filter(|c| grid.free[*c]) else {
                    continue;
                };
                let pos = grid.centre(c);
                let (yaw, pitch) = view_from(pos);
                let n = object_pixels(
                    camera,
                    faces,
                    pos,
                    eye_base,
                    yaw,
                    pitch,
                    Some(inst),
                    &mut probe,
                );
                if best.is_none_or(|b| n > b.1) {
                    best = Some((c, n));
                }
                if n >= good {
                    break 'search;
                }
            }
        }
        let cell = best.map_or_else(|| grid.nearest_free(oc), |b| b.0);
        let pos = grid.centre(cell);
        let (yaw, pitch) = view_from(pos);
        let around = (pos[1] - centre[1]).atan2(pos[0] - centre[0]);
        stops.push((
            around,
            Stop {
                pos,
                yaw,
                pitch,
                wall: false,
            },
        ));
    }
    // Room stops: four spots between the centre and the corners, looking across the room,
    // so that the walk covers the room even when it has few objects.
    let half = [
        (model.room_max[0] - model.room_min[0]) / 2.0,
        (model.room_max[1] - model.room_min[1]) / 2.0,
    ];
    for k in 0..4 {
        let (sx, sy) = [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)][k];
        let p = [
            centre[0] + sx * 0.45 * half[0],
            centre[1] + sy * 0.45 * half[1],
        ];
        let pos = grid.centre(grid.nearest_free(p));
        let yaw = (centre[1] - sy * half[1] - pos[1]).atan2(centre[0] - sx * half[0] - pos[0]);
        let around = (pos[1] - centre[1]).atan2(pos[0] - centre[0]);
        stops.push((
            around,
            Stop {
                pos,
                yaw,
                pitch: -0.2,
                wall: false,
            },
        ));
    }
    stops.sort_by(|a, b| a.0.total_cmp(&b.0));
    let rot = rng.random_range(0..stops.len());
    stops.rotate_left(rot);
    let mut tour: Vec<Stop> = Vec::new();
    let mut glances = 0usize;
    // The barest direction from a spot (a glance at a wall), when one shows no object.
    let mut barest = |pos: [f64; 2], from_yaw: f64| -> Option<Stop> {
        let mut best = (usize::MAX, 0.0);
        for k in 0..12 {
            let yaw = from_yaw + k as f64 * PI / 6.0;
            let n = object_pixels(camera, faces, pos, eye_base, yaw, -0.1, None, &mut probe);
            if n < best.0 {
                best = (n, yaw);
            }
        }
        (best.0 == 0).then_some(Stop {
            pos,
            yaw: best.1,
            pitch: -0.05,
            wall: true,
        })
    };
    for (i, (_, s)) in stops.iter().enumerate() {
        // The video opens on a wall and turns into the room, so that objects come into
        // view one after another (as hand-held videos usually start), then glances at a
        // wall after every third viewpoint.
        if i == 0 {
            if let Some(g) = barest(s.pos, s.yaw) {
                glances += 1;
                tour.push(g);
            }
        }
        tour.push(*s);
        if i % 3 == 1 {
            if let Some(g) = barest(s.pos, s.yaw) {
                glances += 1;
                tour.push(g);
            }
        }
    }
    // Revisit: come back to the first two viewpoints at the end.
    let first = stops[0].1;
    tour.push(first);
    if stops.len() > 1 {
        tour.push(stops[1].1);
    }

    // Paths between consecutive stops.
    let cells: Vec<usize> = tour
        .iter()
        .map(|s| {
            grid.cell_of(s.pos)
                .filter(|c| grid.free[*c])
                .unwrap_or_else(|| grid.nearest_free(s.pos))
        })
        .collect();
    let legs: Vec<Vec<[f64; 2]>> = cells.windows(2).map(|w| astar(&grid, w[0], w[1])).collect();
    let total_len: f64 = legs.iter().map(|l| path_length(l)).sum();

    // Frame budget: the walking step, dwell and turn rate that fit `frames`, preferring
    // slow turns and long dwells; as a last resort the controls are subsampled evenly (which
    // keeps the revisit at the end).
    let n_stops = tour.len();
    let dwell0 = ((frames as f64 * 0.3) / n_stops as f64)
        .round()
        .clamp(2.0, 10.0) as usize;
    let mut plan: Option<(f64, Vec<Control>)> = None;
    'fit: for turn_deg in [9.0, 12.0, 16.0] {
        let turn = turn_deg * PI / 180.0;
        for dwell in [dwell0, dwell0.div_ceil(2), 2, 1] {
            let count =
                |step: f64| build_controls(&tour, &legs, step, dwell, turn, &mut rng.clone()).len();
            if count(MAX_STEP) > frames {
                continue;
            }
            let (mut lo, mut hi) = (MIN_STEP, MAX_STEP);
            if count(lo) <= frames {
                hi = lo;
            } else {
                for _ in 0..30 {
                    let mid = 0.5 * (lo + hi);
                    if count(mid) > frames {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
            }
            plan = Some((
                hi,
                build_controls(&tour, &legs, hi, dwell, turn, &mut rng.clone()),
            ));
            break 'fit;
        }
    }
    let (step, mut controls) = match plan {
        Some(p) => p,
        None => {
            let all = build_controls(
                &tour,
                &legs,
                MAX_STEP,
                1,
                16.0 * PI / 180.0,
                &mut rng.clone(),
            );
            let picked = (0..frames).map(|i| all[i * all.len() / frames]).collect();
            (MAX_STEP, picked)
        }
    };
    while controls.len() < frames {
        // Too short even at the smallest step: linger at the end, looking around slowly.
        let last = *controls.last().unwrap_or(&Control {
            pos: tour[0].pos,
            yaw: tour[0].yaw,
            pitch: tour[0].pitch,
        });
        controls.push(Control {
            yaw: last.yaw + 0.03,
            ..last
        });
    }

    // Low-pass, then hand-held jitter.
    let n = controls.len();
    let mut yaw_unwrapped = Vec::with_capacity(n);
    let mut acc = controls.first().map_or(0.0, |c| c.yaw);
    for (i, c) in controls.iter().enumerate() {
        if i > 0 {
            acc += wrap_angle(c.yaw - controls[i - 1].yaw);
        }
        yaw_unwrapped.push(acc);
    }
    let sx = gaussian_smooth(&controls.iter().map(|c| c.pos[0]).collect::<Vec<_>>(), 1.5);
    let sy = gaussian_smooth(&controls.iter().map(|c| c.pos[1]).collect::<Vec<_>>(), 1.5);
    let syaw = gaussian_smooth(&yaw_unwrapped, 1.5);
    let spitch = gaussian_smooth(&controls.iter().map(|c| c.pitch).collect::<Vec<_>>(), 2.0);
    let jitter: Vec<[f64; 3]> = (0..6)
        .map(|_| {
            [
                rng.random_range(0.0..PI * 2.0),
                rng.random_range(0.05..0.25),
                rng.random_range(0.5..1.0),
            ]
        })
        .collect();
    let wobble = |t: f64, k: usize| -> f64 {
        let a = jitter[k];
        (t * a[1] + a[0]).sin() * a[2] + 0.5 * (t * a[1] * 2.7 + a[0] * 1.3).sin() * a[2]
    };
    let deg = PI / 180.0;
    let mut poses = Vec::with_capacity(n);
    for i in 0..n {
        let t = i as f64;
        let eye = (eye_base + 0.06 * wobble(t * 0.3, 0) + 0.015 * (t * 0.9).sin()).clamp(1.2, 1.7);
        let yaw = syaw[i] + 1.5 * deg * wobble(t, 1);
        let pitch = spitch[i] + 1.5 * deg * wobble(t, 2);
        let roll = 1.5 * deg * wobble(t, 3);
        let p = [
            sx[i] + 0.015 * wobble(t, 4),
            sy[i] + 0.015 * wobble(t, 5),
            eye,
        ];
        poses.push(Rigid::world_from_camera(p, yaw, pitch, roll));
    }
    Walk {
        world_from_camera: poses,
        wall_glances: glances,
        length_m: total_len,
        step_m: step,
    }
}

#[derive(Debug, Clone, Copy)]
struct Control {
    pos: [f64; 2],
    yaw: f64,
    pitch: f64,
}

/// Rate-limited heading tracking along the legs, with turn-and-pan dwells at stops.
fn build_controls(
    tour: &[Stop],
    legs: &[Vec<[f64; 2]>],
    step: f64,
    dwell: usize,
    max_turn: f64,
    rng: &mut ChaCha8Rng,
) -> Vec<Control> {
    let mut out = Vec::new();
    let mut yaw = tour.first().map_or(0.0, |s| s.yaw);
    let mut pitch = tour.first().map_or(-0.1, |s| s.pitch);
    let walk_pitch = -0.12;
    for (i, stop) in tour.iter().enumerate() {
        // Turn towards the stop's view, then pan across it.
        let mut guard = 0;
        while wrap_angle(stop.yaw - yaw).abs() > max_turn && guard < 40 {
            yaw += wrap_angle(stop.yaw - yaw).clamp(-max_turn, max_turn);
            pitch += (stop.pitch - pitch).clamp(-0.05, 0.05);
            out.push(Control {
                pos: stop.pos,
                yaw,
                pitch,
            });
            guard += 1;
        }
        let amp: f64 = if stop.wall {
            0.05
        } else {
            rng.random_range(0.1..0.2)
        };
        let n = if stop.wall { dwell.max(3) } else { dwell };
        for k in 0..n {
            let ph = k as f64 / n.max(1) as f64 * PI * 2.0;
            yaw = stop.yaw + amp * ph.sin();
            pitch += (stop.pitch - pitch).clamp(-0.05, 0.05);
            out.push(Control {
                pos: stop.pos,
                yaw,
                pitch,
            });
        }
        // Walk to the next stop.
        if let Some(leg) = legs.get(i) {
            let pts = smooth_resample(leg, step);
            for j in 1..pts.len() {
                let look = (j + 4).min(pts.len() - 1);
                let d = [pts[look][0] - pts[j - 1][0], pts[look][1] - pts[j - 1][1]];
                if d[0].abs() + d[1].abs() > 1e-6 {
                    let want = d[1].atan2(d[0]);
                    yaw += wrap_angle(want - yaw).clamp(-max_turn, max_turn);
                }
                pitch += (walk_pitch - pitch).clamp(-0.04, 0.04);
                out.push(Control {
                    pos: pts[j],
                    yaw,
                    pitch,
                });
            }
        }
    }
    out
}

fn gaussian_smooth(v: &[f64], sigma: f64) -> Vec<f64> {
    let r = (3.0 * sigma).ceil() as i64;
    let w: Vec<f64> = (-r..=r)
        .map(|k| (-(k * k) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let n = v.len() as i64;
    (0..n)
        .map(|i| {
            let (mut s, mut ws) = (0.0, 0.0);
            for k in -r..=r {
                let j = (i + k).clamp(0, n - 1);
                let wk = w[(k + r) as usize];
                s += wk * v[j as usize];
                ws += wk;
            }
            s / ws
        })
        .collect()
}
