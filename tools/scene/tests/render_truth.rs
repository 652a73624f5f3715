//! Rendered depth, instance masks and visibility against independent ground truth.

use std::path::PathBuf;

use sm_memory::{Memory, MemoryObject, OrientedBox, RoomExtent};
use sm_scene::format::GtObject;
use sm_scene::layout::SceneModel;
use sm_scene::math::{Rigid, V3};
use sm_scene::render::{render_scene, RenderOptions, Renderer};
use sm_scene::texture::Photos;
use sm_scene::{Camera, SceneDir};

fn images_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/images")
}

fn one_box_model() -> SceneModel {
    SceneModel {
        room_min: [-3.0, -2.5, 0.0],
        room_max: [3.0, 2.5, 2.7],
        objects: vec![GtObject {
            id: 1,
            label: "table".into(),
            centre: [1.2, 0.3, 0.4],
            size: [0.9, 0.6, 0.8],
            yaw: 0.5,
            source_id: None,
        }],
        world_from_layout: Rigid::identity(),
    }
}

/// Independent ray caster: distance along `dir` (camera z-component 1, so the ray parameter
/// is the z-depth) to the first surface, and the instance hit.
fn cast(model: &SceneModel, eye: V3, dir: V3) -> (f64, u16) {
    // Inside the room: the nearest exit through the six planes.
    let mut best = (f64::INFINITY, 0u16);
    for k in 0..3 {
        if dir[k].abs() > 1e-12 {
            for bound in [model.room_min[k], model.room_max[k]] {
                let t = (bound - eye[k]) / dir[k];
                if t > 0.0 && t < best.0 {
                    best = (t, 0);
                }
            }
        }
    }
    for o in &model.objects {
        // Slab test in the box's frame.
        let (s, c) = o.yaw.sin_cos();
        let rel = [
            eye[0] - o.centre[0],
            eye[1] - o.centre[1],
            eye[2] - o.centre[2],
        ];
        let p = [c * rel[0] + s * rel[1], -s * rel[0] + c * rel[1], rel[2]];
        let d = [c * dir[0] + s * dir[1], -s * dir[0] + c * dir[1], dir[2]];
        let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
        for k in 0..3 {
            let h = o.size[k] / 2.0;
            if d[k].abs() < 1e-12 {
                if p[k].abs() > h {
                    t0 = f64::INFINITY;
                }
                continue;
            }
            let a = (-h - p[k]) / d[k];
            let b = (h - p[k]) / d[k];
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
        if t0 <= t1 && t0 > 0.0 && t0 < best.0 {
            best = (t0, o.id as u16);
        }
    }
    best
}

#[test]
fn depth_equals_analytic_ray_distance_to_plane_and_box() {
    let model = one_box_model();
    let photos = Photos::load(&images_dir()).unwrap();
    let camera = Camera::default_for(96, 72);
    let renderer = Renderer::new(&model, &photos, camera, 0.05, 3);
    // Looking at the box with the wall and floor behind/below it; tilted and rolled.
    let pose = Rigid::world_from_camera([-1.0, -0.4, 1.5], 0.25, -0.35, 0.05);
    let mut raster = renderer.raster();
    let view = renderer.render(&pose, &mut raster);
    let (w, h) = (camera.width as usize, camera.height as usize);
    let mut expected = vec![(0.0, 0u16); w * h];
    for v in 0..h {
        for u in 0..w {
            let rc = [
                (u as f64 - camera.cx) / camera.fx,
                (v as f64 - camera.cy) / camera.fy,
                1.0,
            ];
            let dir = pose.rotate(rc);
            expected[v * w + u] = cast(&model, pose.trans, dir);
        }
    }
    let (mut box_px, mut plane_px) = (0, 0);
    for v in 1..h - 1 {
        for u in 1..w - 1 {
            let i = v * w + u;
            let id = expected[i].1;
            // Skip silhouette pixels, where the coverage rule decides.
            if [i - 1, i + 1, i - w, i + w]
                .iter()
                .any(|&j| expected[j].1 != id)
            {
                continue;
            }
            let z = expected[i].0;
            assert_eq!(view.instances[i], id, "instance at ({u},{v})");
            let err = (view.depth[i] as f64 - z).abs();
            assert!(
                err < 1e-5 * z.max(1.0),
                "depth at ({u},{v}): {} vs {z}",
                view.depth[i]
            );
            if id == 1 {
                box_px += 1;
            } else {
                plane_px += 1;
            }
        }
    }
    assert!(box_px > 200, "box covers {box_px} px");
    assert!(plane_px > 1000, "planes cover {plane_px} px");
}

#[test]
fn depth_of_a_fronto_parallel_wall_is_constant() {
    let model = one_box_model();
    let photos = Photos::load(&images_dir()).unwrap();
    let camera = Camera::default_for(64, 48);
    let renderer = Renderer::new(&model, &photos, camera, 0.05, 1);
    // Facing -x towards the wall at x = -3 from x = 0.5: every wall pixel is 3.5 m deep.
    let pose = Rigid::world_from_camera([0.5, 0.0, 1.4], std::f64::consts::PI, 0.0, 0.0);
    let mut raster = renderer.raster();
    let view = renderer.render(&pose, &mut raster);
    let centre = 24 * 64 + 32;
    assert!(
        (view.depth[centre] - 3.5).abs() < 1e-5,
        "{}",
        view.depth[centre]
    );
    assert_eq!(view.instances[centre], 0);
}

fn small_layout() -> Memory {
    let mut m = Memory::new("test");
    let boxes = [
        ("sofa", [0.0, -1.6, 0.4], [1.8, 0.9, 0.8], 0.0),
        ("table", [0.3, 0.2, 0.37], [1.0, 0.6, 0.74], 0.3),
        ("chair", [-1.4, 0.8, 0.45], [0.5, 0.5, 0.9], 0.8),
        ("tv", [2.2, 1.4, 1.1], [0.9, 0.08, 0.55], -1.2),
    ];
    for (i, (label, c, s, yaw)) in boxes.into_iter().enumerate() {
        m.objects.push(MemoryObject {
            id: i as u32,
            label: label.into(),
            colour: [0, 0, 0],
            bbox: OrientedBox {
                centre: c,
                size: s,
                yaw,
            },
            point_count: 0,
            frames_seen: vec![],
            first_seen_frame: None,
        });
    }
    m.room = Some(RoomExtent {
        min: [-2.5, -2.2, 0.0],
        max: [2.8, 2.2, 2.6],
        floor_area_m2: Some(23.0),
    });
    m
}

fn render_small(dir: &std::path::Path, frames: usize, width: u32) -> sm_scene::RenderSummary {
    let opts = RenderOptions {
        frames,
        seed: 7,
        width,
        height: width * 3 / 4,
        images_dir: images_dir(),
        texture_detail: 0.05,
        name: "small".into(),
        ..RenderOptions::default()
    };
    render_scene(&small_layout(), &opts, dir).unwrap()
}

#[test]
fn rendered_scene_is_self_consistent() {
    let tmp = tempfile::tempdir().unwrap();
    let summary = render_small(tmp.path(), 40, 160);
    assert_eq!(summary.frames, 40);
    let scene = SceneDir::open(tmp.path()).unwrap();
    assert_eq!(scene.len(), 40);
    let cam = *scene.camera();
    let poses = scene.poses().unwrap().unwrap();
    let objects = scene.objects().unwrap().unwrap();
    let vis = scene.visibility().unwrap().unwrap();
    assert_eq!(vis.frames.len(), 40);
    let (w, h) = (cam.width as usize, cam.height as usize);
    let mut corner_checks = 0;
    for (i, fv) in vis.frames.iter().enumerate() {
        let ids = scene.instances(i).unwrap().unwrap();
        // Pixel counts per instance equal visibility.json exactly.
        let mut counts = std::collections::BTreeMap::new();
        for &id in &ids {
            if id != 0 {
                *counts.entry(id as u32).or_insert(0u64) += 1;
            }
        }
        let listed: std::collections::BTreeMap<u32, u64> =
            fv.visible.iter().map(|v| (v.id, v.pixels)).collect();
        assert_eq!(counts, listed, "frame {i}");

        // Box corners (pulled 15% of the way to the centre, so that they are a few pixels
        // inside the silhouette) project into their own mask unless something nearer covers
        // them.
        let pose = Rigid::from_matrix(&poses[i].world_from_camera);
        let camera_from_world = pose.inverse();
        let gt_depth = scene.gt_depth(i).unwrap().unwrap();
        for o in &objects {
            let b = o.oriented_box();
            for c in b.corners() {
                let p = [
                    c[0] + 0.15 * (o.centre[0] - c[0]),
                    c[1] + 0.15 * (o.centre[1] - c[1]),
                    c[2] + 0.15 * (o.centre[2] - c[2]),
                ];
                let q = camera_from_world.apply(p);
                if q[2] < 0.2 {
                    continue;
                }
                let u = (cam.fx * q[0] / q[2] + cam.cx).round();
                let v = (cam.fy * q[1] / q[2] + cam.cy).round();
                if u < 0.0 || v < 0.0 || u >= w as f64 || v >= h as f64 {
                    continue;
                }
                let k = v as usize * w + u as usize;
                // The point is inside the box, so the visible surface at its pixel is at most
                // as far (up to the half-pixel shift of rounding); a much nearer surface is an
                // occluder, not a check.
                let surface = gt_depth[k] as f64;
                assert!(surface <= q[2] + 0.05, "frame {i}: surface {surface} behind interior point {q:?} of {} at ({u},{v}) id {}", o.id, ids[k]);
                let extent = o.size.iter().fold(0.0f64, |a, b| a.max(*b));
                if surface < q[2] - extent {
                    continue;
                }
                assert_eq!(
                    ids[k] as u32, o.id,
                    "frame {i} object {} corner {c:?}",
                    o.id
                );
                corner_checks += 1;
            }
        }
    }
    assert!(corner_checks >= 10, "only {corner_checks} corner checks");
    // Sensor depth exists, has holes, and follows the exact depth within the noise model.
    let gt = scene.gt_depth(5).unwrap().unwrap();
    let sensor = scene.depth(5).unwrap().unwrap();
    let valid: Vec<(f32, f32)> = gt
        .iter()
        .zip(&sensor)
        .filter(|(_, s)| **s > 0.0)
        .map(|(g, s)| (*g, *s))
        .collect();
    assert!(valid.len() > w * h / 3);
    assert!(valid.len() < w * h);
    for (g, s) in valid {
        let sigma = 0.01 * (g as f64).powi(2);
        assert!(
            ((s - g) as f64).abs() < 6.0 * sigma + 0.01 * (g as f64).powi(2),
            "{g} vs {s}"
        );
    }
}

#[test]
fn walk_is_handheld_like_sees_objects_and_revisits() {
    let tmp = tempfile::tempdir().unwrap();
    let summary = render_small(tmp.path(), 90, 64);
    let scene = SceneDir::open(tmp.path()).unwrap();
    let poses = scene.poses().unwrap().unwrap();
    let pos: Vec<[f64; 3]> = poses
        .iter()
        .map(|p| {
            [
                p.world_from_camera[0][3],
                p.world_from_camera[1][3],
                p.world_from_camera[2][3],
            ]
        })
        .collect();
    for p in &pos {
        assert!((1.2..=1.7).contains(&p[2]), "eye height {}", p[2]);
    }
    for w in pos.windows(2) {
        let d = ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt();
        assert!(d < 0.4, "step {d}");
    }
    // Every object is seen in several frames; some frames show no object.
    for (id, n) in &summary.frames_per_object {
        assert!(*n >= 3, "object {id} seen in {n} frames");
    }
    assert!(summary.frames_without_objects >= 1);
    // Revisit: a pose in the last fifth is within 0.5 m of one in the first fifth.
    let n = pos.len();
    let close = pos[n * 4 / 5..].iter().any(|a| {
        pos[..n / 5]
            .iter()
            .any(|b| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt() < 0.5)
    });
    assert!(close, "no revisit");
    // Deterministic per seed.
    let tmp2 = tempfile::tempdir().unwrap();
    render_small(tmp2.path(), 90, 64);
    let again = SceneDir::open(tmp2.path()).unwrap();
    assert_eq!(again.poses().unwrap(), scene.poses().unwrap());
    assert_eq!(again.visibility().unwrap(), scene.visibility().unwrap());
    assert_eq!(again.frame(10).unwrap(), scene.frame(10).unwrap());
    // The ground-truth memory rebuilt from gt/ equals the one written at render time.
    let mem = sm_scene::memory_from_scene_gt(tmp.path()).unwrap();
    assert_eq!(Some(mem), scene.gt_memory().unwrap());
    // questions.jsonl is what the generator makes from that memory.
    let qs = sm_scene::questions_for_scene(tmp.path(), 7).unwrap();
    assert_eq!(qs, scene.questions().unwrap());
    assert!(!qs.is_empty());
}
