//! A synthetic run logged in `save` mode must give an `.rrd` that the matching CLI verifies
//! (footer included) and that holds every expected entity with the right counts.

use crate::common;

use sm_sink_rerun::rrd::{read_summary, verify_with_cli};
use sm_sink_rerun::{paths, LoggerOptions, SceneSink, SinkMode};

#[test]
fn saved_recording_verifies_and_contains_the_run() {
    let cli = common::rerun_bin();
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("out/run.rrd");
    let mut sink = SceneSink::open(
        SinkMode::Save { path: path.clone() },
        LoggerOptions::default(),
    )
    .expect("open");
    common::feed(&mut sink);
    let stats = sink.finish().expect("finish");
    assert_eq!(
        (stats.failed, stats.skipped, stats.unassigned_clouds),
        (0, 0, 0),
        "{stats:?}"
    );

    verify_with_cli(&cli, &path).expect("rerun rrd verify");
    // The check is real: the same file cut before its footer is rejected.
    let bytes = std::fs::read(&path).expect("read rrd");
    let cut = dir.path().join("cut.rrd");
    std::fs::write(&cut, &bytes[..bytes.len() - 64]).expect("write cut");
    assert!(
        verify_with_cli(&cli, &cut).is_err(),
        "a recording without footer must fail verify"
    );
    let summary = read_summary(&path).expect("read back");
    assert!(
        summary.has_blueprint,
        "the default layout is saved with the recording"
    );

    let entity = |p: &str| {
        summary
            .entity(p)
            .unwrap_or_else(|| panic!("missing {p}: {:?}", summary.entities.keys()))
    };

    // Frames and depth: one row per frame, on the frame timeline and wall time.
    let image = entity(paths::FRAME_IMAGE);
    assert_eq!(image.rows, 2);
    for t in ["frame", "wall_time", "video_time"] {
        assert!(
            image.timelines.iter().any(|x| x == t),
            "{t} in {:?}",
            image.timelines
        );
    }
    let depth = entity(paths::FRAME_DEPTH);
    assert_eq!(depth.rows, 2);
    assert!(depth.has("DepthImage:meter"));
    assert_eq!(
        entity(paths::DETECTIONS).instances["Boxes2D:half_sizes"],
        vec![2, 2]
    );
    assert_eq!(entity(paths::DETECTIONS).latest("Boxes2D:labels"), Some(2));

    // One camera entity with a pose and a pinhole per key frame, nothing else below.
    let cameras: Vec<_> = summary.children(paths::CAMERAS).collect();
    assert_eq!(
        cameras.len(),
        common::KEY_FRAMES.len(),
        "{:?}",
        cameras.iter().map(|c| c.0).collect::<Vec<_>>()
    );
    for frame in common::KEY_FRAMES {
        let cam = entity(&paths::camera(frame));
        assert!(cam.has("Transform3D:translation") && cam.has("Transform3D:mat3x3"));
        assert!(cam.has("Pinhole:image_from_camera") && cam.has("Pinhole:resolution"));
    }

    // Tree: two edges with their weights as labels; the chain is one strip.
    let tree = entity(paths::TREE);
    assert_eq!(tree.latest("LineStrips3D:strips"), Some(2));
    assert_eq!(tree.latest("LineStrips3D:labels"), Some(2));
    assert_eq!(entity(paths::CHAIN).latest("LineStrips3D:strips"), Some(1));

    // Every memory object has its points (both frames' clouds), and a box with a rotation.
    for object in common::memory().objects {
        let prefix = paths::object(object.id, &object.label);
        let points: usize = summary
            .children(&prefix)
            .filter_map(|(_, e)| e.latest("Points3D:positions"))
            .sum();
        assert_eq!(points, 2 * common::POINTS_PER_CLOUD, "points of {prefix}");
    }
    assert_eq!(summary.children(paths::UNASSIGNED).count(), 0);
    let boxes = entity(paths::BOXES);
    assert_eq!(boxes.latest("Boxes3D:half_sizes"), Some(2));
    assert_eq!(boxes.latest("Boxes3D:rotation_axis_angles"), Some(2));
    assert_eq!(boxes.latest("Boxes3D:colors"), Some(2));

    // Memory image, question, answer.
    assert!(entity(paths::MEMORY_BEV).has("Image:buffer"));
    assert!(entity(paths::MEMORY_TEXT).has("TextDocument:text"));
    assert!(entity(paths::QUESTION).has("TextDocument:text"));
    assert!(entity(paths::ANSWER).has("TextDocument:text"));
    // The levelling from the memory is static on world/root.
    assert!(entity(paths::ROOT).has("Transform3D:mat3x3"));
}
