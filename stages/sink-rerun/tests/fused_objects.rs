//! The refinement's fused objects (`objects` input: root-frame points, one entry per memory
//! object) are logged per object in the memory colour, replaced by a newer message, and a
//! payload that does not match its header is counted as failed.

use crate::common;

use sm_messages::{ObjectPoints, ObjectPointsEntry};
use sm_sink_rerun::rrd::read_summary;
use sm_sink_rerun::{paths, LoggerOptions, SceneSink, SinkMode};

fn fused(ids: &[(u32, &str, u64)]) -> (ObjectPoints, Vec<u8>) {
    let mut offset = 0;
    let mut objects = Vec::new();
    let mut xyz = Vec::new();
    for (id, label, count) in ids {
        objects.push(ObjectPointsEntry {
            detection: *id,
            label: (*label).into(),
            score: 1.0,
            bbox: [0.0; 4],
            offset,
            count: *count,
        });
        for i in 0..*count {
            for v in [*id as f32, i as f32 * 0.01, 2.0] {
                xyz.extend(v.to_le_bytes());
            }
        }
        offset += count;
    }
    (
        ObjectPoints {
            source: String::new(),
            index: 0,
            objects,
        },
        xyz,
    )
}

#[test]
fn fused_points_are_logged_per_object_and_bad_ones_counted() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("fused.rrd");
    let mut sink = SceneSink::open(
        SinkMode::Save { path: path.clone() },
        LoggerOptions::default(),
    )
    .expect("open");
    // Points before the memory wait for its colours; a second message replaces the first.
    let (first, xyz) = fused(&[(1, "chair", 10), (2, "dining table", 20)]);
    sink.on_fused_objects(&first, &xyz).expect("first");
    sink.on_memory(&common::memory()).expect("memory");
    let (second, xyz) = fused(&[(1, "chair", 15), (2, "dining table", 25)]);
    sink.on_fused_objects(&second, &xyz).expect("second");
    // Odd byte count, then an entry past the end.
    assert!(sink.on_fused_objects(&second, &xyz[..7]).is_err());
    let (mut bad, xyz) = fused(&[(1, "chair", 3)]);
    bad.objects[0].count = 4;
    assert!(sink.on_fused_objects(&bad, &xyz).is_err());
    let stats = sink.finish().expect("finish");
    assert_eq!((stats.failed, stats.skipped), (2, 0), "{stats:?}");

    let summary = read_summary(&path).expect("read back");
    let chair = summary
        .entity(&paths::object_fused(1, "chair"))
        .expect("chair fused points");
    let table = summary
        .entity(&paths::object_fused(2, "dining table"))
        .expect("table fused points");
    // First logged when the memory arrived (10 points), then replaced (15). The undecodable
    // message changed nothing; the one with a bad entry held no valid object, so both
    // entities were cleared (a Clear row carries no positions).
    assert_eq!(chair.instances["Points3D:positions"], [10, 15]);
    assert_eq!(table.instances["Points3D:positions"], [20, 25]);
    assert_eq!(chair.rows, 3, "{chair:?}");
    assert_eq!(chair.instances["Clear:is_recursive"], [1], "{chair:?}");
    assert_eq!(chair.latest("Points3D:colors"), Some(1));
}
