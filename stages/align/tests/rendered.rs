//! The benchmark on a scene rendered by `sm-scene` (random room, a walk with a revisit),
//! with sensor depth, oracle detections (instance masks), oracle matches and the
//! co-visibility similarity oracle.

use std::path::PathBuf;

use sm_bench::align::{run_align_bench, BenchParams, OracleMatcher};
use sm_bench::align_input::{load_bench_scene, SceneInputOptions};
use sm_scene::render::{render_scene, RenderOptions};
use sm_scene::{random_layout, SceneDir};

#[test]
fn bench_on_rendered_room() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let opts = RenderOptions {
        frames: 48,
        seed: 3,
        width: 160,
        height: 120,
        images_dir: PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/images"),
        texture_detail: 0.05,
        name: "align-test".into(),
        questions: false,
        ..RenderOptions::default()
    };
    let layout = random_layout(3);
    render_scene(&layout, &opts, tmp.path()).expect("render");
    let dir = SceneDir::open(tmp.path()).expect("open");
    // Every third frame: 16 key frames of the 48-frame walk.
    let key: Vec<usize> = (0..dir.len()).step_by(3).collect();
    let scene = load_bench_scene(&dir, &key, None, &SceneInputOptions::default()).expect("load");
    let mut matcher = OracleMatcher {
        stride_px: 4,
        noise_px: 0.5,
        seed: 1,
    };
    let params = BenchParams {
        oracle: [
            "depth:sensor",
            "detect.oracle",
            "matches.oracle",
            "similarity.oracle",
        ]
        .map(String::from)
        .to_vec(),
        ..BenchParams::default()
    };
    let report =
        run_align_bench(std::slice::from_ref(&scene), &mut matcher, &params).expect("bench");
    eprintln!("{}", report.to_json());
    let s = &report.scenes[0];
    assert_eq!(s.up_source, "floor_plane");
    let mst = report.mst_ate_m.expect("mst ate");
    assert!(mst <= 0.05, "mst ATE {mst:.4} m");
    let obj = report.object_centre_error_m.expect("object error");
    assert!(obj <= 0.15, "object centre error {obj:.3} m");
    assert!(
        s.mst_unaligned.len() <= key.len() / 4,
        "unaligned {:?}",
        s.mst_unaligned
    );
    // The chain loses every frame after a failed pair; the tree routes around it.
    assert!(s.mst_unaligned.len() <= s.sequential_unaligned.len());
    let counts = report.count_accuracy.expect("counts");
    assert!(counts >= 0.8, "count accuracy {counts:.2}");
    // The room's floor area from the walls the depth saw (the room-size answer).
    let (area, gt) = (
        s.floor_area_m2.expect("area"),
        s.gt_floor_area_m2.expect("gt area"),
    );
    assert!(
        (area - gt).abs() <= 0.15 * gt,
        "floor area {area:.1} m2, truth {gt:.1}"
    );
}
