//! Viewpoint alignment as real processes: a rendered scene through lexical grounding,
//! uniform key frames, detect.oracle, segment.depth, embed.mobilenetv2, align.mst on XFeat
//! matches, refine.geometry and rasterise.bev; the poses are checked against the scene's
//! ground-truth trajectory and the memory's objects against its ground-truth objects.
//!
//! Needs `cargo build -p smrun -p sm-source -p sm-perceive -p sm-sampler -p sm-grounding
//! -p sm-align -p sm-rasterise --bins` first.

use crate::common;

use std::collections::{BTreeMap, BTreeSet};

use common::*;

type Mat4 = [[f64; 4]; 4];

fn mat4(v: &serde_json::Value) -> Mat4 {
    let mut m = [[0.0; 4]; 4];
    for (r, row) in m.iter_mut().enumerate() {
        for (c, x) in row.iter_mut().enumerate() {
            *x = v[r][c]
                .as_f64()
                .unwrap_or_else(|| panic!("not a 4x4 matrix: {v}"));
        }
    }
    m
}

fn mul(a: &Mat4, b: &Mat4) -> Mat4 {
    let mut m = [[0.0; 4]; 4];
    for (r, row) in m.iter_mut().enumerate() {
        for (c, x) in row.iter_mut().enumerate() {
            *x = (0..4).map(|k| a[r][k] * b[k][c]).sum();
        }
    }
    m
}

/// Inverse of a rigid transform (transposed rotation, rotated negated translation).
fn rigid_inverse(t: &Mat4) -> Mat4 {
    let mut m = [[0.0; 4]; 4];
    for r in 0..3 {
        for c in 0..3 {
            m[r][c] = t[c][r];
        }
        m[r][3] = -(0..3).map(|k| t[k][r] * t[k][3]).sum::<f64>();
    }
    m[3][3] = 1.0;
    m
}

fn centre(t: &Mat4) -> [f64; 3] {
    [t[0][3], t[1][3], t[2][3]]
}

/// Runs tests/graphs/align.toml on a rendered scene into `out`, with `extra` arguments.
fn run_align_graph(scene_dir: &std::path::Path, out: &std::path::Path, extra: &[&str]) {
    let scene_param = format!("detect.scene=\"{}\"", scene_dir.display());
    let mut args = vec![
        "tests/graphs/align.toml",
        "--input",
        scene_dir.to_str().unwrap(),
        "--set",
        &scene_param,
        "--out",
        out.to_str().unwrap(),
        "--timeout",
        "240",
    ];
    args.extend_from_slice(extra);
    let o = run(&args);
    assert!(o.status.success(), "{}", text(&o));
}

/// `root_from_camera` per frame of a poses.json.
fn posed(poses: &serde_json::Value) -> BTreeMap<u64, Mat4> {
    poses["poses"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| (p["frame"].as_u64().unwrap(), mat4(&p["root_from_camera"])))
        .collect()
}

/// Camera-centre RMSE of `root_from_camera` poses against the scene's ground truth anchored
/// at the root (the best rigid alignment, ATE, can only do better).
fn centre_rmse_from_root(est: &BTreeMap<u64, Mat4>, root: u64, scene_dir: &std::path::Path) -> f64 {
    let gt = read_json(&scene_dir.join("gt/poses.json"));
    let world_from: BTreeMap<u64, Mat4> = gt["frames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| (f["index"].as_u64().unwrap(), mat4(&f["world_from_camera"])))
        .collect();
    let root_from_world = rigid_inverse(&world_from[&root]);
    let sq: f64 = est
        .iter()
        .map(|(i, root_from_cam)| {
            let truth = centre(&mul(&root_from_world, &world_from[i]));
            let e = centre(root_from_cam);
            (0..3).map(|k| (truth[k] - e[k]).powi(2)).sum::<f64>()
        })
        .sum();
    (sq / est.len() as f64).sqrt()
}

#[test]
fn mst_alignment_and_fusion_match_ground_truth() {
    const FRAMES: u64 = 30;
    let scene = tempfile::tempdir().unwrap();
    let scene_dir = scene.path().join("scene");
    render_random_scene(&scene_dir, FRAMES);

    let out = tempfile::tempdir().unwrap();
    run_align_graph(&scene_dir, out.path(), &[]);

    // Poses: every key frame either posed or reported unaligned, the root at identity.
    let keyframes = read_json(&out.path().join("keyframes.json"));
    let revisions = keyframes["revisions"].as_array().expect("revisions");
    let key: BTreeSet<u64> = revisions.last().expect("a revision")["indices"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| i.as_u64().unwrap())
        .collect();
    assert_eq!(key.len(), 10, "{keyframes}");
    let poses = read_json(&out.path().join("poses.json"));
    assert_eq!(poses["method"], "align.mst", "{poses}");
    assert_eq!(poses["matcher"], "match.xfeat", "{poses}");
    let est = posed(&poses);
    let unaligned: BTreeSet<u64> = poses["unaligned"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| i.as_u64().unwrap())
        .collect();
    let accounted: BTreeSet<u64> = est
        .keys()
        .copied()
        .chain(unaligned.iter().copied())
        .collect();
    assert_eq!(accounted, key, "{poses}");
    let root = poses["root"].as_u64().unwrap();
    assert!(
        centre(&est[&root]).iter().all(|x| x.abs() < 1e-9),
        "{poses}"
    );
    assert!(
        est.len() >= 4,
        "only {} of 10 key frames aligned: {poses}",
        est.len()
    );

    // Against ground truth, anchored at the root: the best rigid alignment (ATE) can only
    // do better than this.
    let rmse = centre_rmse_from_root(&est, root, &scene_dir);
    assert!(rmse <= 0.10, "camera-centre RMSE {rmse:.3} m: {poses}");

    // The tree: n-1 edges over the aligned frames, each with its pair confidence.
    let tree = read_json(&out.path().join("tree.json"));
    // The pose graph is on by default (session 17), with chains through the ordinary
    // frames between key frames consecutive in time.
    let fit = &tree["timing"]["pose_graph"];
    assert!(fit["odometry_constraints"].as_u64().unwrap() >= 1, "{fit}");
    let edges = tree["edges"].as_array().unwrap();
    assert_eq!(edges.len(), est.len() - 1, "{tree}");
    assert!(
        edges.iter().all(|e| e["inliers"].as_u64().unwrap() >= 15),
        "{tree}"
    );

    // The memory: oracle provenance said, and one object per ground-truth object that the
    // aligned key frames show.
    let memory = read_json(&out.path().join("memory.json"));
    assert_eq!(
        memory["provenance"], "pipeline+detect.oracle",
        "{}",
        memory["provenance"]
    );
    let objects = read_json(&scene_dir.join("gt/objects.json"));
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
    let visibility = read_json(&scene_dir.join("gt/visibility.json"));
    let mut seen: BTreeSet<u64> = BTreeSet::new();
    for f in visibility["frames"].as_array().unwrap() {
        if est.contains_key(&f["index"].as_u64().unwrap()) {
            for v in f["visible"].as_array().unwrap() {
                // detect.oracle's default min_pixels.
                if v["pixels"].as_u64().unwrap() >= 100 {
                    seen.insert(v["id"].as_u64().unwrap());
                }
            }
        }
    }
    let mut gt_counts: BTreeMap<String, usize> = BTreeMap::new();
    for id in &seen {
        *gt_counts.entry(label_of[id].clone()).or_default() += 1;
    }
    let mem_objects = memory["objects"].as_array().unwrap();
    let mut counts: BTreeMap<String, usize> = BTreeMap::new();
    for o in mem_objects {
        *counts
            .entry(o["label"].as_str().unwrap().to_string())
            .or_default() += 1;
        let first = o["first_seen_frame"].as_u64().unwrap();
        let seen_in: Vec<u64> = o["frames_seen"]
            .as_array()
            .unwrap()
            .iter()
            .map(|i| i.as_u64().unwrap())
            .collect();
        assert_eq!(Some(&first), seen_in.iter().min(), "{o}");
        assert!(seen_in.iter().all(|i| est.contains_key(i)), "{o}");
    }
    let total: usize = gt_counts.values().sum();
    let diff = mem_objects.len().abs_diff(total);
    assert!(
        diff <= 1 + total / 5,
        "memory has {} objects {counts:?}, the aligned key frames show {total} {gt_counts:?}",
        mem_objects.len()
    );
    assert!(
        counts.keys().all(|l| gt_counts.contains_key(l)),
        "labels {counts:?} vs {gt_counts:?}"
    );

    // objects.json agrees with the memory; the rasteriser drew it.
    let fused = read_json(&out.path().join("objects.json"));
    assert_eq!(
        fused["objects"].as_array().unwrap().len(),
        mem_objects.len(),
        "{fused}"
    );
    assert!(out.path().join("memory.png").is_file());
}

/// `align.mst`'s pose graph as a real process: the fit uses every tree edge and says what
/// it did in `tree.json`; with `pose_graph = false` (the paper's tree) it is absent. Both
/// keep the poses as close to the ground truth as the tree's own test asks.
#[test]
fn pose_graph_refines_the_tree_and_reports_its_fit_and_turns_off() {
    const FRAMES: u64 = 30;
    let scene = tempfile::tempdir().unwrap();
    let scene_dir = scene.path().join("scene");
    render_random_scene(&scene_dir, FRAMES);
    let out = tempfile::tempdir().unwrap();
    run_align_graph(&scene_dir, out.path(), &[]);
    let tree = read_json(&out.path().join("tree.json"));
    let fit = &tree["timing"]["pose_graph"];
    // The tree over the fit's frames has one edge per free frame, and each is a constraint
    // (tree.json's edges also hold the bridges made after the fit).
    let free = fit["free_frames"].as_u64().unwrap();
    assert!(free >= 3, "{fit}");
    assert!(fit["constraints"].as_u64().unwrap() >= free, "{fit}");
    assert!(fit["iterations"].as_u64().unwrap() >= 1, "{fit}");
    assert!(
        fit["final_cost"].as_f64().unwrap() <= fit["initial_cost"].as_f64().unwrap(),
        "{fit}"
    );
    assert!(fit["max_move_m"].as_f64().unwrap() < 0.15, "{fit}");

    let poses = read_json(&out.path().join("poses.json"));
    let est = posed(&poses);
    let root = poses["root"].as_u64().unwrap();
    assert!(
        centre(&est[&root]).iter().all(|x| x.abs() < 1e-9),
        "{poses}"
    );
    let rmse = centre_rmse_from_root(&est, root, &scene_dir);
    assert!(rmse <= 0.10, "camera-centre RMSE {rmse:.3} m: {poses}");

    let off = tempfile::tempdir().unwrap();
    run_align_graph(&scene_dir, off.path(), &["--set", "align.pose_graph=false"]);
    let tree = read_json(&off.path().join("tree.json"));
    assert!(tree["timing"]["pose_graph"].is_null(), "{tree}");
    let poses = read_json(&off.path().join("poses.json"));
    let est = posed(&poses);
    let root = poses["root"].as_u64().unwrap();
    let rmse = centre_rmse_from_root(&est, root, &scene_dir);
    assert!(rmse <= 0.10, "camera-centre RMSE {rmse:.3} m: {poses}");
}
