//! TUM RGB-D frame: sensor depth, detections, depth-cluster masks, back-projection.

use crate::common;

use sm_messages::CameraIntrinsics;
use sm_perceive::depth::depth_from_u16;
use sm_perceive::detect::{load_detector, DetectConfig};
use sm_perceive::load_depth_u16;
use sm_perceive::objects::{backproject, points_in_camera_for_frame, BoxMask, ObjectParams};

const TUM: CameraIntrinsics = CameraIntrinsics {
    fx: 525.0,
    fy: 525.0,
    cx: 319.5,
    cy: 239.5,
    width: 640,
    height: 480,
};

fn median(mut v: Vec<f32>) -> f32 {
    v.sort_by(f32::total_cmp);
    v[v.len() / 2]
}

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
    // The frame as a whole back-projects to the depth the sensor measured.
    let whole = BoxMask {
        x0: 0,
        y0: 0,
        width: w,
        height: h,
        bits: vec![true; (w * h) as usize],
    };
    let frame_points = backproject(&depth, &whole, &TUM, 1, 0);
    let frame_median = median(frame_points.iter().map(|p| p[2]).collect());
    eprintln!(
        "median frame depth {frame_median} m over {} points",
        frame_points.len()
    );
    assert!(
        (2.2..=2.6).contains(&frame_median),
        "median frame depth {frame_median}"
    );
    let object_median = median(points.iter().map(|p| p[2]).collect());
    eprintln!(
        "median object depth {object_median} m over {} points",
        points.len()
    );
    assert!(
        (1.8..=2.8).contains(&object_median),
        "median object depth {object_median}"
    );
    // Background rejection: no object spreads deeper than its whole box, and the large ones
    // (the chairs, with floor and desk behind them) are clearly tighter.
    let spread = |mut z: Vec<f32>| {
        z.sort_by(f32::total_cmp);
        z[z.len() * 9 / 10] - z[z.len() / 10]
    };
    let mut tighter = 0;
    for o in &message.objects {
        let kept: Vec<f32> = points[o.offset as usize..(o.offset + o.count) as usize]
            .iter()
            .map(|p| p[2])
            .collect();
        let b = o.bbox;
        let boxed = BoxMask {
            x0: b[0] as u32,
            y0: b[1] as u32,
            width: (b[2] - b[0]) as u32,
            height: (b[3] - b[1]) as u32,
            bits: vec![true; ((b[2] - b[0]) as u32 * (b[3] - b[1]) as u32) as usize],
        };
        let raw: Vec<f32> = backproject(&depth, &boxed, &TUM, 1, 0)
            .iter()
            .map(|p| p[2])
            .collect();
        let (s_kept, s_raw) = (spread(kept), spread(raw));
        eprintln!("{}: spread {s_kept:.3} m of box {s_raw:.3} m", o.label);
        // (Small objects: kept points are every 2nd pixel, so percentiles jitter a little.)
        assert!(s_kept <= s_raw + 0.05, "{}: {s_kept} vs {s_raw}", o.label);
        if s_kept < 0.7 * s_raw {
            tighter += 1;
        }
    }
    assert!(tighter >= 1, "background rejected in no box");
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
