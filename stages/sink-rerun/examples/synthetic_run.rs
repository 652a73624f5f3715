//! Writes a synthetic but complete SpatialMind recording, to try the viewer without running
//! the pipeline: a room with four objects seen by six key frames on an arc, their detections,
//! a spanning tree, fused boxes, a BEV image and a Q/A. The geometry is consistent (boxes,
//! clouds, detections and frustums agree), the pixels are procedural.
//!
//! `cargo run -p sm-sink-rerun --example synthetic_run -- OUT.rrd`

use std::path::PathBuf;

use sm_memory::{Memory, MemoryObject, OrientedBox, MEMORY_VERSION};
use sm_messages::{
    Answer, CameraIntrinsics, Depth, Detection, Detections, Frame, Mat4, MemoryImage, ObjectPoints,
    ObjectPointsEntry, PixelFormat, Poses, Query, Tree, TreeEdge,
};
use sm_sink_rerun::geometry::{compose, rigid_inverse, transform_point};
use sm_sink_rerun::{LoggerOptions, SceneSink, SinkMode, CAMERA_TO_Z_UP};

const W: u32 = 160;
const H: u32 = 120;
const KEY_FRAMES: [u64; 6] = [0, 12, 24, 36, 48, 60];

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| "synthetic.rrd".into());
    let options = LoggerOptions {
        recording_name: Some("synthetic room".into()),
        ..LoggerOptions::default()
    };
    let mut sink = SceneSink::open(SinkMode::Save { path: out.clone() }, options)?;
    let k = CameraIntrinsics {
        fx: 120.0,
        fy: 120.0,
        cx: W as f64 / 2.0,
        cy: H as f64 / 2.0,
        width: W,
        height: H,
    };
    let objects = room_objects();
    let world_from_camera: Vec<Mat4> = (0..KEY_FRAMES.len()).map(camera_in_world).collect();
    let world_from_root = world_from_camera[0];
    let root_from_world = rigid_inverse(&world_from_root);

    sink.on_camera(&k)?;
    sink.on_query(&Query {
        id: Some("synthetic-1".into()),
        text: "What is the distance between the sofa and the table (in metres)?".into(),
        options: vec![],
        question_type: Some("object_abs_distance".into()),
    })?;
    for (i, &index) in KEY_FRAMES.iter().enumerate() {
        let camera_from_world = rigid_inverse(&world_from_camera[i]);
        let mut detections = Vec::new();
        let mut entries = Vec::new();
        let mut xyz = Vec::new();
        for (d, o) in objects.iter().enumerate() {
            let Some(bbox) = project_box(&o.bbox, &camera_from_world, &k) else {
                continue;
            };
            detections.push(Detection {
                bbox,
                label: o.label.clone(),
                score: 0.6 + 0.05 * d as f32,
            });
            let points: Vec<[f32; 3]> = surface_points(&o.bbox, i as u64 * 31 + d as u64)
                .into_iter()
                .map(|p| transform_point(&camera_from_world, p))
                .filter(|p| p[2] > 0.1)
                .map(|p| [p[0] as f32, p[1] as f32, p[2] as f32])
                .collect();
            entries.push(ObjectPointsEntry {
                detection: (detections.len() - 1) as u32,
                label: o.label.clone(),
                score: 0.8,
                bbox,
                offset: (xyz.len() / 12) as u64,
                count: points.len() as u64,
            });
            xyz.extend(points.iter().flatten().flat_map(|v| v.to_le_bytes()));
        }
        let frame = Frame {
            index,
            timestamp_ns: index * 33_366_667,
            width: W,
            height: H,
            format: PixelFormat::Rgb8,
            total: Some(61),
        };
        sink.on_frame(&frame, &render_frame(&detections, &objects))?;
        let depth: Vec<u8> = (0..W * H)
            .flat_map(|p| (1.5 + 3.0 * (p / W) as f32 / H as f32).to_le_bytes())
            .collect();
        sink.on_depth(
            &Depth {
                index,
                width: W,
                height: H,
                source: "synthetic".into(),
                metric: true,
            },
            &depth,
        )?;
        sink.on_detections(&Detections {
            index,
            detections,
            source: "detect.synthetic".into(),
        })?;
        sink.on_object_points(
            &ObjectPoints {
                source: String::new(),
                index,
                objects: entries,
            },
            &xyz,
        )?;
    }
    let poses = Poses {
        root: KEY_FRAMES[0],
        poses: KEY_FRAMES
            .iter()
            .zip(&world_from_camera)
            .map(|(&f, w)| (f, compose(&root_from_world, w)))
            .collect(),
        unaligned: vec![],
    };
    let edge = |a: usize, b: usize, weight: f64| TreeEdge {
        a: KEY_FRAMES[a],
        b: KEY_FRAMES[b],
        weight,
        inliers: 200,
        rmse_m: 0.02,
    };
    sink.on_tree(&Tree {
        root: KEY_FRAMES[0],
        edges: vec![
            edge(0, 1, 0.94),
            edge(1, 2, 0.91),
            edge(0, 3, 0.72),
            edge(3, 4, 0.88),
            edge(4, 5, 0.9),
        ],
    })?;
    sink.on_poses(&poses)?;
    let memory = Memory {
        version: MEMORY_VERSION,
        provenance: "synthetic".into(),
        root_frame: Some(KEY_FRAMES[0]),
        up_axis: [0.0, 0.0, 1.0],
        world_from_root_camera: Some(world_from_root),
        objects: objects.clone(),
        room: None,
        up_source: None,
        unplaced_frames: Vec::new(),
    };
    sink.on_memory(&memory)?;
    let (bev, size) = render_bev(&objects);
    sink.on_memory_image(
        &MemoryImage {
            width: size,
            height: size,
            text: box_text(&objects),
            format: "bev+text".into(),
        },
        &bev,
    )?;
    sink.on_answer(&Answer {
        question_id: Some("synthetic-1".into()),
        question: "What is the distance between the sofa and the table (in metres)?".into(),
        raw: "The sofa is about 2.1 m from the table.".into(),
        parsed: Some(serde_json::json!(2.1)),
        ms: 41.0,
        backend: "answer.synthetic".into(),
    })?;
    let stats = sink.finish()?;
    println!(
        "wrote {} ({} logged, {} not logged)",
        out.display(),
        stats.logged,
        stats.not_logged()
    );
    Ok(())
}

fn room_objects() -> Vec<MemoryObject> {
    let o = |id: u32, label: &str, colour: [u8; 3], centre: [f64; 3], size: [f64; 3], yaw: f64| {
        MemoryObject {
            id,
            label: label.into(),
            colour,
            bbox: OrientedBox { centre, size, yaw },
            point_count: 0,
            frames_seen: KEY_FRAMES.to_vec(),
            first_seen_frame: Some(0),
        }
    };
    vec![
        o(
            1,
            "couch",
            [230, 25, 75],
            [-1.2, 1.0, 0.4],
            [2.0, 0.9, 0.8],
            0.2,
        ),
        o(
            2,
            "dining table",
            [60, 180, 75],
            [0.8, 0.4, 0.38],
            [1.4, 0.8, 0.76],
            -0.3,
        ),
        o(
            3,
            "chair",
            [0, 130, 200],
            [1.6, -0.3, 0.45],
            [0.5, 0.5, 0.9],
            0.8,
        ),
        o(
            4,
            "tv",
            [245, 130, 48],
            [0.0, 2.6, 1.0],
            [1.2, 0.1, 0.7],
            0.0,
        ),
    ]
}

/// Cameras on an arc at eye height, all looking at the room centre.
fn camera_in_world(i: usize) -> Mat4 {
    let a = -2.2 + 0.18 * i as f64;
    let position = [3.2 * a.cos(), 3.2 * a.sin(), 1.5];
    let yaw = (-position[1]).atan2(-position[0]) - std::f64::consts::FRAC_PI_2;
    let (s, c) = yaw.sin_cos();
    let world_from_heading: Mat4 = [
        [c, -s, 0.0, position[0]],
        [s, c, 0.0, position[1]],
        [0.0, 0.0, 1.0, position[2]],
        [0.0, 0.0, 0.0, 1.0],
    ];
    compose(&world_from_heading, &CAMERA_TO_Z_UP)
}

fn corners(b: &OrientedBox) -> Vec<[f64; 3]> {
    let (s, c) = b.yaw.sin_cos();
    let mut out = Vec::new();
    for sx in [-0.5, 0.5] {
        for sy in [-0.5, 0.5] {
            for sz in [-0.5, 0.5] {
                let l = [sx * b.size[0], sy * b.size[1], sz * b.size[2]];
                out.push([
                    b.centre[0] + c * l[0] - s * l[1],
                    b.centre[1] + s * l[0] + c * l[1],
                    b.centre[2] + l[2],
                ]);
            }
        }
    }
    out
}

fn project_box(
    b: &OrientedBox,
    camera_from_world: &Mat4,
    k: &CameraIntrinsics,
) -> Option<[f32; 4]> {
    let mut min = [f64::MAX; 2];
    let mut max = [f64::MIN; 2];
    for p in corners(b) {
        let q = transform_point(camera_from_world, p);
        if q[2] < 0.1 {
            return None;
        }
        let uv = [k.fx * q[0] / q[2] + k.cx, k.fy * q[1] / q[2] + k.cy];
        for i in 0..2 {
            min[i] = min[i].min(uv[i]);
            max[i] = max[i].max(uv[i]);
        }
    }
    let clamp = |v: f64, hi: u32| v.clamp(0.0, hi as f64 - 1.0) as f32;
    let bbox = [
        clamp(min[0], k.width),
        clamp(min[1], k.height),
        clamp(max[0], k.width),
        clamp(max[1], k.height),
    ];
    (bbox[2] - bbox[0] > 2.0 && bbox[3] - bbox[1] > 2.0).then_some(bbox)
}

/// Deterministic points on the box's faces (a small LCG keeps the example dependency-free).
fn surface_points(b: &OrientedBox, seed: u64) -> Vec<[f64; 3]> {
    let mut state = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    let mut next = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 33) as f64 / (1u64 << 31) as f64 - 0.5
    };
    let (s, c) = b.yaw.sin_cos();
    (0..400)
        .map(|i| {
            let mut l = [next(), next(), next()];
            l[i % 3] = if i % 2 == 0 { 0.5 } else { -0.5 };
            let l = [l[0] * b.size[0], l[1] * b.size[1], l[2] * b.size[2]];
            [
                b.centre[0] + c * l[0] - s * l[1],
                b.centre[1] + s * l[0] + c * l[1],
                b.centre[2] + l[2],
            ]
        })
        .collect()
}

fn render_frame(detections: &[Detection], objects: &[MemoryObject]) -> Vec<u8> {
    let mut px = vec![0u8; (W * H * 3) as usize];
    for y in 0..H {
        for x in 0..W {
            let i = ((y * W + x) * 3) as usize;
            let wall = y < H / 2;
            let v = if wall {
                190 - (y * 40 / H) as u8
            } else {
                120 + (y * 60 / H) as u8
            };
            px[i..i + 3].copy_from_slice(&[v, v - 10, v - 25]);
        }
    }
    for d in detections {
        let colour = objects
            .iter()
            .find(|o| o.label == d.label)
            .map_or([200, 200, 200], |o| o.colour);
        for y in d.bbox[1] as u32..d.bbox[3] as u32 {
            for x in d.bbox[0] as u32..d.bbox[2] as u32 {
                let i = ((y * W + x) * 3) as usize;
                for c in 0..3 {
                    px[i + c] = ((px[i + c] as u16 + colour[c] as u16) / 2) as u8;
                }
            }
        }
    }
    px
}

fn render_bev(objects: &[MemoryObject]) -> (Vec<u8>, u32) {
    let size = 200u32;
    let metres_per_px = 6.0 / size as f64;
    let mut px = vec![235u8; (size * size * 3) as usize];
    for y in 0..size {
        for x in 0..size {
            let wx = (x as f64 - size as f64 / 2.0) * metres_per_px;
            let wy = (size as f64 / 2.0 - y as f64) * metres_per_px;
            let i = ((y * size + x) * 3) as usize;
            if x % 33 == 0 || y % 33 == 0 {
                px[i..i + 3].copy_from_slice(&[205, 205, 205]);
            }
            for o in objects {
                let (s, c) = o.bbox.yaw.sin_cos();
                let d = [wx - o.bbox.centre[0], wy - o.bbox.centre[1]];
                let l = [d[0] * c + d[1] * s, -d[0] * s + d[1] * c];
                if l[0].abs() <= o.bbox.size[0] / 2.0 && l[1].abs() <= o.bbox.size[1] / 2.0 {
                    px[i..i + 3].copy_from_slice(&o.colour);
                }
            }
        }
    }
    (px, size)
}

fn box_text(objects: &[MemoryObject]) -> String {
    objects
        .iter()
        .map(|o| {
            format!(
                "{} #{}: centre ({:.2}, {:.2}, {:.2}) m, size ({:.2}, {:.2}, {:.2}) m",
                o.label,
                o.id,
                o.bbox.centre[0],
                o.bbox.centre[1],
                o.bbox.centre[2],
                o.bbox.size[0],
                o.bbox.size[1],
                o.bbox.size[2]
            )
        })
        .collect::<Vec<_>>()
        .join("\n")
}
