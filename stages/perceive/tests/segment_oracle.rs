//! `segment.oracle` on a hand-built instance image: a table partly hidden by a chair in
//! front of it. Each detection must get exactly its own instance's visible pixels, a box
//! that matches nothing must get none, and the pixels back-project onto the depth.

use std::collections::{BTreeMap, BTreeSet};

use sm_messages::{CameraIntrinsics, Detection};
use sm_perceive::depth::{DepthMap, OutputKind};
use sm_perceive::detect::oracle_detections;
use sm_perceive::objects::{points_in_camera_for_frame, ObjectParams};
use sm_perceive::segment::{oracle_masks, OracleMask};

const W: u32 = 12;
const H: u32 = 8;
const TABLE: u16 = 1;
const CHAIR: u16 = 2;
const FAR_CHAIR: u16 = 3;

/// 12x8: the table fills x 2..10, y 1..6 (40 px); the chair (x 4..7, y 3..8, 15 px) stands
/// in front of it and hides 9 of them; a second chair sits at x 10..12, y 6..8 (4 px).
fn scene() -> (Vec<u16>, BTreeMap<u32, String>) {
    let mut ids = vec![0u16; (W * H) as usize];
    let mut paint = |x0: u32, x1: u32, y0: u32, y1: u32, id: u16| {
        for y in y0..y1 {
            for x in x0..x1 {
                ids[(y * W + x) as usize] = id;
            }
        }
    };
    paint(2, 10, 1, 6, TABLE);
    paint(4, 7, 3, 8, CHAIR);
    paint(10, 12, 6, 8, FAR_CHAIR);
    let labels = BTreeMap::from([
        (u32::from(TABLE), "table".to_string()),
        (u32::from(CHAIR), "chair".to_string()),
        (u32::from(FAR_CHAIR), "chair".to_string()),
    ]);
    (ids, labels)
}

fn pixels_of(ids: &[u16], id: u16) -> BTreeSet<(u32, u32)> {
    (0..H)
        .flat_map(|y| (0..W).map(move |x| (x, y)))
        .filter(|&(x, y)| ids[(y * W + x) as usize] == id)
        .collect()
}

fn pixels(m: &OracleMask) -> BTreeSet<(u32, u32)> {
    m.mask.pixels().collect()
}

fn detection(label: &str, bbox: [f32; 4]) -> Detection {
    Detection {
        bbox,
        label: label.into(),
        score: 1.0,
    }
}

#[test]
fn each_oracle_box_gets_exactly_its_instances_visible_pixels() {
    let (ids, labels) = scene();
    // The boxes detect.oracle reports for this image.
    let detections = oracle_detections(&ids, W, H, &labels, 1).expect("detections");
    assert_eq!(detections.len(), 3);
    let masks = oracle_masks(&ids, W, H, &labels, &detections, 0.5).expect("masks");
    assert_eq!(masks.len(), detections.len());
    for (d, m) in detections.iter().zip(&masks) {
        let id = m.instance.expect("every oracle box matches its instance");
        assert_eq!(m.iou, 1.0, "{d:?}");
        assert_eq!(labels[&id], d.label);
        assert_eq!(pixels(m), pixels_of(&ids, id as u16), "{d:?}");
    }
    let by_label = |label: &str, count: usize| {
        detections
            .iter()
            .zip(&masks)
            .find(|(d, m)| d.label == label && m.mask.count() == count)
            .map(|(_, m)| m.instance)
    };
    // The table box holds 9 chair pixels: none of them is the table's.
    assert_eq!(by_label("table", 31), Some(Some(u32::from(TABLE))));
    assert_eq!(by_label("chair", 15), Some(Some(u32::from(CHAIR))));
    assert_eq!(by_label("chair", 4), Some(Some(u32::from(FAR_CHAIR))));
}

#[test]
fn a_box_is_cut_to_its_instance_inside_the_box() {
    let (ids, labels) = scene();
    // Half the table's box, shifted right: IoU 20 / 60.
    let shifted = [detection("table", [6.0, 1.0, 14.0, 6.0])];
    let strict = oracle_masks(&ids, W, H, &labels, &shifted, 0.5).expect("masks");
    assert_eq!(strict[0].instance, None);
    assert_eq!(strict[0].mask.count(), 0);
    let loose = oracle_masks(&ids, W, H, &labels, &shifted, 0.3).expect("masks");
    assert_eq!(loose[0].instance, Some(u32::from(TABLE)));
    assert!((loose[0].iou - 1.0 / 3.0).abs() < 1e-6);
    // Table pixels at x 6..10: 20, less the chair's column x = 6 over y 3..6.
    assert_eq!(loose[0].mask.count(), 17);
    assert!(pixels(&loose[0]).iter().all(|&(x, _)| x >= 6));
}

#[test]
fn boxes_that_match_nothing_get_no_pixels() {
    let (ids, labels) = scene();
    let detections = [
        // Right box, wrong label.
        detection("sofa", [2.0, 1.0, 10.0, 6.0]),
        // A chair label on the table's box: the chair's box overlaps it by 9 / 46 only.
        detection("chair", [2.0, 1.0, 10.0, 6.0]),
        // Background.
        detection("table", [0.0, 6.0, 3.0, 8.0]),
    ];
    let masks = oracle_masks(&ids, W, H, &labels, &detections, 0.5).expect("masks");
    assert_eq!(masks.len(), 3);
    for m in &masks {
        assert_eq!((m.instance, m.mask.count(), m.iou), (None, 0, 0.0));
    }
}

#[test]
fn oracle_pixels_back_project_onto_the_depth_and_skip_invalid_depth() {
    let (ids, labels) = scene();
    let detections = vec![
        detection("table", [2.0, 1.0, 10.0, 6.0]),
        detection("sofa", [2.0, 1.0, 10.0, 6.0]),
        detection("chair", [4.0, 3.0, 7.0, 8.0]),
    ];
    let masks: Vec<_> = oracle_masks(&ids, W, H, &labels, &detections, 0.5)
        .expect("masks")
        .into_iter()
        .map(|m| m.mask)
        .collect();
    let mut depth = DepthMap {
        width: W,
        height: H,
        values: vec![2.5; (W * H) as usize],
        kind: OutputKind::Metric,
    };
    // Two table pixels without depth (a sensor hole).
    depth.values[(W + 2) as usize] = 0.0;
    depth.values[(W + 3) as usize] = 0.0;
    let camera = CameraIntrinsics {
        fx: 10.0,
        fy: 10.0,
        cx: 5.5,
        cy: 3.5,
        width: W,
        height: H,
    };
    let params = ObjectParams {
        outlier_k: 1e3,
        stride: 1,
        min_points: 1,
        ..ObjectParams::default()
    };
    let (meta, points) =
        points_in_camera_for_frame(4, &detections, Some(&masks), &depth, &camera, &params)
            .expect("points");
    // The unmatched sofa has no points: its entry is dropped, the others keep their order.
    let entries: Vec<(u32, &str, u64)> = meta
        .objects
        .iter()
        .map(|e| (e.detection, e.label.as_str(), e.count))
        .collect();
    assert_eq!(entries, vec![(0, "table", 29), (2, "chair", 15)]);
    assert_eq!(points.len(), 44);
    assert!(points.iter().all(|p| p[2] == 2.5));
    // The chair's first point is its top-left pixel (4, 3), right after the table's.
    let first_chair = points[meta.objects[1].offset as usize];
    assert_eq!(first_chair, [(4.0 - 5.5) * 0.25, (3.0 - 3.5) * 0.25, 2.5]);
}

/// Median of `v` (0 when empty).
fn median(mut v: Vec<f32>) -> f32 {
    v.sort_by(f32::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(0.0)
}

/// Median relative error of each object's median point depth against the exact depth of
/// its instance's visible pixels, per object of `meta`.
fn depth_errors(
    meta: &sm_messages::ObjectPoints,
    points: &[[f32; 3]],
    detections: &[Detection],
    truth: &BTreeMap<[u32; 4], f32>,
) -> Vec<f32> {
    meta.objects
        .iter()
        .map(|e| {
            let slice = &points[e.offset as usize..(e.offset + e.count) as usize];
            let z = median(slice.iter().map(|p| p[2]).collect());
            let b = detections[e.detection as usize].bbox.map(|v| v as u32);
            let gt = truth[&b];
            (z - gt).abs() / gt
        })
        .collect()
}

#[test]
fn on_a_rendered_room_oracle_masks_are_the_instances_and_land_on_their_depth() {
    use sm_scene::render::{render_scene, RenderOptions};
    use sm_scene::{random_layout, SceneDir};

    let tmp = tempfile::tempdir().expect("tempdir");
    let opts = RenderOptions {
        frames: 24,
        seed: 5,
        width: 160,
        height: 120,
        images_dir: std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/images"),
        texture_detail: 0.05,
        name: "segment-oracle-test".into(),
        questions: false,
        ..RenderOptions::default()
    };
    render_scene(&random_layout(5), &opts, tmp.path()).expect("render");
    let scene = SceneDir::open(tmp.path()).expect("open");
    // The stage accepts the rendered scene as its `scene` parameter.
    let params: sm_perceive::stage::OracleSegmentParams = serde_json::from_value(
        serde_json::json!({"scene": tmp.path(), "min_iou": 0.5, "outlier_k": 3.0, "stride": 2, "min_points": 20, "smooth_px": 2, "exclusive": true}),
    )
    .expect("params");
    let config: sm_graph::NodeConfig = serde_json::from_value(serde_json::json!({
        "run_id": "t", "graph": "g", "id": "segment", "kind": "segment.oracle",
        "params": {}, "inputs": {}, "outputs": {}, "out_dir": tmp.path(),
        "iceoryx_prefix": "iox2_t_",
    }))
    .expect("node config");
    <sm_perceive::stage::SegmentOracle as sm_runtime::Stage>::new(params, &config)
        .expect("segment.oracle opens a rendered scene");
    let labels: BTreeMap<u32, String> = scene
        .objects()
        .expect("objects")
        .expect("gt/objects.json")
        .into_iter()
        .map(|o| (o.id, o.label))
        .collect();
    let cam = *scene.camera();
    let camera = cam.intrinsics();
    let (w, h) = (cam.width, cam.height);
    let (mut oracle_err, mut cluster_err) = (Vec::new(), Vec::new());
    let mut objects = 0;
    for index in 0..scene.len() {
        let ids = scene.instances(index).expect("read").expect("gt/instances");
        let gt_depth = scene.gt_depth(index).expect("read").expect("gt/depth");
        let sensor = scene.depth(index).expect("read").expect("depth/");
        let detections = oracle_detections(&ids, w, h, &labels, 30).expect("detections");
        let found = oracle_masks(&ids, w, h, &labels, &detections, 0.5).expect("masks");
        let mut truth = BTreeMap::new();
        for (d, m) in detections.iter().zip(&found) {
            let id = m.instance.expect("an oracle box always matches");
            let own = pixels_of_sized(&ids, w, h, id);
            assert_eq!(m.mask.pixels().collect::<BTreeSet<_>>(), own);
            let z = median(
                own.iter()
                    .map(|&(x, y)| gt_depth[(y * w + x) as usize])
                    .filter(|z| *z > 0.0)
                    .collect(),
            );
            truth.insert(d.bbox.map(|v| v as u32), z);
        }
        objects += detections.len();
        let depth = DepthMap {
            width: w,
            height: h,
            values: sensor,
            kind: OutputKind::Metric,
        };
        let masks: Vec<_> = found.into_iter().map(|m| m.mask).collect();
        let params = ObjectParams::default();
        let (meta, points) = points_in_camera_for_frame(
            index as u64,
            &detections,
            Some(&masks),
            &depth,
            &camera,
            &params,
        )
        .expect("oracle points");
        oracle_err.extend(depth_errors(&meta, &points, &detections, &truth));
        let (meta, points) =
            points_in_camera_for_frame(index as u64, &detections, None, &depth, &camera, &params)
                .expect("cluster points");
        cluster_err.extend(depth_errors(&meta, &points, &detections, &truth));
    }
    let worst = oracle_err.iter().copied().fold(0.0f32, f32::max);
    let mean = |v: &[f32]| v.iter().sum::<f32>() / v.len().max(1) as f32;
    eprintln!(
        "{objects} detections; oracle: {} objects, mean {:.4}, worst {worst:.4}; depth cluster: {} objects, mean {:.4}, worst {:.4}",
        oracle_err.len(),
        mean(&oracle_err),
        cluster_err.len(),
        mean(&cluster_err),
        cluster_err.iter().copied().fold(0.0f32, f32::max),
    );
    assert!(
        objects >= 30,
        "the walk shows too little: {objects} detections"
    );
    // Only objects too small for `min_points` at stride 2 go without points.
    assert!(
        oracle_err.len() >= objects * 9 / 10,
        "{} of {objects} objects",
        oracle_err.len()
    );
    // Its own pixels put every object at its depth (sensor noise only); the depth cluster,
    // which can take an occluder or the floor for the object, does worse on average.
    assert!(worst <= 0.05, "worst oracle depth error {worst:.4}");
    assert!(mean(&oracle_err) <= mean(&cluster_err));
}

fn pixels_of_sized(ids: &[u16], w: u32, h: u32, id: u32) -> BTreeSet<(u32, u32)> {
    (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .filter(|&(x, y)| u32::from(ids[(y * w + x) as usize]) == id)
        .collect()
}
