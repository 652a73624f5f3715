//! `detect::real_boxes`: the pure geometry and matching on hand-made cases, then the
//! projection of the real ScanNet boxes and CenterNet's recall on the real frames (skipped,
//! with a line saying so, when the research data is not on this machine).

use std::collections::BTreeSet;
use std::path::PathBuf;

use sm_messages::Detection;
use sm_perceive::detect::real_boxes::{
    box_corners, coco_class, default_data_root, match_greedy, project_box, project_scene,
    scene_dir, score_detections, AnnotatedFrame, AnnotatedObject, Annotations, GtBox, Pinhole,
    RealBoxes, Rigid, VisibilityRule, ANNOTATIONS_FILE, DATA_ENV, SCANNET_TO_COCO,
};
use sm_perceive::detect::{iou, load_detector, DetectConfig};

/// 100 x 100 pixels, focal length 100, principal point in the middle.
const CAMERA: Pinhole = Pinhole {
    fx: 100.0,
    fy: 100.0,
    cx: 50.0,
    cy: 50.0,
    width: 100,
    height: 100,
};

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-9
}

fn det(label: &str, bbox: [f32; 4], score: f32) -> Detection {
    Detection {
        bbox,
        label: label.to_string(),
        score,
    }
}

#[test]
fn iou_of_hand_made_boxes() {
    let a = [0.0, 0.0, 10.0, 10.0];
    assert_eq!(iou(a, a), 1.0);
    // Half of each overlaps: 50 / (100 + 100 - 50).
    assert!((iou(a, [5.0, 0.0, 15.0, 10.0]) - 1.0 / 3.0).abs() < 1e-6);
    // One inside the other: 50 / 100.
    assert_eq!(iou(a, [0.0, 0.0, 5.0, 10.0]), 0.5);
    // Touching edges share no area.
    assert_eq!(iou(a, [10.0, 0.0, 20.0, 10.0]), 0.0);
    // A 2 x 2 corner overlap: 4 / (100 + 100 - 4).
    assert!((iou(a, [8.0, 8.0, 18.0, 18.0]) - 4.0 / 196.0).abs() < 1e-7);
}

#[test]
fn box_in_front_projects_to_the_hand_computed_box() {
    // x, y in [-1, 1], z in [3, 5]: the extremes are the near face, at 100 * 1 / 3 px.
    let corners = box_corners([0.0, 0.0, 4.0], [2.0, 2.0, 2.0]);
    let p = project_box(&corners, [0.0, 0.0, 4.0], &CAMERA, 0.1).expect("in front");
    let third = 100.0 / 3.0;
    let want = [50.0 - third, 50.0 - third, 50.0 + third, 50.0 + third];
    for (got, want) in p.full.iter().zip(want) {
        assert!(close(*got, want), "{:?}", p.full);
    }
    assert_eq!(p.clipped, Some(p.full));
    assert_eq!(p.centre, Some([50.0, 50.0]));
    assert!(close(p.visible_fraction(), 1.0));
    assert!(VisibilityRule::default().keeps(&p, &CAMERA));
}

#[test]
fn box_behind_the_camera_is_dropped() {
    let corners = box_corners([0.0, 0.0, -3.0], [2.0, 2.0, 2.0]);
    assert_eq!(project_box(&corners, [0.0, 0.0, -3.0], &CAMERA, 0.1), None);
    // Through the whole scene path too: an identity pose sees the box in front, not the one
    // behind.
    let annotations = Annotations {
        intrinsics_color_4x4: [
            [100.0, 0.0, 50.0, 0.0],
            [0.0, 100.0, 50.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
        ],
        image_size_wh: [100, 100],
        frames: vec![AnnotatedFrame {
            image: String::from("f.jpg"),
            cam_to_world_4x4: [
                [1.0, 0.0, 0.0, 0.0],
                [0.0, 1.0, 0.0, 0.0],
                [0.0, 0.0, 1.0, 0.0],
                [0.0, 0.0, 0.0, 1.0],
            ],
        }],
        objects: vec![
            AnnotatedObject {
                name: String::from("bed"),
                unaligned_center: [0.0, 0.0, -3.0],
                unaligned_size: [2.0, 2.0, 2.0],
            },
            AnnotatedObject {
                name: String::from("sofa"),
                unaligned_center: [0.0, 0.0, 4.0],
                unaligned_size: [2.0, 2.0, 2.0],
            },
        ],
    };
    let frames = project_scene(&annotations, &VisibilityRule::default()).expect("projects");
    assert_eq!(frames.len(), 1);
    let objects: Vec<(usize, Option<&str>, bool)> = frames[0]
        .iter()
        .map(|b| (b.object, b.coco_label, b.kept))
        .collect();
    assert_eq!(objects, vec![(1, Some("couch"), true)]);
}

#[test]
fn box_across_the_near_plane_is_clipped_then_dropped_as_mostly_outside() {
    // x, y in [-0.5, 0.5], z in [0, 2]: the far face projects to 50 +- 25, the edges cross
    // z = 0.1 at x = +-0.5, i.e. 50 +- 500.
    let corners = box_corners([0.0, 0.0, 1.0], [1.0, 1.0, 2.0]);
    let p = project_box(&corners, [0.0, 0.0, 1.0], &CAMERA, 0.1).expect("partly in front");
    let want = [-450.0, -450.0, 550.0, 550.0];
    for (got, want) in p.full.iter().zip(want) {
        assert!((got - want).abs() < 1e-6, "{:?}", p.full);
    }
    assert_eq!(p.clipped, Some([0.0, 0.0, 100.0, 100.0]));
    assert!(close(p.visible_fraction(), 0.01));
    // Its centre is in view, but 1 % of it is: not kept.
    assert_eq!(p.centre, Some([50.0, 50.0]));
    assert!(!VisibilityRule::default().keeps(&p, &CAMERA));
}

#[test]
fn small_or_off_centre_boxes_are_not_kept() {
    // 0.2 m at 4 m: 5 x 5 px, under 32 x 32.
    let small = box_corners([0.0, 0.0, 4.0], [0.2, 0.2, 0.2]);
    let p = project_box(&small, [0.0, 0.0, 4.0], &CAMERA, 0.1).expect("in front");
    assert!(p.clipped.is_some());
    assert!(!VisibilityRule::default().keeps(&p, &CAMERA));
    // Centre at x = 2.4 m, 4 m away: pixel 110, right of the image, while a 42 px wide,
    // 67 px tall part is in view. With the share rule off, the centre rule alone drops it.
    let rule = VisibilityRule {
        min_visible_fraction: 0.0,
        ..VisibilityRule::default()
    };
    let right = box_corners([2.4, 0.0, 4.0], [4.0, 2.0, 2.0]);
    let p = project_box(&right, [2.4, 0.0, 4.0], &CAMERA, 0.1).expect("in front");
    let c = p.clipped.expect("partly in view");
    assert!((c[2] - c[0]) * (c[3] - c[1]) > 1024.0, "{c:?}");
    assert!(p.centre.is_some_and(|[u, _]| u > 100.0));
    assert!(!rule.keeps(&p, &CAMERA));
    // The same box centred at x = 1.6 m (pixel 90) is kept.
    let inside = box_corners([1.6, 0.0, 4.0], [4.0, 2.0, 2.0]);
    let p = project_box(&inside, [1.6, 0.0, 4.0], &CAMERA, 0.1).expect("in front");
    assert!(rule.keeps(&p, &CAMERA));
}

#[test]
fn camera_from_world_inverts_the_pose() {
    // Camera at (1, 2, 3), turned 90 degrees about the world z axis.
    let cam_to_world = [
        [0.0, -1.0, 0.0, 1.0],
        [1.0, 0.0, 0.0, 2.0],
        [0.0, 0.0, 1.0, 3.0],
        [0.0, 0.0, 0.0, 1.0],
    ];
    let world_from_camera = Rigid::from_4x4(&cam_to_world).expect("rigid");
    let camera_from_world = world_from_camera.inverse();
    assert_eq!(camera_from_world.apply([1.0, 2.0, 3.0]), [0.0, 0.0, 0.0]);
    // The world point one metre along world +y is one metre along the camera's +x.
    let p = camera_from_world.apply([1.0, 3.0, 3.0]);
    assert!(
        close(p[0], 1.0) && close(p[1], 0.0) && close(p[2], 0.0),
        "{p:?}"
    );
    let round_trip = world_from_camera.apply(camera_from_world.apply([0.3, -4.0, 7.5]));
    for (got, want) in round_trip.iter().zip([0.3, -4.0, 7.5]) {
        assert!(close(*got, want), "{round_trip:?}");
    }
    let mut scaled = cam_to_world;
    scaled[0][1] = -2.0;
    assert!(Rigid::from_4x4(&scaled).is_err());
    let mut lost = cam_to_world;
    lost[0][3] = f64::NEG_INFINITY;
    assert!(Rigid::from_4x4(&lost).is_err());
}

#[test]
fn greedy_matching_takes_the_best_overlaps_one_to_one() {
    let a = [0.0, 0.0, 10.0, 10.0];
    let b = [10.0, 0.0, 20.0, 10.0];
    let gt = [("cup", a), ("cup", b)];
    let detections = [
        // Overlaps a by 60 / 140 and b by 40 / 160.
        det("cup", [4.0, 0.0, 14.0, 10.0], 0.9),
        // Exactly a.
        det("cup", a, 0.5),
        // Exactly b, wrong class.
        det("bowl", b, 0.8),
    ];
    let m = match_greedy(&gt, &detections, 0.2);
    // a goes to the exact box although the first detection scores higher; b then takes the
    // first detection; the bowl matches nothing.
    assert_eq!(m.gt[0], Some((1, 1.0)));
    let (d, overlap) = m.gt[1].expect("b matched");
    assert_eq!(d, 0);
    assert!((overlap - 0.25).abs() < 1e-6);
    assert_eq!(m.detections, vec![Some(1), Some(0), None]);
    // At 0.5 only the exact match survives.
    let m = match_greedy(&gt, &detections, 0.5);
    assert_eq!(m.gt, vec![Some((1, 1.0)), None]);
    assert_eq!(m.detections, vec![None, Some(0), None]);
}

#[test]
fn scoring_counts_recall_unmatched_ignored_and_unannotated() {
    let gt_box = |object, label: &'static str, bbox, kept| GtBox {
        frame: 0,
        object,
        scannet_label: label.to_string(),
        coco_label: coco_class(label),
        bbox,
        visible_fraction: 1.0,
        kept,
    };
    let frames = vec![vec![
        gt_box(0, "sofa", [0.0, 0.0, 100.0, 100.0], true),
        gt_box(1, "table", [200.0, 0.0, 300.0, 100.0], true),
        gt_box(2, "table", [400.0, 0.0, 500.0, 100.0], false),
        gt_box(3, "cabinet", [600.0, 0.0, 700.0, 100.0], true),
    ]];
    let detections = vec![vec![
        // IoU 0.4 with the sofa: a hit at 0.3 only.
        det("couch", [0.0, 0.0, 40.0, 100.0], 0.9),
        // On the dropped table: ignored.
        det("dining table", [400.0, 0.0, 500.0, 100.0], 0.8),
        // Nowhere near a table: unmatched.
        det("dining table", [800.0, 0.0, 900.0, 100.0], 0.7),
        // Not annotated in the scene: not judged.
        det("chair", [200.0, 0.0, 300.0, 100.0], 0.6),
    ]];
    let classes: BTreeSet<&str> = ["couch", "dining table", "bed"].into_iter().collect();
    let r = score_detections(&frames, &detections, &classes).expect("scores");
    assert_eq!(r.overall.gt, 2);
    assert_eq!((r.overall.hits_iou50, r.overall.hits_iou30), (0, 1));
    assert_eq!(r.per_class["couch"].recall_iou30(), Some(1.0));
    assert_eq!(r.per_class["couch"].recall_iou50(), Some(0.0));
    assert_eq!(r.per_class["dining table"].recall_iou30(), Some(0.0));
    assert_eq!(r.per_class["bed"].gt, 0);
    assert_eq!(r.per_class["bed"].recall_iou30(), None);
    assert_eq!(r.annotated_class_detections, 3);
    assert_eq!(r.unmatched_detections, 1);
    assert_eq!(r.ignored_detections, 1);
    assert_eq!(r.unannotated_class_detections["chair"], 1);
    assert_eq!(r.hits.len(), 1);
    assert_eq!((r.hits[0].object, r.hits[0].label.as_str()), (0, "couch"));
    assert!(score_detections(&frames, &[], &classes).is_err());
}

#[test]
fn the_label_map_targets_coco_classes() {
    assert_eq!(coco_class("sofa"), Some("couch"));
    assert_eq!(coco_class("desk"), Some("dining table"));
    assert_eq!(coco_class("bed"), Some("bed"));
    assert_eq!(coco_class("cabinet"), None);
    assert_eq!(coco_class("spaceship"), None);
    let labels_file =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../models/coco80_labels.txt");
    let text = std::fs::read_to_string(&labels_file).expect("COCO labels");
    let coco: BTreeSet<&str> = text.lines().map(str::trim).collect();
    for (scannet, target) in SCANNET_TO_COCO {
        if let Some(target) = target {
            assert!(
                coco.contains(target),
                "{scannet} -> {target} is not a COCO-80 label"
            );
        }
    }
}

/// The real scene, or `None` (after saying why) when the data is not here.
fn real_scene() -> Option<RealBoxes> {
    let dir = scene_dir(&default_data_root());
    if !dir.join(ANNOTATIONS_FILE).is_file() {
        println!(
            "skipped: real data not found at {} (set {DATA_ENV})",
            dir.display()
        );
        return None;
    }
    Some(RealBoxes::load(&dir, &VisibilityRule::default()).expect("real scene loads"))
}

fn kept(scene: &RealBoxes, frame: usize) -> Vec<(usize, &str)> {
    scene.gt[frame]
        .iter()
        .filter(|b| b.kept)
        .map(|b| (b.object, b.scannet_label.as_str()))
        .collect()
}

#[test]
fn real_scannet_boxes_project_where_the_frames_show_them() {
    let Some(scene) = real_scene() else {
        return;
    };
    assert_eq!(scene.images.len(), 3);
    // Measured, and checked by eye on the frames: 00000 shows the low table and the cloth
    // wardrobe, 00011 the desk and the bin, 00102 the TV cabinet, the sofa and the ottoman
    // (a "table"; behind the sofa back, which without depth cannot be seen).
    assert_eq!(scene.kept_per_frame(), vec![2, 2, 3]);
    assert_eq!(kept(&scene, 0), vec![(15, "table"), (19, "cabinet")]);
    assert_eq!(kept(&scene, 1), vec![(6, "desk"), (11, "garbagebin")]);
    assert_eq!(
        kept(&scene, 2),
        vec![(7, "cabinet"), (12, "sofa"), (14, "table")]
    );
    assert_eq!(scene.scored_boxes(), 4);
    // The bed (object 17) is off the left edge of 00011, only its post in view: it projects
    // into the image but its centre does not, so it is not ground truth anywhere.
    let bed: Vec<&GtBox> = scene
        .gt
        .iter()
        .flatten()
        .filter(|b| b.object == 17)
        .collect();
    assert_eq!(bed.len(), 1);
    assert_eq!((bed[0].frame, bed[0].kept), (1, false));
    assert_eq!(bed[0].bbox[0], 0.0);
    assert!(bed[0].bbox[2] < 300.0, "{:?}", bed[0].bbox);
    // The sofa fills the bottom of 00102 and the low table the bottom right of 00000; boxes
    // computed independently (numpy) from the same JSON.
    let find = |frame: usize, object: usize| {
        scene.gt[frame]
            .iter()
            .find(|b| b.object == object)
            .unwrap_or_else(|| panic!("object {object} not in frame {frame}"))
            .bbox
    };
    for (frame, object, want) in [
        (2, 12, [0.0, 253.0, 1296.0, 968.0]),
        (0, 15, [538.0, 363.0, 1296.0, 968.0]),
        (1, 11, [142.0, 515.0, 403.0, 804.0]),
    ] {
        let got = find(frame, object);
        for (g, w) in got.iter().zip(want) {
            assert!(
                (g - w).abs() < 1.0,
                "frame {frame} object {object}: {got:?}"
            );
        }
    }
    // Every kept box lies inside its 1296 x 968 frame.
    for b in scene.gt.iter().flatten().filter(|b| b.kept) {
        assert!(b.bbox[0] >= 0.0 && b.bbox[1] >= 0.0, "{b:?}");
        assert!(b.bbox[2] <= 1296.0 && b.bbox[3] <= 968.0, "{b:?}");
    }
}

#[test]
fn centernet_recall_on_real_scannet_frames() {
    let Some(scene) = real_scene() else {
        return;
    };
    if let Err(e) = sm_onnx::find_library() {
        panic!("ONNX Runtime is needed (run tools/fetch-onnxruntime.sh): {e}");
    }
    let mut detector =
        load_detector("detect.centernet", DetectConfig::default()).expect("CenterNet loads");
    let detections = scene.detect(detector.as_mut()).expect("detects");
    let report = scene.score(&detections).expect("scores");
    // Measured at the default threshold 0.3: the sofa in 00102 is found (IoU 0.705); the
    // three tables and desks are not.
    let couch = report.per_class["couch"];
    assert_eq!(couch.gt, 1);
    assert_eq!(couch.recall_iou50(), Some(1.0));
    let hit = report
        .hits
        .iter()
        .find(|h| h.object == 12)
        .expect("the sofa is found");
    assert_eq!((hit.frame, hit.label.as_str()), (2, "couch"));
    assert!((0.6..0.8).contains(&hit.iou), "sofa IoU {}", hit.iou);
    // A matcher that ignored classes would pair the chair of 00011 with the desk.
    let tables = report.per_class["dining table"];
    assert_eq!(tables.gt, 3);
    assert_eq!(tables.hits_iou30, 0);
    assert_eq!(report.per_class["bed"].gt, 0);
    assert_eq!(report.overall.gt, 4);
    let recall30 = report.recall_iou30().expect("boxes to find");
    assert!(recall30 >= 0.25 - 0.1, "recall at IoU 0.3 {recall30}");
    // The one annotated-class detection is the sofa's; chairs, books and remotes are not
    // annotated in this scene and are only counted.
    assert_eq!(report.annotated_class_detections, 1);
    assert_eq!(report.unmatched_detections, 0);
    assert!(report.unannotated_class_detections.contains_key("chair"));
}
