//! A small synthetic run shared by the integration tests: 2 frames with depth and
//! detections, 3 key frame cameras, a 2-edge tree, 2 objects with points and boxes, a BEV
//! image, and a question with its answer.

#![allow(dead_code)]

use std::path::PathBuf;

use sm_memory::{Memory, MemoryObject, OrientedBox, MEMORY_VERSION};
use sm_messages::{
    Answer, CameraIntrinsics, Depth, Detection, Detections, Frame, Mat4, MemoryImage, ObjectPoints,
    ObjectPointsEntry, PixelFormat, Poses, Query, Tree, TreeEdge,
};
use sm_sink_rerun::SceneSink;

pub const W: u32 = 32;
pub const H: u32 = 24;
/// Key frames with poses; 0 is the root.
pub const KEY_FRAMES: [u64; 3] = [0, 1, 2];
pub const POINTS_PER_CLOUD: usize = 30;

/// The viewer/CLI binary fetched by tools/fetch-rerun.sh (or `$SM_RERUN_BIN`); fails
/// loudly when missing.
pub fn rerun_bin() -> PathBuf {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let bin = std::env::var_os("SM_RERUN_BIN")
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join(sm_sink_rerun::rrd::CACHED_CLI));
    assert!(
        bin.exists(),
        "the Rerun CLI is missing at {}: run tools/fetch-rerun.sh (CI runs it) to download \
         the rerun-sdk==0.36.3 wheel's viewer",
        bin.display()
    );
    bin
}

fn camera_pose(x: f64) -> Mat4 {
    // Cameras side by side along the root camera's x axis, slightly yawed.
    let yaw: f64 = 0.1 * x;
    let (s, c) = yaw.sin_cos();
    [
        [c, 0.0, s, x],
        [0.0, 1.0, 0.0, 0.0],
        [-s, 0.0, c, 0.0],
        [0.0, 0.0, 0.0, 1.0],
    ]
}

pub fn intrinsics() -> CameraIntrinsics {
    CameraIntrinsics {
        fx: 30.0,
        fy: 30.0,
        cx: 16.0,
        cy: 12.0,
        width: W,
        height: H,
    }
}

/// Root camera looks along world +y, levelled: world x = cam x, world y = cam z, world z = -cam y.
pub fn world_from_root() -> Mat4 {
    sm_sink_rerun::CAMERA_TO_Z_UP
}

pub fn memory() -> Memory {
    let object = |id: u32, label: &str, colour: [u8; 3], centre: [f64; 3]| MemoryObject {
        id,
        label: label.into(),
        colour,
        bbox: OrientedBox {
            centre,
            size: [0.6, 0.6, 0.8],
            yaw: 0.3,
        },
        point_count: (2 * POINTS_PER_CLOUD) as u64,
        frames_seen: vec![0, 1],
        first_seen_frame: Some(0),
    };
    Memory {
        version: MEMORY_VERSION,
        provenance: "pipeline+test".into(),
        root_frame: Some(0),
        up_axis: [0.0, 0.0, 1.0],
        world_from_root_camera: Some(world_from_root()),
        // Camera (x, y, z) = (0, 0, 2) -> world (0, 2, 0); (1, 0, 3) -> world (1, 3, 0).
        objects: vec![
            object(1, "chair", [230, 25, 75], [0.0, 2.0, 0.0]),
            object(2, "dining table", [60, 180, 75], [1.0, 3.0, 0.0]),
        ],
        room: None,
        up_source: None,
        unplaced_frames: Vec::new(),
    }
}

/// Points of a detection in camera `frame`, placed so that they land on `centre_in_root`.
fn cloud_in_camera(frame: u64, centre_in_root: [f64; 3]) -> Vec<[f32; 3]> {
    let root_from_camera = camera_pose(frame as f64 * 0.5);
    // camera_from_root for a rigid pose: R^T (p - t).
    let mut out = Vec::new();
    for i in 0..POINTS_PER_CLOUD {
        let o = (i as f64 / POINTS_PER_CLOUD as f64 - 0.5) * 0.2;
        let p = [
            centre_in_root[0] + o,
            centre_in_root[1] - o,
            centre_in_root[2] + o,
        ];
        let d = [
            p[0] - root_from_camera[0][3],
            p[1] - root_from_camera[1][3],
            p[2] - root_from_camera[2][3],
        ];
        let q: Vec<f32> = (0..3)
            .map(|c| {
                (root_from_camera[0][c] * d[0]
                    + root_from_camera[1][c] * d[1]
                    + root_from_camera[2][c] * d[2]) as f32
            })
            .collect();
        out.push([q[0], q[1], q[2]]);
    }
    out
}

/// Feeds the whole synthetic run into `sink`, in pipeline order.
pub fn feed(sink: &mut SceneSink) {
    sink.on_camera(&intrinsics()).expect("camera");
    sink.on_query(&Query {
        id: Some("q1".into()),
        text: "How far is the chair from the dining table?".into(),
        options: vec![],
        question_type: Some("object_abs_distance".into()),
    })
    .expect("query");
    for index in 0..2u64 {
        let frame = Frame {
            index,
            timestamp_ns: index * 33_000_000,
            width: W,
            height: H,
            format: PixelFormat::Rgb8,
            total: Some(2),
        };
        let pixels: Vec<u8> = (0..W * H * 3)
            .map(|i| (i % 251) as u8 ^ (index as u8 * 40))
            .collect();
        sink.on_frame(&frame, &pixels).expect("frame");
        let depth = Depth {
            index,
            width: W,
            height: H,
            source: "sensor".into(),
            metric: true,
        };
        let depth_px: Vec<u8> = (0..W * H)
            .flat_map(|i| (1.0_f32 + i as f32 * 0.001).to_le_bytes())
            .collect();
        sink.on_depth(&depth, &depth_px).expect("depth");
        sink.on_detections(&Detections {
            index,
            detections: vec![
                Detection {
                    bbox: [2.0, 3.0, 12.0, 15.0],
                    label: "chair".into(),
                    score: 0.91,
                },
                Detection {
                    bbox: [14.0, 4.0, 30.0, 20.0],
                    label: "dining table".into(),
                    score: 0.77,
                },
            ],
            source: "detect.test".into(),
        })
        .expect("detections");
        let chair = cloud_in_camera(index, [0.0, 0.0, 2.0]);
        let table = cloud_in_camera(index, [1.0, 0.0, 3.0]);
        let xyz: Vec<u8> = chair
            .iter()
            .chain(&table)
            .flatten()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let entry = |detection: u32, label: &str, offset: u64| ObjectPointsEntry {
            detection,
            label: label.into(),
            score: 0.9,
            bbox: [0.0; 4],
            offset,
            count: POINTS_PER_CLOUD as u64,
        };
        sink.on_object_points(
            &ObjectPoints {
                source: String::new(),
                index,
                objects: vec![
                    entry(0, "chair", 0),
                    entry(1, "dining table", POINTS_PER_CLOUD as u64),
                ],
            },
            &xyz,
        )
        .expect("points");
    }
    sink.on_tree(&Tree {
        root: 0,
        edges: vec![
            TreeEdge {
                a: 0,
                b: 1,
                weight: 0.93,
                inliers: 120,
                rmse_m: 0.02,
            },
            TreeEdge {
                a: 0,
                b: 2,
                weight: 0.81,
                inliers: 80,
                rmse_m: 0.03,
            },
        ],
    })
    .expect("tree");
    sink.on_poses(&Poses {
        root: 0,
        poses: KEY_FRAMES
            .iter()
            .map(|&f| (f, camera_pose(f as f64 * 0.5)))
            .collect(),
        unaligned: vec![],
    })
    .expect("poses");
    sink.on_memory(&memory()).expect("memory");
    let (bw, bh) = (16u32, 16u32);
    let bev: Vec<u8> = (0..bw * bh * 3).map(|i| (i * 7 % 256) as u8).collect();
    sink.on_memory_image(
        &MemoryImage {
            width: bw,
            height: bh,
            text: "chair #1 ...".into(),
            format: "bev+text".into(),
        },
        &bev,
    )
    .expect("bev");
    sink.on_answer(&Answer {
        question_id: Some("q1".into()),
        question: "How far is the chair from the dining table?".into(),
        raw: "About 1.4 metres.".into(),
        parsed: Some(serde_json::json!(1.4)),
        ms: 12.5,
        backend: "answer.test".into(),
    })
    .expect("answer");
}
