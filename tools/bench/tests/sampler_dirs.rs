//! `bench_scene_dirs` (what `smrun bench sampler --scenes` runs) on a small rendered scene.

use std::path::PathBuf;

use sm_bench::sampler_dirs::{bench_scene_dirs, SceneBenchOptions};
use sm_sampler::BenchConfig;
use sm_scene::{random_layout, render_scene, RenderOptions};

#[test]
fn scene_folders_are_grounded_and_benchmarked() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("scene");
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let opts = RenderOptions {
        frames: 30,
        width: 160,
        height: 120,
        texture_detail: 0.25,
        images_dir: root.join("data/images"),
        name: "bench-test".into(),
        ..RenderOptions::default()
    };
    render_scene(&random_layout(3), &opts, &scene).unwrap();
    let not_a_scene = tmp.path().join("empty");
    std::fs::create_dir_all(&not_a_scene).unwrap();

    let cfg = BenchConfig {
        seeds: vec![0, 1],
        ..BenchConfig::default()
    };
    let r = bench_scene_dirs(
        &[scene, not_a_scene.clone()],
        &cfg,
        &SceneBenchOptions::default(),
    )
    .unwrap();
    assert_eq!(r.scene_dirs, 1);
    assert_eq!(r.skipped, vec![not_a_scene.display().to_string()]);
    assert!(r.questions > 0, "{r:?}");
    assert_eq!(r.report.detector, "detect.oracle");
    for name in ["iterative", "uniform", "all", "exhaustive"] {
        let f = &r.report.samplers[name];
        for v in [f.precision, f.recall, f.f1, f.scored_fraction] {
            assert!((0.0..=1.0).contains(&v), "{name}: {f:?}");
        }
    }
    // The retrieval baseline scores every frame; the detector-free baselines none.
    assert_eq!(r.report.samplers["exhaustive"].scored_fraction, 1.0);
    assert_eq!(r.report.samplers["uniform"].scored_fraction, 0.0);
    assert_eq!(r.report.samplers["all"].scored_fraction, 0.0);
    // With an oracle detector the exhaustive search finds the relevant frames.
    assert!(r.report.samplers["exhaustive"].f1 >= 0.7, "{r:?}");
    let w = r.report.warm_transitions;
    assert_eq!(w.kept_min_minus_one, w.transitions, "{w:?}");
    let json = serde_json::to_value(&r).unwrap();
    assert!(json["samplers"]["iterative"]["f1"].is_number(), "{json}");
}
