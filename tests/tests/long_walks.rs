//! A walk longer than the frame store's budget: `source.scene` publishes a bounded store,
//! every reader keeps a window of frames and fetches the others again by index, and the
//! graph builds the same room as with the whole walk held.

use crate::common;

use common::*;

fn demo_run(scene: &std::path::Path, out: &std::path::Path, store_mb: &str) -> serde_json::Value {
    let o = run(&[
        "graphs/demo.toml",
        "--input",
        scene.to_str().unwrap(),
        "--query",
        "How many chair(s) are in this room?",
        "--set",
        "sampler.budget=10",
        "--set",
        &format!("source.store_mb={store_mb}"),
        "--out",
        out.to_str().unwrap(),
        "--timeout",
        "400",
    ]);
    assert!(
        o.status.success(),
        "demo graph, store_mb {store_mb}: {}",
        text(&o)
    );
    read_json(&out.join("stats.json"))
}

#[test]
fn a_walk_over_the_store_budget_runs_in_a_window_of_frames() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("scene");
    render_demo_room(&scene, 120);
    // 120 frames of 640x480 pixels and depth: 258 MB held whole, against a 40 MiB budget.
    let whole = demo_run(&scene, &tmp.path().join("whole"), "0");
    let bounded = demo_run(&scene, &tmp.path().join("bounded"), "40");

    let peak = |s: &serde_json::Value| s["totals"]["shm_peak_bytes"].as_u64().unwrap();
    let walk = 120 * 640 * 480 * (3 + 4);
    assert!(peak(&whole) >= walk, "whole store: {} B", peak(&whole));
    assert!(
        peak(&bounded) < walk / 2,
        "bounded store: {} B of shared memory at peak, the walk is {walk} B",
        peak(&bounded)
    );
    // The readers asked for frames again, and the source answered each.
    let source = &bounded["nodes"]["source"];
    let fetched: u64 = source["counters"]["ports"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|p| p["direction"] == "server")
        .map(|p| p["messages"].as_u64().unwrap())
        .sum();
    assert!(fetched > 0, "no frame was fetched again: {source}");

    // The same key frames, the same answer and the same objects.
    let read = |run: &str, file: &str| read_json(&tmp.path().join(run).join(file));
    let keys = |run: &str| {
        read(run, "keyframes.json")["revisions"]
            .as_array()
            .unwrap()
            .last()
            .unwrap()["indices"]
            .clone()
    };
    assert_eq!(keys("whole"), keys("bounded"));
    assert_eq!(
        read("whole", "answer.json")["parsed"],
        read("bounded", "answer.json")["parsed"]
    );
    let labels = |run: &str| {
        let mut l: Vec<String> = read(run, "memory.json")["objects"]
            .as_array()
            .unwrap()
            .iter()
            .map(|o| o["label"].as_str().unwrap().to_string())
            .collect();
        l.sort();
        l
    };
    assert_eq!(labels("whole"), labels("bounded"));
}
