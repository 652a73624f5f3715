//! The perception stages as real processes: a rendered scene's frames and sensor depth
//! through detect.oracle (keyframes unwired: every frame), segment.depth and
//! embed.mobilenetv2, checked against the scene's ground truth.
//!
//! Needs `cargo build -p smrun -p sm-source -p sm-perceive --bins` first.

use crate::common;

use std::collections::BTreeMap;
use std::path::Path;

use common::*;
use sm_scene::SceneDir;

const FRAMES: u64 = 10;
const MIN_PIXELS: u64 = 100;

fn read_lines(path: &Path) -> Vec<serde_json::Value> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{}: {e}", path.display())))
        .collect()
}

fn bbox_of(v: &serde_json::Value) -> [u32; 4] {
    let b: Vec<u32> = v
        .as_array()
        .expect("bbox")
        .iter()
        .map(|x| x.as_f64().expect("number") as u32)
        .collect();
    [b[0], b[1], b[2], b[3]]
}

/// Per instance id: pixel extent (x2/y2 exclusive, the oracle's box) and the median
/// ground-truth depth over its pixels.
fn instance_truth(scene: &SceneDir, index: usize) -> BTreeMap<u32, ([u32; 4], f32)> {
    let w = scene.camera().width as usize;
    let ids = scene.instances(index).unwrap().expect("gt/instances");
    let depth = scene.gt_depth(index).unwrap().expect("gt/depth");
    let mut per: BTreeMap<u32, ([u32; 4], Vec<f32>)> = BTreeMap::new();
    for (i, &id) in ids.iter().enumerate() {
        if id == 0 {
            continue;
        }
        let (x, y) = ((i % w) as u32, (i / w) as u32);
        let e = per
            .entry(u32::from(id))
            .or_insert(([x, y, x + 1, y + 1], Vec::new()));
        e.0 = [
            e.0[0].min(x),
            e.0[1].min(y),
            e.0[2].max(x + 1),
            e.0[3].max(y + 1),
        ];
        if depth[i] > 0.0 {
            e.1.push(depth[i]);
        }
    }
    per.into_iter()
        .map(|(id, (b, mut z))| {
            z.sort_by(f32::total_cmp);
            (id, (b, z.get(z.len() / 2).copied().unwrap_or(0.0)))
        })
        .collect()
}

#[test]
fn oracle_detections_object_points_and_similarity_match_the_ground_truth() {
    let tmp = tempfile::tempdir().unwrap();
    let scene_dir = tmp.path().join("scene");
    render_random_scene(&scene_dir, FRAMES);
    let out = tmp.path().join("out");
    let scene_arg = format!("\"{}\"", scene_dir.display());
    let o = run(&[
        "tests/graphs/perceive.toml",
        "--out",
        out.to_str().unwrap(),
        "--set",
        &format!("source.path={scene_arg}"),
        "--set",
        &format!("detect.scene={scene_arg}"),
        "--set",
        &format!("detect.min_pixels={MIN_PIXELS}"),
    ]);
    let log = text(&o);
    assert!(o.status.success(), "{log}");
    assert!(log.contains("ORACLE"), "oracle use is not reported: {log}");

    let scene = SceneDir::open(&scene_dir).unwrap();
    let labels: BTreeMap<u32, String> = scene
        .objects()
        .unwrap()
        .expect("gt/objects.json")
        .into_iter()
        .map(|o| (o.id, o.label))
        .collect();
    let visibility = scene.visibility().unwrap().expect("gt/visibility.json");

    // Detections: every frame (keyframes unwired), exactly the objects visible with at
    // least MIN_PIXELS pixels, boxes = their pixel extents.
    let detections = read_lines(&out.join("detect.detections.jsonl"));
    assert_eq!(detections.len() as u64, FRAMES);
    let mut objects_seen = 0;
    let mut truth_of_frame = BTreeMap::new();
    for (d, frame) in detections.iter().zip(&visibility.frames) {
        assert_eq!(d["index"].as_u64(), Some(frame.index));
        assert_eq!(d["source"], "detect.oracle");
        let truth = instance_truth(&scene, frame.index as usize);
        let mut expected: Vec<(String, [u32; 4])> = frame
            .visible
            .iter()
            .filter(|v| v.pixels >= MIN_PIXELS && labels.contains_key(&v.id))
            .map(|v| (labels[&v.id].clone(), truth[&v.id].0))
            .collect();
        let mut got: Vec<(String, [u32; 4])> = d["detections"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| {
                (
                    x["label"].as_str().unwrap().to_string(),
                    bbox_of(&x["bbox"]),
                )
            })
            .collect();
        expected.sort();
        got.sort();
        assert_eq!(got, expected, "frame {}", frame.index);
        objects_seen += got.len();
        truth_of_frame.insert(frame.index, truth);
    }
    assert!(
        objects_seen >= 10,
        "the scene shows too little: {objects_seen} detections"
    );

    // Object points: one message per Detections; each object's median depth against the
    // ground-truth median depth of its instance. The depth cluster cannot separate an object
    // from floor it stands on at the same depth (a sofa seen obliquely), so the bound is
    // statistical: most objects within 5%, every one within 20%.
    let points = read_lines(&out.join("segment.points.jsonl"));
    assert_eq!(points.len(), detections.len());
    let mut errors = Vec::new();
    for (p, d) in points.iter().zip(&detections) {
        assert_eq!(p["index"], d["index"]);
        assert_eq!(p["detections_source"], "detect.oracle");
        let index = p["index"].as_u64().unwrap();
        let truth = &truth_of_frame[&index];
        let dets = d["detections"].as_array().unwrap();
        for obj in p["objects"].as_array().unwrap() {
            let det = &dets[obj["detection"].as_u64().unwrap() as usize];
            assert_eq!(obj["label"], det["label"]);
            assert_eq!(obj["bbox"], det["bbox"]);
            let bbox = bbox_of(&obj["bbox"]);
            let (_, (_, gt)) = truth
                .iter()
                .find(|(_, (b, _))| *b == bbox)
                .unwrap_or_else(|| panic!("frame {index}: no instance with box {bbox:?}"));
            let z = obj["median_z"].as_f64().unwrap();
            let err = (z - f64::from(*gt)).abs() / f64::from(*gt);
            assert!(
                err <= 0.20,
                "frame {index} {}: median depth {z:.3} m vs ground truth {gt:.3} m",
                obj["label"]
            );
            assert!(obj["count"].as_u64().unwrap() >= 20);
            errors.push(err);
        }
    }
    let checked = errors.len();
    assert!(
        checked * 10 >= objects_seen * 8,
        "only {checked} of {objects_seen} detections gave object points"
    );
    let within = errors.iter().filter(|e| **e <= 0.05).count();
    assert!(
        within * 4 >= checked * 3,
        "only {within} of {checked} objects within 5% of the ground-truth depth: {errors:?}"
    );
    errors.sort_by(f64::total_cmp);
    let median = errors[checked / 2];
    assert!(median <= 0.02, "median relative depth error {median:.3}");
    eprintln!(
        "{checked} objects, {within} within 5%, median error {:.2}%, worst {:.2}%",
        median * 100.0,
        errors[checked - 1] * 100.0
    );

    // Similarity of every frame: symmetric, unit diagonal.
    let sim: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("embed.similarity.json")).unwrap())
            .unwrap();
    let idx: Vec<u64> = sim["indices"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    assert_eq!(idx, (0..FRAMES).collect::<Vec<_>>());
    let m: Vec<f64> = sim["matrix"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let n = FRAMES as usize;
    assert_eq!(m.len(), n * n);
    for i in 0..n {
        assert!(
            (m[i * n + i] - 1.0).abs() < 1e-4,
            "diagonal {i}: {}",
            m[i * n + i]
        );
        for j in 0..n {
            assert!((m[i * n + j] - m[j * n + i]).abs() < 1e-9);
            assert!(m[i * n + j] <= 1.0 + 1e-6);
        }
    }

    let id = run_id(&out);
    assert!(
        shm_files_containing(&id).is_empty(),
        "stale shared memory: {:?}",
        shm_files_containing(&id)
    );
}

/// A stand-in with the Depth-Anything-V2 signature (`pixel_values [1,3,S,S] ->
/// predicted_depth [1,S,S]`): the channel mean, read as relative disparity.
fn tiny_depth_model(dir: &Path) {
    use sm_onnx::writer::{Attribute, GraphBuilder};
    let size = 64;
    let mut g = GraphBuilder::new("tiny_depth");
    g.input("pixel_values", sm_onnx::DType::Float32, &[1, 3, size, size])
        .output("predicted_depth", sm_onnx::DType::Float32, &[1, size, size])
        .node(
            "ReduceMean",
            &["pixel_values"],
            &["predicted_depth"],
            vec![Attribute::ints("axes", &[1]), Attribute::int("keepdims", 0)],
        );
    let bytes = g.to_model_bytes(17);
    std::fs::write(dir.join("tiny_depth.onnx"), &bytes).unwrap();
    let manifest = format!(
        r#"[[model]]
name = "depth.tiny"
file = "tiny_depth.onnx"
sha256 = "{sha}"
source = "generated by tests/tests/perceive_graph.rs"
source_version = "0"
licence = "Apache-2.0"
output_kind = "relative_disparity"
inputs = [{{ name = "pixel_values", dtype = "float32", shape = [1, 3, {size}, {size}] }}]
outputs = [{{ name = "predicted_depth", dtype = "float32", shape = [1, {size}, {size}] }}]
[model.preprocessing]
width = {size}
height = {size}
layout = "nchw"
channels = "rgb"
scale = 0.00392156862745098
mean = [0.485, 0.456, 0.406]
std = [0.229, 0.224, 0.225]
"#,
        sha = sm_onnx::sha256_bytes(&bytes)
    );
    std::fs::write(dir.join("manifest.toml"), manifest).unwrap();
}

#[test]
fn depth_model_output_is_a_frame_store_that_segment_reads_like_sensor_depth() {
    let tmp = tempfile::tempdir().unwrap();
    let scene_dir = tmp.path().join("scene");
    render_random_scene(&scene_dir, FRAMES);
    let models = tmp.path().join("models");
    std::fs::create_dir_all(&models).unwrap();
    tiny_depth_model(&models);
    let out = tmp.path().join("out");
    let scene_arg = format!("\"{}\"", scene_dir.display());
    let o = smrun()
        .env("SM_MODELS_DIR", &models)
        .args([
            "tests/graphs/perceive_depth_model.toml",
            "--out",
            out.to_str().unwrap(),
            "--set",
            &format!("source.path={scene_arg}"),
            "--set",
            &format!("detect.scene={scene_arg}"),
        ])
        .output()
        .unwrap();
    let log = text(&o);
    assert!(o.status.success(), "{log}");
    assert!(!log.contains("no depth for frame"), "{log}");

    // One aligned depth map per frame, fitted on the sensor depth.
    let depth = read_lines(&out.join("mono.depth.jsonl"));
    let indices: Vec<u64> = depth.iter().map(|d| d["index"].as_u64().unwrap()).collect();
    assert_eq!(indices, (0..FRAMES).collect::<Vec<_>>());
    for d in &depth {
        assert_eq!(d["aligned"], true, "{d}");
        assert!(d["samples"].as_u64().unwrap() >= 1000, "{d}");
        let scale = d["scale"].as_f64().unwrap();
        assert!(scale.is_finite() && scale != 0.0, "{d}");
    }

    // segment.depth found every frame's model depth in the store by index: each frame with
    // detections has object points, whose depths lie inside the room.
    let detections = read_lines(&out.join("detect.detections.jsonl"));
    let points = read_lines(&out.join("segment.points.jsonl"));
    assert_eq!(points.len(), detections.len());
    let mut objects = 0;
    for (p, d) in points.iter().zip(&detections) {
        assert_eq!(p["index"], d["index"]);
        let n_det = d["detections"].as_array().unwrap().len();
        let objs = p["objects"].as_array().unwrap();
        assert!(objs.len() <= n_det);
        if n_det > 0 {
            assert!(!objs.is_empty(), "frame {}: no object points", p["index"]);
        }
        for obj in objs {
            let z = obj["median_z"].as_f64().unwrap();
            assert!(
                z > 0.1 && z < 20.0,
                "frame {}: median depth {z}",
                p["index"]
            );
        }
        objects += objs.len();
    }
    assert!(objects > 0);
}
