//! Key frame selection as real processes: a rendered scene through grounding.lexical,
//! filter.redundant and sampler.iterative, with DETECT served by detect.oracle over
//! request/response, checked against the scene's ground-truth visibility.
//!
//! Needs `cargo build -p smrun -p sm-source -p sm-sampler -p sm-filter -p sm-grounding
//! -p sm-perceive --bins` first.

use crate::common;

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use common::*;

fn indices(v: &serde_json::Value) -> Vec<u64> {
    v.as_array()
        .unwrap_or_else(|| panic!("not a list: {v}"))
        .iter()
        .map(|i| i.as_u64().expect("frame index"))
        .collect()
}

/// Per frame index: the labels visible with at least `min_pixels` pixels.
fn visible_labels(scene: &Path, min_pixels: u64) -> BTreeMap<u64, BTreeSet<String>> {
    let objects = read_json(&scene.join("gt/objects.json"));
    let label_of: BTreeMap<u64, String> = objects["objects"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| {
            (
                o["id"].as_u64().unwrap(),
                o["label"].as_str().unwrap().to_string(),
            )
        })
        .collect();
    let vis = read_json(&scene.join("gt/visibility.json"));
    vis["frames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| {
            let labels = f["visible"]
                .as_array()
                .unwrap()
                .iter()
                .filter(|v| v["pixels"].as_u64().unwrap() >= min_pixels)
                .map(|v| label_of[&v["id"].as_u64().unwrap()].clone())
                .collect();
            (f["index"].as_u64().unwrap(), labels)
        })
        .collect()
}

#[test]
fn iterative_sampler_selects_frames_that_show_the_target() {
    const FRAMES: u64 = 40;
    const BUDGET: usize = 8;
    let scene = tempfile::tempdir().unwrap();
    let scene_dir = scene.path().join("scene");
    render_random_scene(&scene_dir, FRAMES);

    let out = tempfile::tempdir().unwrap();
    let o = run(&[
        "tests/graphs/sampler.toml",
        "--input",
        scene_dir.to_str().unwrap(),
        "--set",
        &format!("detect.scene=\"{}\"", scene_dir.display()),
        "--out",
        out.path().to_str().unwrap(),
        "--timeout",
        "120",
    ]);
    assert!(o.status.success(), "{}", text(&o));

    // Grounding: the question's object in the oracle's vocabulary (the scene's labels).
    let grounding = read_json(&out.path().join("grounding.json"));
    assert_eq!(grounding["targets"][0]["label"], "chair", "{grounding}");
    assert_eq!(grounding["vocabulary"]["source"], "detector", "{grounding}");
    assert_eq!(grounding["detector"], "detect.oracle", "{grounding}");
    let targets: BTreeSet<String> = grounding["targets"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["label"].as_str().unwrap().to_string())
        .collect();
    let relevant_labels: BTreeSet<String> = grounding["cues"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["label"].as_str().unwrap().to_string())
        .chain(targets.iter().cloned())
        .collect();

    // Filter: a subset of the frames, with its SSIM bookkeeping.
    let filter = read_json(&out.path().join("filter.json"));
    assert_eq!(filter["frames"], FRAMES, "{filter}");
    let kept = indices(&filter["kept_indices"]);
    assert!(!kept.is_empty() && kept.len() as u64 <= FRAMES, "{filter}");
    assert!(filter["ssim_calls"].as_u64().unwrap() < FRAMES, "{filter}");

    // Key frames: non-empty, within budget, ascending, kept frames only.
    let kf = read_json(&out.path().join("keyframes.json"));
    assert_eq!(kf["detector"], "detect.oracle", "{kf}");
    let revisions = kf["revisions"].as_array().unwrap();
    assert_eq!(revisions.len(), 1, "{kf}");
    let last = &revisions[0];
    assert_eq!(last["budget"], BUDGET as u64, "{kf}");
    let selected = indices(&last["indices"]);
    assert!(!selected.is_empty() && selected.len() <= BUDGET, "{kf}");
    assert!(selected.windows(2).all(|w| w[0] < w[1]), "{selected:?}");
    assert!(
        selected.iter().all(|i| *i < FRAMES && kept.contains(i)),
        "{selected:?} vs {kept:?}"
    );
    let scored = indices(&kf["scored"]);
    assert!(
        !scored.is_empty() && scored.len() <= 12,
        "6 iterations x 2 frames: {scored:?}"
    );
    assert!(kf["detector_ms"].as_f64().unwrap() > 0.0, "{kf}");

    // Against ground truth: the selection shows the target more often than the video does,
    // and nearly every selected frame shows a target or a cue.
    let visible = visible_labels(&scene_dir, 100);
    let shows = |i: &u64, labels: &BTreeSet<String>| {
        visible
            .get(i)
            .is_some_and(|v| v.iter().any(|l| labels.contains(l)))
    };
    let target_rate_video =
        (0..FRAMES).filter(|i| shows(i, &targets)).count() as f64 / FRAMES as f64;
    let target_rate_selected =
        selected.iter().filter(|i| shows(i, &targets)).count() as f64 / selected.len() as f64;
    let relevant_selected = selected
        .iter()
        .filter(|i| shows(i, &relevant_labels))
        .count() as f64
        / selected.len() as f64;
    assert!(
        target_rate_selected >= 0.5 && target_rate_selected > target_rate_video,
        "selected {selected:?}: {target_rate_selected:.2} show a target, the video {target_rate_video:.2}"
    );
    assert!(
        relevant_selected >= 0.75,
        "only {relevant_selected:.2} of {selected:?} show a target or cue"
    );
}
