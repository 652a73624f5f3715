//! The demo graph end to end on a rendered scene: thirteen real stage processes from frames
//! to an answer, checked against the scene's ground truth, plus the Rerun recording it
//! writes (verified by the real `rerun rrd verify`, read back entity by entity).

use crate::common;

use common::*;
use nalgebra::{Isometry3, Matrix3, Matrix4, Rotation3, Translation3, UnitQuaternion};
use sm_sink_rerun::{paths, rrd};

fn iso(m: &serde_json::Value) -> Isometry3<f64> {
    let v: Vec<f64> = m
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|r| r.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()))
        .collect();
    let m = Matrix4::from_row_slice(&v);
    let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into();
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    Isometry3::from_parts(Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]), rot)
}

#[test]
fn the_demo_graph_answers_and_records_a_consistent_room() {
    let cli =
        rrd::cached_cli(&repo_root()).expect("the Rerun CLI is missing: run tools/fetch-rerun.sh");
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("scene");
    let out = tmp.path().join("out");
    render_demo_room(&scene, 48);
    let o = run(&[
        "graphs/demo.toml",
        "--input",
        scene.to_str().unwrap(),
        "--query",
        "How many chair(s) are in this room?",
        "--set",
        "sampler.budget=10",
        "--set",
        "rerun.every_nth_frame=4",
        "--out",
        out.to_str().unwrap(),
        "--timeout",
        "400",
    ]);
    assert!(o.status.success(), "demo graph: {}", text(&o));

    // Every node ran as its own process and exited 0.
    let stats = read_json(&out.join("stats.json"));
    let nodes = stats["nodes"].as_object().unwrap();
    assert_eq!(nodes.len(), 14);
    for (id, n) in nodes {
        assert_eq!(n["exit"]["code"], 0, "{id}: {n}");
        assert!(n["busy_s"].is_number(), "{id}: {n}");
    }
    // The video buffer lives in shared memory once, counted at its owner: 48 RGB frames
    // and 48 depth maps of 640x480.
    let shm = nodes["source"]["shm_bytes"].as_u64().unwrap_or(0);
    assert!(shm >= 48 * 640 * 480 * (3 + 4), "source shm_bytes {shm}");

    // An answer, parsed, from a memory that says it used the oracle detector.
    let answer = read_json(&out.join("answer.json"));
    assert!(answer["parsed"].is_number(), "{answer}");
    let memory = read_json(&out.join("memory.json"));
    assert!(
        memory["provenance"]
            .as_str()
            .unwrap()
            .contains("detect.oracle"),
        "{memory}"
    );
    let objects = memory["objects"].as_array().unwrap();
    assert!(!objects.is_empty());

    // Camera poses: every key frame aligned, camera centres within 10 cm RMSE of ground
    // truth after the best rigid alignment.
    let keyframes = read_json(&out.join("keyframes.json"));
    let poses = read_json(&out.join("poses.json"));
    let est: Vec<(u64, Isometry3<f64>)> = poses["poses"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| (p["frame"].as_u64().unwrap(), iso(&p["root_from_camera"])))
        .collect();
    assert!(est.len() >= 5, "{poses}");
    let gt_file = read_json(&scene.join("gt/poses.json"));
    let gt: Vec<(u64, Isometry3<f64>)> = gt_file["frames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| (p["index"].as_u64().unwrap(), iso(&p["world_from_camera"])))
        .collect();
    let ate = sm_align::metrics::camera_centre_ate(&est, &gt).unwrap();
    assert!(
        ate.rmse_m < 0.10,
        "ATE {} m over {} frames",
        ate.rmse_m,
        ate.matched
    );
    let tree = read_json(&out.join("tree.json"));
    assert_eq!(
        tree["edges"].as_array().unwrap().len(),
        est.len() - 1,
        "{tree}"
    );
    assert!(keyframes.to_string().contains("indices"), "{keyframes}");
    // The matcher computed key frames' features before alignment asked for them (all of
    // them, unless a request came first: it is served before the next frame's features).
    let chosen = keyframes["revisions"][0]["indices"]
        .as_array()
        .map_or(0, Vec::len);
    assert!(chosen > 0, "{keyframes}");
    let log = String::from_utf8_lossy(&o.stderr);
    let served = log
        .lines()
        .find(|l| l.starts_with("[match]") && l.contains(" requests matched ("))
        .unwrap_or_else(|| panic!("no matcher summary:\n{log}"));
    let ahead: usize = served
        .split(" ahead of a request")
        .next()
        .and_then(|head| head.rsplit(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{served}"));
    assert!(
        (1..=chosen).contains(&ahead),
        "{chosen} key frames: {served}"
    );

    // The recording: verified, with cameras for every pose, the tree, points per object.
    let rrd_path = out.join("run.rrd");
    rrd::verify_with_cli(&cli, &rrd_path).unwrap();
    let summary = rrd::read_summary(&rrd_path).unwrap();
    for p in [
        paths::FRAME_IMAGE,
        paths::FRAME_DEPTH,
        paths::DETECTIONS,
        paths::TREE,
        paths::BOXES,
        paths::MEMORY_BEV,
        paths::QUESTION,
        paths::ANSWER,
    ] {
        assert!(
            summary.entity(p).is_some(),
            "no {p}: {:?}",
            summary.entities.keys().collect::<Vec<_>>()
        );
    }
    let cameras: Vec<&String> = summary
        .entities
        .keys()
        .filter(|k| k.starts_with(&format!("/{}/", paths::CAMERAS)) && k.matches('/').count() == 4)
        .collect();
    assert_eq!(cameras.len(), est.len(), "{cameras:?}");
    for o in objects {
        let prefix = format!(
            "/{}",
            paths::object(
                o["id"].as_u64().unwrap() as u32,
                o["label"].as_str().unwrap()
            )
        );
        assert!(
            summary.entities.keys().any(|k| k.starts_with(&prefix)),
            "no points for {prefix}"
        );
    }
}
