//! Nothing is dropped silently: invalid payloads fail and are counted, items that cannot be
//! placed are counted as skipped, clouds without an object are counted as unassigned.

use crate::common;

use sm_messages::{
    Depth, Frame, ObjectPoints, ObjectPointsEntry, PixelFormat, Poses, Tree, TreeEdge,
};
use sm_sink_rerun::rrd::{read_summary, verify_with_cli};
use sm_sink_rerun::{paths, LoggerOptions, SceneSink, SinkError, SinkMode};

fn open(dir: &tempfile::TempDir) -> (SceneSink, std::path::PathBuf) {
    let path = dir.path().join("run.rrd");
    let options = LoggerOptions {
        blueprint: false,
        ..LoggerOptions::default()
    };
    (
        SceneSink::open(SinkMode::Save { path: path.clone() }, options).expect("open"),
        path,
    )
}

fn xyz(points: &[[f32; 3]]) -> Vec<u8> {
    points
        .iter()
        .flatten()
        .flat_map(|v| v.to_le_bytes())
        .collect()
}

fn entry(detection: u32, label: &str, offset: u64, count: u64) -> ObjectPointsEntry {
    ObjectPointsEntry {
        detection,
        label: label.into(),
        score: 0.5,
        bbox: [0.0; 4],
        offset,
        count,
    }
}

#[test]
fn bad_payloads_fail_and_are_counted() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (mut sink, path) = open(&dir);
    let frame = Frame {
        index: 0,
        timestamp_ns: 0,
        width: 4,
        height: 2,
        format: PixelFormat::Rgb8,
        total: None,
    };
    assert!(matches!(
        sink.on_frame(&frame, &[0; 23]),
        Err(SinkError::BadPayload { .. })
    ));
    let depth = Depth {
        index: 0,
        width: 4,
        height: 2,
        source: "sensor".into(),
        metric: true,
    };
    assert!(matches!(
        sink.on_depth(&depth, &[0; 31]),
        Err(SinkError::BadPayload { .. })
    ));
    let points = ObjectPoints {
        source: String::new(),
        index: 0,
        objects: vec![entry(0, "chair", 0, 1)],
    };
    assert!(matches!(
        sink.on_object_points(&points, &[0; 13]),
        Err(SinkError::BadPayload { .. })
    ));
    // Entry pointing past the sent points: counted, the valid entry is kept.
    let points = ObjectPoints {
        source: String::new(),
        index: 0,
        objects: vec![entry(0, "chair", 0, 1), entry(1, "bed", 1, 5)],
    };
    sink.on_object_points(&points, &xyz(&[[0.0, 0.0, 1.0]]))
        .expect("valid part accepted");
    assert_eq!(sink.stats().failed, 4, "{:?}", sink.stats());
    // A valid frame still goes through.
    sink.on_frame(&frame, &[7; 24]).expect("valid frame");
    let stats = sink.finish().expect("finish");
    assert_eq!(stats.failed, 4);
    // The accepted chair cloud of frame 0 never got a pose.
    assert_eq!(stats.skipped, 1);
    assert_eq!(stats.messages.len(), 5);
    let summary = read_summary(&path).expect("read");
    assert_eq!(summary.entity(paths::FRAME_IMAGE).map(|e| e.rows), Some(1));
    assert!(summary.entity(paths::FRAME_DEPTH).is_none());
}

#[test]
fn unplaceable_items_are_skipped_and_counted() {
    let cli = common::rerun_bin();
    let dir = tempfile::tempdir().expect("tempdir");
    let (mut sink, path) = open(&dir);
    // No intrinsics: cameras get axes only (1 skip each); frame 5 has points but no pose.
    let cloud = xyz(&[[0.0, 0.0, 1.0], [0.1, 0.0, 1.0]]);
    sink.on_object_points(
        &ObjectPoints {
            source: String::new(),
            index: 0,
            objects: vec![entry(0, "chair", 0, 2)],
        },
        &cloud,
    )
    .expect("points 0");
    sink.on_object_points(
        &ObjectPoints {
            source: String::new(),
            index: 5,
            objects: vec![entry(0, "chair", 0, 2)],
        },
        &cloud,
    )
    .expect("points 5");
    sink.on_tree(&Tree {
        root: 0,
        edges: vec![
            TreeEdge {
                a: 0,
                b: 1,
                weight: 0.9,
                inliers: 10,
                rmse_m: 0.01,
            },
            TreeEdge {
                a: 1,
                b: 9,
                weight: 0.5,
                inliers: 10,
                rmse_m: 0.01,
            },
        ],
    })
    .expect("tree");
    let identity = sm_sink_rerun::geometry::IDENTITY;
    let mut moved = identity;
    moved[0][3] = 1.0;
    sink.on_poses(&Poses {
        root: 0,
        poses: vec![(0, identity), (1, moved)],
        unaligned: vec![9],
    })
    .expect("poses");
    // No memory ever arrives: the posed cloud is logged grey and counted as unassigned.
    let stats = sink.finish().expect("finish");
    // 2 cameras without intrinsics + 1 tree edge to an unposed frame + frame 5's clouds.
    assert_eq!(stats.skipped, 4, "{stats:?}");
    assert_eq!(stats.failed, 0);
    assert_eq!(stats.unassigned_clouds, 1);
    verify_with_cli(&cli, &path).expect("verify");
    let summary = read_summary(&path).expect("read");
    assert_eq!(
        summary
            .entity(paths::TREE)
            .and_then(|e| e.latest("LineStrips3D:strips")),
        Some(1)
    );
    assert_eq!(summary.children(paths::CAMERAS).count(), 2);
    let unassigned: Vec<_> = summary
        .children(paths::UNASSIGNED)
        .map(|(k, _)| k.clone())
        .collect();
    assert_eq!(unassigned, vec![format!("/{}", paths::unassigned(0, 0))]);
}

#[test]
fn spawn_without_viewer_says_how_to_install_it() {
    let mode = SinkMode::Spawn {
        executable: Some("/nonexistent/rerun".into()),
        port: 9,
    };
    match SceneSink::open(mode, LoggerOptions::default()) {
        Err(e @ SinkError::ViewerNotInstalled { .. }) => {
            assert!(e.to_string().contains("tools/fetch-rerun.sh"), "{e}");
        }
        Err(e) => panic!("wrong error: {e}"),
        Ok(_) => panic!("opened a spawn sink without a viewer"),
    }
}

#[test]
fn connect_to_nothing_reports_the_loss() {
    // A port nobody listens on: the data cannot be delivered, and finish says so.
    let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    let port = listener.local_addr().expect("addr").port();
    drop(listener);
    let mode = SinkMode::Connect {
        url: format!("rerun+http://127.0.0.1:{port}/proxy"),
    };
    let options = LoggerOptions {
        flush_timeout: std::time::Duration::from_secs(1),
        ..LoggerOptions::default()
    };
    let mut sink = SceneSink::open(mode, options).expect("open connect");
    common::feed(&mut sink);
    match sink.finish() {
        Err(SinkError::Flush(_)) => {}
        other => panic!("expected a flush error, got {other:?}"),
    }
}
