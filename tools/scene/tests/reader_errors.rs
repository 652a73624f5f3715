//! The scene reader accepts user-made directories and names the file and field it rejects.

use std::fs;

use image::RgbImage;
use sm_scene::{Camera, SceneDir, SceneWriter};

fn minimal(dir: &std::path::Path, frames: usize) {
    let w = SceneWriter::create(dir, Camera::default_for(8, 6)).unwrap();
    for i in 0..frames {
        w.write_frame(i, &RgbImage::from_pixel(8, 6, image::Rgb([i as u8, 2, 3])))
            .unwrap();
    }
}

fn err(dir: &std::path::Path) -> String {
    SceneDir::open(dir).unwrap_err().to_string()
}

#[test]
fn reads_a_minimal_user_scene_with_jpeg_frames() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    fs::create_dir_all(d.join("frames")).unwrap();
    fs::write(
        d.join("camera.json"),
        r#"{"fx": 500, "fy": 500, "cx": 3.5, "cy": 2.5, "width": 8, "height": 6}"#,
    )
    .unwrap();
    for i in 0..3 {
        RgbImage::from_pixel(8, 6, image::Rgb([200, 10 * i as u8, 3]))
            .save(d.join(format!("frames/{i:06}.jpg")))
            .unwrap();
    }
    let s = SceneDir::open(d).unwrap();
    assert_eq!(s.len(), 3);
    assert!(!s.has_depth());
    assert_eq!(s.frame(2).unwrap().dimensions(), (8, 6));
    assert!(s.depth(0).unwrap().is_none());
    assert!(s.poses().unwrap().is_none());
    assert!(s.questions().unwrap().is_empty());
    assert!(matches!(
        s.frame(3),
        Err(sm_scene::SceneError::FrameOutOfRange { index: 3, len: 3 })
    ));
}

#[test]
fn depth_round_trips_through_the_writer() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    minimal(d, 1);
    let w = SceneWriter::create(d, Camera::default_for(8, 6)).unwrap();
    let metres: Vec<f32> = (0..48)
        .map(|i| if i == 5 { 0.0 } else { 0.5 + i as f32 * 0.1 })
        .collect();
    w.write_depth(0, &metres).unwrap();
    w.write_gt_depth(0, &metres).unwrap();
    let s = SceneDir::open(d).unwrap();
    let sensor = s.depth(0).unwrap().unwrap();
    let gt = s.gt_depth(0).unwrap().unwrap();
    for i in 0..48 {
        assert!((sensor[i] - metres[i]).abs() <= 0.5 / 5000.0 + 1e-6);
        assert!((gt[i] - metres[i]).abs() <= 0.5 / 4000.0 + 1e-6);
    }
    assert_eq!(sensor[5], 0.0);
}

#[test]
fn missing_camera_names_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    minimal(tmp.path(), 2);
    fs::remove_file(tmp.path().join("camera.json")).unwrap();
    let e = err(tmp.path());
    assert!(e.contains("camera.json"), "{e}");
}

#[test]
fn malformed_camera_names_the_field() {
    let tmp = tempfile::tempdir().unwrap();
    minimal(tmp.path(), 2);
    let cam = tmp.path().join("camera.json");
    fs::write(
        &cam,
        r#"{"fx": 500, "fy": 500, "cx": 3.5, "width": 8, "height": 6}"#,
    )
    .unwrap();
    let e = err(tmp.path());
    assert!(e.contains("camera.json") && e.contains("cy"), "{e}");
    fs::write(
        &cam,
        r#"{"fx": -1, "fy": 500, "cx": 3.5, "cy": 2.5, "width": 8, "height": 6}"#,
    )
    .unwrap();
    let e = err(tmp.path());
    assert!(e.contains("camera.json") && e.contains("`fx`"), "{e}");
    // depth/ exists (the writer made it) but no depth_scale.
    fs::write(
        &cam,
        r#"{"fx": 5, "fy": 5, "cx": 3.5, "cy": 2.5, "width": 8, "height": 6}"#,
    )
    .unwrap();
    let e = err(tmp.path());
    assert!(e.contains("depth_scale"), "{e}");
}

#[test]
fn frame_gaps_and_wrong_sizes_are_reported() {
    let tmp = tempfile::tempdir().unwrap();
    minimal(tmp.path(), 3);
    fs::remove_file(tmp.path().join("frames/000001.png")).unwrap();
    let e = err(tmp.path());
    assert!(
        e.contains("000002.png") && e.contains("expected index 1"),
        "{e}"
    );

    let tmp = tempfile::tempdir().unwrap();
    minimal(tmp.path(), 1);
    RgbImage::new(9, 6)
        .save(tmp.path().join("frames/000000.png"))
        .unwrap();
    let s = SceneDir::open(tmp.path()).unwrap();
    let e = s.frame(0).unwrap_err().to_string();
    assert!(e.contains("000000.png") && e.contains("9x6"), "{e}");

    let tmp = tempfile::tempdir().unwrap();
    fs::create_dir_all(tmp.path().join("frames")).unwrap();
    fs::write(
        tmp.path().join("camera.json"),
        r#"{"fx": 5, "fy": 5, "cx": 3.5, "cy": 2.5, "width": 8, "height": 6}"#,
    )
    .unwrap();
    let e = err(tmp.path());
    assert!(e.contains("frames") && e.contains("no frames"), "{e}");
}

#[test]
fn malformed_gt_and_questions_name_file_and_field() {
    let tmp = tempfile::tempdir().unwrap();
    minimal(tmp.path(), 2);
    let s = SceneDir::open(tmp.path()).unwrap();
    fs::write(
        tmp.path().join("gt/poses.json"),
        r#"{"frames": [{"index": 0, "timestamp_s": 0}]}"#,
    )
    .unwrap();
    let e = s.poses().unwrap_err().to_string();
    assert!(
        e.contains("poses.json") && e.contains("world_from_camera"),
        "{e}"
    );
    fs::write(
        tmp.path().join("gt/objects.json"),
        r#"{"objects": [{"id": 0, "label": "x", "centre": [0,0,0], "size": [1,1,1], "yaw": 0}]}"#,
    )
    .unwrap();
    let e = s.objects().unwrap_err().to_string();
    assert!(
        e.contains("objects.json") && e.contains("objects[0].id"),
        "{e}"
    );
    fs::write(tmp.path().join("questions.jsonl"), "{\"id\": \"a\", \"question_type\": \"object_counting\", \"question\": \"q\", \"ground_truth\": \"2\"}\n\n{\"id\": \"b\"}\n").unwrap();
    let e = s.questions().unwrap_err().to_string();
    assert!(
        e.contains("questions.jsonl") && e.contains("line 3") && e.contains("question_type"),
        "{e}"
    );
}
