//! Both COCO detectors on real weights and a real photo.

use crate::common;

use sm_perceive::detect::{iou, load_detector, DetectConfig};

fn best_cup(kind: &str) -> (f32, f32) {
    let coffee = common::image("images/coffee.png");
    let mut detector = load_detector(kind, DetectConfig::default()).expect("detector");
    assert_eq!(detector.kind(), kind);
    let detections = detector.detect(&[coffee.view()]).expect("detect").remove(0);
    let cup = detections
        .iter()
        .filter(|d| d.label == "cup")
        .max_by(|a, b| a.score.total_cmp(&b.score))
        .unwrap_or_else(|| panic!("{kind}: no cup in {detections:?}"));
    for d in &detections {
        assert!(
            d.bbox[0] >= 0.0 && d.bbox[2] <= 600.0 && d.bbox[1] >= 0.0 && d.bbox[3] <= 400.0,
            "{d:?}"
        );
        assert!(d.bbox[2] > d.bbox[0] && d.bbox[3] > d.bbox[1], "{d:?}");
    }
    (cup.score, iou(cup.bbox, common::COFFEE_CUP))
}

#[test]
fn centernet_finds_the_cup() {
    let (score, overlap) = best_cup("detect.centernet");
    assert!(score > 0.3, "score {score}");
    assert!(overlap > 0.5, "IoU with the cup region {overlap}");
}

#[test]
fn nanodet_finds_the_cup() {
    let (score, overlap) = best_cup("detect.nanodet");
    assert!(score > 0.3, "score {score}");
    assert!(overlap > 0.5, "IoU with the cup region {overlap}");
}

#[test]
fn batches_give_the_same_detections_as_single_frames() {
    let coffee = common::image("images/coffee.png");
    let tum = common::image("rgbd/TUM_color.png");
    let frames = [coffee.view(), tum.view(), coffee.view()];
    let mut batched = load_detector(
        "detect.centernet",
        DetectConfig {
            batch_size: 3,
            ..DetectConfig::default()
        },
    )
    .expect("detector");
    let all = batched.detect(&frames).expect("detect");
    assert_eq!(all.len(), 3);
    assert_eq!(all[0], all[2]);
    let single = batched.detect(&frames[1..2]).expect("detect");
    assert_eq!(all[1], single[0]);
    assert!(!all[1].is_empty());
}

#[test]
fn unknown_detector_is_an_error() {
    assert!(load_detector("detect.yolo", DetectConfig::default()).is_err());
}
