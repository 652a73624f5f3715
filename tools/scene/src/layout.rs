//! From a layout (a ground-truth [`Memory`]) to the room that is rendered, and seeded random
//! layouts.
//!
//! The rendered world is the layout turned about z so that the walls are axis-aligned (real
//! rooms are aligned with their furniture, so the room's orientation is the area-weighted
//! dominant object yaw modulo 90°), shifted so that the room centre is at the origin and the
//! floor at z = 0. All question answers are invariant under this rigid motion.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sm_memory::{Memory, MemoryObject, OrientedBox, RoomExtent};

use crate::error::{Result, SceneError};
use crate::format::GtObject;
use crate::math::{rot_z, Rigid};

/// Free floor kept between the objects' footprint and the walls, metres.
const WALL_MARGIN: f64 = 0.4;
/// Smallest room side, so that a person can walk in it.
const MIN_SIDE: f64 = 2.4;
/// Largest growth of a side when matching the layout's stated floor area.
const MAX_GROWTH: f64 = 1.8;

/// The room and objects as rendered, in world coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneModel {
    pub room_min: [f64; 3],
    pub room_max: [f64; 3],
    pub objects: Vec<GtObject>,
    pub world_from_layout: Rigid,
}

impl SceneModel {
    pub fn floor_area_m2(&self) -> f64 {
        (self.room_max[0] - self.room_min[0]) * (self.room_max[1] - self.room_min[1])
    }

    /// Builds the rendered room for a layout.
    pub fn from_layout(layout: &Memory) -> Result<SceneModel> {
        for o in &layout.objects {
            let b = &o.bbox;
            let finite =
                b.centre.iter().chain(b.size.iter()).all(|v| v.is_finite()) && b.yaw.is_finite();
            if !finite || b.size.iter().any(|s| *s < 0.0) {
                return Err(SceneError::Layout(format!(
                    "object {} ({}) has a non-finite or negative box",
                    o.id, o.label
                )));
            }
        }
        if layout.objects.is_empty() && layout.room.is_none() {
            return Err(SceneError::Layout("no objects and no room extent".into()));
        }
        let theta = dominant_yaw(&layout.objects);
        let turn = rot_z(-theta, [0.0; 3]);

        // Footprint bounds and vertical range in the turned frame.
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for o in &layout.objects {
            for c in o.bbox.corners() {
                let p = turn.apply(c);
                for k in 0..3 {
                    lo[k] = lo[k].min(p[k]);
                    hi[k] = hi[k].max(p[k]);
                }
            }
        }
        let room_centre_hint = layout.room.as_ref().map(|r| {
            let c = [
                (r.min[0] + r.max[0]) / 2.0,
                (r.min[1] + r.max[1]) / 2.0,
                (r.min[2] + r.max[2]) / 2.0,
            ];
            turn.apply(c)
        });
        if layout.objects.is_empty() {
            if let Some(r) = &layout.room {
                for c in [r.min, r.max] {
                    let p = turn.apply(c);
                    for k in 0..3 {
                        lo[k] = lo[k].min(p[k]);
                        hi[k] = hi[k].max(p[k]);
                    }
                }
            }
        }
        let target_area = layout
            .room
            .as_ref()
            .and_then(|r| r.floor_area_m2)
            .filter(|a| a.is_finite() && *a > 0.0);

        let mut sides = [
            (hi[0] - lo[0] + 2.0 * WALL_MARGIN).max(MIN_SIDE),
            (hi[1] - lo[1] + 2.0 * WALL_MARGIN).max(MIN_SIDE),
        ];
        if let Some(a) = target_area {
            let s = (a / (sides[0] * sides[1])).sqrt().clamp(1.0, MAX_GROWTH);
            sides = [sides[0] * s, sides[1] * s];
        }
        let mut min_xy = [0.0; 2];
        for k in 0..2 {
            let fp_mid = (lo[k] + hi[k]) / 2.0;
            let want = room_centre_hint.map_or(fp_mid, |c| c[k]);
            // The room must contain the footprint plus the margin.
            let half = sides[k] / 2.0;
            let cmin = hi[k] + WALL_MARGIN.min(half) - half;
            let cmax = lo[k] - WALL_MARGIN.min(half) + half;
            let centre = if cmin <= cmax {
                want.clamp(cmin, cmax)
            } else {
                fp_mid
            };
            min_xy[k] = centre - half;
        }
        let floor = lo[2];
        let top = hi[2] - floor;
        let height = (top + 0.3).max(2.6);
        let centre_xy = [min_xy[0] + sides[0] / 2.0, min_xy[1] + sides[1] / 2.0];
        let world_from_layout = Rigid {
            rot: turn.rot,
            trans: [-centre_xy[0], -centre_xy[1], -floor],
        };
        let objects = layout
            .objects
            .iter()
            .enumerate()
            .map(|(i, o)| GtObject {
                id: i as u32 + 1,
                label: o.label.clone(),
                centre: world_from_layout.apply(o.bbox.centre),
                size: o.bbox.size,
                yaw: crate::math::wrap_angle(o.bbox.yaw - theta),
                source_id: Some(o.id),
            })
            .collect();
        Ok(SceneModel {
            room_min: [-sides[0] / 2.0, -sides[1] / 2.0, 0.0],
            room_max: [sides[0] / 2.0, sides[1] / 2.0, height],
            objects,
            world_from_layout,
        })
    }
}

/// Area-weighted dominant yaw modulo 90°, via the circular mean of 4·yaw.
fn dominant_yaw(objects: &[MemoryObject]) -> f64 {
    let (mut s, mut c) = (0.0, 0.0);
    for o in objects {
        let w = (o.bbox.size[0] * o.bbox.size[1]).max(1e-3);
        s += w * (4.0 * o.bbox.yaw).sin();
        c += w * (4.0 * o.bbox.yaw).cos();
    }
    if s == 0.0 && c == 0.0 {
        0.0
    } else {
        s.atan2(c) / 4.0
    }
}

/// Typical sizes (length, width, height in metres), from the medians of the VSI-Bench
/// ARKitScenes layouts, and how objects of the category stand.
struct Kind {
    label: &'static str,
    size: [f64; 3],
    /// Bottom height above the floor.
    elevation: f64,
    /// Stands against a wall.
    wall: bool,
    max_count: u32,
}

const KINDS: &[Kind] = &[
    Kind {
        label: "chair",
        size: [0.52, 0.45, 0.91],
        elevation: 0.0,
        wall: false,
        max_count: 4,
    },
    Kind {
        label: "table",
        size: [0.91, 0.56, 0.71],
        elevation: 0.0,
        wall: false,
        max_count: 2,
    },
    Kind {
        label: "sofa",
        size: [1.81, 0.97, 0.81],
        elevation: 0.0,
        wall: true,
        max_count: 2,
    },
    Kind {
        label: "tv",
        size: [0.91, 0.05, 0.55],
        elevation: 1.0,
        wall: true,
        max_count: 1,
    },
    Kind {
        label: "stool",
        size: [0.42, 0.36, 0.43],
        elevation: 0.0,
        wall: false,
        max_count: 3,
    },
    Kind {
        label: "bed",
        size: [2.1, 1.54, 0.57],
        elevation: 0.0,
        wall: true,
        max_count: 1,
    },
    Kind {
        label: "refrigerator",
        size: [0.69, 0.61, 1.76],
        elevation: 0.0,
        wall: true,
        max_count: 1,
    },
    Kind {
        label: "washer",
        size: [0.64, 0.6, 0.86],
        elevation: 0.0,
        wall: true,
        max_count: 1,
    },
    Kind {
        label: "fireplace",
        size: [1.59, 0.6, 1.21],
        elevation: 0.0,
        wall: true,
        max_count: 1,
    },
    Kind {
        label: "toilet",
        size: [0.63, 0.38, 0.76],
        elevation: 0.0,
        wall: true,
        max_count: 1,
    },
    Kind {
        label: "bathtub",
        size: [1.65, 0.71, 0.57],
        elevation: 0.0,
        wall: true,
        max_count: 1,
    },
    Kind {
        label: "dishwasher",
        size: [0.64, 0.62, 0.91],
        elevation: 0.0,
        wall: true,
        max_count: 1,
    },
];

/// A seeded random furnished room (for `smrun scene render --random`): 3.5–7 m by 3–6 m,
/// 6–14 objects of VSI-Bench's categories at their typical sizes (±20%), non-overlapping,
/// wall-standing categories against a wall facing into the room.
pub fn random_layout(seed: u64) -> Memory {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_1a70);
    let w: f64 = rng.random_range(3.5..7.0);
    let d: f64 = rng.random_range(3.0..6.0);
    let target = rng.random_range(6..=14usize);
    let mut placed: Vec<(usize, OrientedBox)> = Vec::new();
    let mut counts = vec![0u32; KINDS.len()];
    let mut attempts = 0;
    while placed.len() < target && attempts < 2000 {
        attempts += 1;
        let k = rng.random_range(0..KINDS.len());
        let kind = &KINDS[k];
        if counts[k] >= kind.max_count {
            continue;
        }
        let jitter = |rng: &mut ChaCha8Rng| rng.random_range(0.8..1.2);
        let size = [
            kind.size[0] * jitter(&mut rng),
            kind.size[1] * jitter(&mut rng),
            kind.size[2] * jitter(&mut rng),
        ];
        let (cx, cy, yaw) = if kind.wall {
            // Back against one of the four walls, front (local -y) facing the room.
            let wall = rng.random_range(0..4);
            let gap = 0.02;
            let along_x = span(&mut rng, w / 2.0 - size[0] / 2.0);
            let along_y = span(&mut rng, d / 2.0 - size[0] / 2.0);
            match wall {
                0 => (along_x, -d / 2.0 + size[1] / 2.0 + gap, 0.0),
                1 => (
                    w / 2.0 - size[1] / 2.0 - gap,
                    along_y,
                    std::f64::consts::FRAC_PI_2,
                ),
                2 => (along_x, d / 2.0 - size[1] / 2.0 - gap, std::f64::consts::PI),
                _ => (
                    -w / 2.0 + size[1] / 2.0 + gap,
                    along_y,
                    -std::f64::consts::FRAC_PI_2,
                ),
            }
        } else {
            let m = 0.7;
            (
                rng.random_range(-w / 2.0 + m..w / 2.0 - m),
                rng.random_range(-d / 2.0 + m..d / 2.0 - m),
                rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
            )
        };
        let b = OrientedBox {
            centre: [cx, cy, kind.elevation + size[2] / 2.0],
            size,
            yaw: crate::math::wrap_angle(yaw),
        };
        let inside = b
            .corners()
            .iter()
            .all(|c| c[0].abs() <= w / 2.0 && c[1].abs() <= d / 2.0);
        // Keep 0.15 m between objects so that distance questions are not all zeros.
        let clear = placed
            .iter()
            .all(|(_, o)| sm_memory::geometry::footprint_distance(o, &b) > 0.15);
        if inside && clear {
            counts[k] += 1;
            placed.push((k, b));
        }
    }
    let mut mem = Memory::new("random_layout");
    mem.objects = placed
        .into_iter()
        .enumerate()
        .map(|(i, (k, b))| MemoryObject {
            id: i as u32,
            label: KINDS[k].label.to_string(),
            colour: [0, 0, 0],
            bbox: b,
            point_count: 0,
            frames_seen: Vec::new(),
            first_seen_frame: None,
        })
        .collect();
    let colours = sm_memory::colour::palette(mem.objects.len());
    for (o, c) in mem.objects.iter_mut().zip(colours) {
        o.colour = c;
    }
    mem.room = Some(RoomExtent {
        min: [-w / 2.0, -d / 2.0, 0.0],
        max: [w / 2.0, d / 2.0, 2.7],
        floor_area_m2: Some(w * d),
    });
    mem
}

/// Uniform in [-half, half], or 0 when the range is empty.
fn span(rng: &mut ChaCha8Rng, half: f64) -> f64 {
    if half > 0.0 {
        rng.random_range(-half..half)
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sm_memory::geometry::box_distance;

    #[test]
    fn random_layouts_are_deterministic_and_valid() {
        for seed in 0..20 {
            let a = random_layout(seed);
            assert_eq!(a, random_layout(seed));
            assert!(
                a.objects.len() >= 3,
                "seed {seed}: {} objects",
                a.objects.len()
            );
            let room = a.room.as_ref().unwrap();
            for (i, o) in a.objects.iter().enumerate() {
                let (lo, hi) = o.bbox.aabb();
                assert!(lo[0] >= room.min[0] - 1e-9 && hi[0] <= room.max[0] + 1e-9);
                assert!(lo[1] >= room.min[1] - 1e-9 && hi[1] <= room.max[1] + 1e-9);
                for p in &a.objects[i + 1..] {
                    assert!(box_distance(&o.bbox, &p.bbox) > 0.1);
                }
            }
        }
        assert_ne!(random_layout(1), random_layout(2));
    }

    #[test]
    fn scene_model_is_a_rigid_motion_that_contains_the_objects() {
        let layout = random_layout(4);
        let model = SceneModel::from_layout(&layout).unwrap();
        assert_eq!(model.objects.len(), layout.objects.len());
        let boxes: Vec<OrientedBox> = model.objects.iter().map(GtObject::oriented_box).collect();
        for (i, o) in layout.objects.iter().enumerate() {
            for (j, p) in layout.objects.iter().enumerate().skip(i + 1) {
                let before = box_distance(&o.bbox, &p.bbox);
                let after = box_distance(&boxes[i], &boxes[j]);
                assert!((before - after).abs() < 1e-9, "{before} vs {after}");
            }
            let (lo, hi) = boxes[i].aabb();
            for k in 0..3 {
                assert!(lo[k] >= model.room_min[k] - 1e-9 && hi[k] <= model.room_max[k] + 1e-9);
            }
            assert_eq!(model.objects[i].id, i as u32 + 1);
            assert_eq!(model.objects[i].source_id, Some(o.id));
        }
        // Floor at z = 0: the lowest box bottom.
        let lowest = boxes
            .iter()
            .map(|b| b.z_range().0)
            .fold(f64::INFINITY, f64::min);
        assert!(lowest.abs() < 1e-9);
        assert!(model.floor_area_m2() >= layout.room.unwrap().floor_area_m2.unwrap() * 0.99);
    }
}
