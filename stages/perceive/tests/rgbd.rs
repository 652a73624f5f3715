//! TUM RGB-D frame: sensor depth, detections, depth-cluster masks, back-projection.

mod common;

use sm_messages::CameraIntrinsics;
use sm_perceive::depth::depth_from_u16;
use sm_perceive::detect::{load_detector, DetectConfig};
use sm_perceive::load_depth_u16;
use sm_perceive::objects::{points_in_camera_for_frame, ObjectParams};

const TUM: CameraIntrinsics = CameraIntrinsics {
    fx: 525.0,
    fy: 525.0,
    cx: 319.5,
    cy: 239.5,
    width: 640,
    height: 480,
};

#[test]
fn tum_objects_back_project_to_the_measured_depth() {
    let color = common::image("rgbd/TUM_color.png");
    let (w, h, raw) = load_depth_u16(&common::data("rgbd/TUM_depth.png")).expect("depth png");
    let depth = depth_from_u16(&raw, w, h, 5000.0).expect("depth");
    let mut detector =
        load_detector("detect.centernet", DetectConfig::default()).expect("detector");
    let detections = detector.detect(&[color.view()]).expect("detect").remove(0);
    assert!(!detections.is_empty());
    let (message, points) =
        points_in_camera_for_frame(7, &detections, None, &depth, &TUM, &ObjectParams::default())
            .expect("points");
    eprintln!(
        "{:?}",
        message
            .objects
            .iter()
            .map(|o| (&o.label, o.count))
            .collect::<Vec<_>>()
    );
    assert_eq!(message.index, 7);
    assert!(!message.objects.is_empty());
    let total: u64 = message.objects.iter().map(|o| o.count).sum();
    assert_eq!(total as usize, points.len());
    let mut z: Vec<f32> = points.iter().map(|p| p[2]).collect();
    z.sort_by(f32::total_cmp);
    let median = z[z.len() / 2];
    assert!(
        (2.2..=2.6).contains(&median),
        "median object depth {median}"
    );
    // Each object's points lie in front of the camera, inside its box's viewing frustum.
    for o in &message.objects {
        for p in &points[o.offset as usize..(o.offset + o.count) as usize] {
            let u = p[0] / p[2] * 525.0 + 319.5;
            let v = p[1] / p[2] * 525.0 + 239.5;
            assert!(
                u >= o.bbox[0] - 1.0
                    && u <= o.bbox[2] + 1.0
                    && v >= o.bbox[1] - 1.0
                    && v <= o.bbox[3] + 1.0
            );
        }
    }
}
