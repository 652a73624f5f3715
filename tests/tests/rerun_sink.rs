//! The Rerun sink in a graph of real stages: a rendered scene (frames, sensor depth,
//! camera), its ground-truth memory rasterised to the BEV prompt, a question and the
//! geometric answer, all wired into `sink.rerun` in `save` mode (tests/graphs/rerun.toml).
//! The `.rrd` must pass `rerun rrd verify` (footer included) and hold every entity the
//! graph feeds, with exact row and instance counts.
//!
//! Needs `cargo build -p smrun -p sm-source -p sm-rasterise -p sm-answer -p sm-sink-rerun
//! --bins` and the Rerun CLI from `tools/fetch-rerun.sh` (`.cache/rerun/rerun`).

use crate::common;

use std::path::{Path, PathBuf};

use common::*;
use sm_sink_rerun::{paths, rrd};

const FRAMES: u64 = 12;
/// `every_nth_frame` of the graph: frames 0, 2, ..., 10 are logged.
const EVERY_NTH: u64 = 2;

fn rerun_cli() -> PathBuf {
    rrd::cached_cli(&repo_root()).unwrap_or_else(|| {
        panic!(
            "the Rerun CLI is missing at {}: run tools/fetch-rerun.sh first",
            repo_root().join(rrd::CACHED_CLI).display()
        )
    })
}

/// `tests/graphs/rerun.toml` on `scene` into `out`, with `--set` for each of `sets`.
fn run_rerun_graph(scene: &Path, out: &Path, sets: &[&str]) -> std::process::Output {
    let memory = format!("memory.path={:?}", scene.to_str().unwrap());
    let mut args = vec![
        "run",
        "tests/graphs/rerun.toml",
        "--input",
        scene.to_str().unwrap(),
        "--set",
        &memory,
        "--out",
        out.to_str().unwrap(),
        "--timeout",
        "120",
    ];
    for set in sets {
        args.extend(["--set", set]);
    }
    run(&args)
}

#[test]
fn a_graph_of_real_stages_saves_a_verified_recording_with_every_fed_entity() {
    let cli = rerun_cli();
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("scene");
    let out = tmp.path().join("out");
    let o = run(&[
        "scene",
        "render",
        "--random",
        "--seed",
        "5",
        "--frames",
        &FRAMES.to_string(),
        "--out",
        scene.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "scene render: {}", text(&o));

    let o = run_rerun_graph(&scene, &out, &[]);
    assert!(o.status.success(), "graph run: {}", text(&o));

    // The stage's own account: everything it received was logged, frames thinned exactly.
    let report = read_json(&out.join("sink.rerun.json"));
    let stats = &report["stats"];
    assert_eq!(stats["failed"], 0, "{report}");
    assert_eq!(stats["skipped"], 0, "{report}");
    assert_eq!(report["not_logged"], 0, "{report}");
    assert!(report["finish_error"].is_null(), "{report}");
    for store in ["frames", "depth"] {
        let c = &report["inputs"][store];
        assert_eq!(c["received"], FRAMES, "{store}: {report}");
        assert_eq!(
            c["thinned"],
            FRAMES - FRAMES / EVERY_NTH,
            "{store}: {report}"
        );
        assert_eq!(c["errors"], 0, "{store}: {report}");
    }
    for single in ["camera", "memory", "image", "query", "answer"] {
        assert_eq!(
            report["inputs"][single]["received"], 1,
            "{single}: {report}"
        );
    }

    let rrd_path = out.join("run.rrd");
    rrd::verify_with_cli(&cli, &rrd_path).unwrap();
    let summary = rrd::read_summary(&rrd_path).unwrap();
    let entity = |p: &str| {
        summary.entity(p).unwrap_or_else(|| {
            panic!(
                "no entity {p} in {}: {:?}",
                rrd_path.display(),
                summary.entities.keys().collect::<Vec<_>>()
            )
        })
    };
    assert!(summary.has_blueprint, "the default layout was not saved");

    let logged_frames = FRAMES / EVERY_NTH;
    let image = entity(paths::FRAME_IMAGE);
    assert_eq!(image.rows as u64, logged_frames, "{image:?}");
    assert!(image.has("Image:buffer") && image.has("Image:format"));
    assert!(
        image.timelines.iter().any(|t| t == "frame"),
        "{:?}",
        image.timelines
    );
    let depth = entity(paths::FRAME_DEPTH);
    assert_eq!(depth.rows as u64, logged_frames, "{depth:?}");
    assert!(depth.has("DepthImage:meter"), "{depth:?}");

    // The fused boxes are the ground-truth memory's objects, one box each.
    let memory = read_json(&scene.join("gt/memory.json"));
    let objects = memory["objects"].as_array().expect("memory objects").len();
    assert!(objects > 0, "the rendered scene has no objects");
    let boxes = entity(paths::BOXES);
    assert_eq!(
        boxes.latest("Boxes3D:half_sizes"),
        Some(objects),
        "{boxes:?}"
    );
    assert_eq!(boxes.latest("Boxes3D:centers"), Some(objects), "{boxes:?}");
    assert_eq!(boxes.latest("Boxes3D:labels"), Some(objects), "{boxes:?}");
    assert!(entity(paths::ROOT).has("Transform3D:mat3x3"));

    let bev = entity(paths::MEMORY_BEV);
    assert_eq!(bev.latest("Image:buffer"), Some(1), "{bev:?}");
    assert!(entity(paths::MEMORY_TEXT).has("TextDocument:text"));
    assert_eq!(entity(paths::QUESTION).latest("TextDocument:text"), Some(1));
    assert_eq!(entity(paths::ANSWER).latest("TextDocument:text"), Some(1));

    // Nothing the graph does not produce (no poses, no detections) appears.
    assert!(summary.entity(paths::DETECTIONS).is_none());
    assert_eq!(summary.children(paths::CAMERAS).count(), 0);
}

/// `connect` with no viewer at the address: one warning, the graph finishes (exit 0), and
/// the recording is kept in OUT/run.rrd, verified and holding the frames.
#[test]
fn connect_without_a_viewer_warns_once_and_keeps_the_recording() {
    let cli = rerun_cli();
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("scene");
    let out = tmp.path().join("out");
    render_random_scene(&scene, FRAMES);
    // A port nothing listens on: bound, then closed.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .unwrap()
        .port();
    let started = std::time::Instant::now();
    let url = format!("rerun.url=\"rerun+http://127.0.0.1:{port}/proxy\"");
    let o = run_rerun_graph(
        &scene,
        &out,
        &["rerun.mode=\"connect\"", &url, "rerun.flush_timeout_s=2.0"],
    );
    let took = started.elapsed();
    assert!(o.status.success(), "graph run: {}", text(&o));
    assert!(took.as_secs() < 60, "took {took:?}");
    let stderr = String::from_utf8_lossy(&o.stderr);
    let warnings: Vec<&str> = stderr
        .lines()
        .filter(|l| l.contains("no Rerun viewer took the recording"))
        .collect();
    assert_eq!(warnings.len(), 1, "{stderr}");
    assert!(
        warnings[0].ends_with(&format!("it is saved in {}", out.join("run.rrd").display())),
        "{}",
        warnings[0]
    );
    let rrd_path = out.join("run.rrd");
    rrd::verify_with_cli(&cli, &rrd_path).unwrap();
    let summary = rrd::read_summary(&rrd_path).unwrap();
    let image = summary
        .entity(paths::FRAME_IMAGE)
        .expect("frames in the copy");
    assert_eq!(image.rows as u64, FRAMES / EVERY_NTH, "{image:?}");
}
