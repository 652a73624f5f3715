//! Real walks as real processes: `smrun bench real` runs `graphs/real.toml` (CenterNet,
//! sensor depth, XFeat, MobileNetV2; no oracle) on the real office walk and its figures are
//! checked against the walk's ground-truth poses and the reference objects measured from
//! its fused depth (`data/real-reference/office/objects.json`).
//!
//! The walk is research data the project may not redistribute: it is read from
//! `SM_REAL_DATA` (the folder holding `office/`), else `../shared/data/real`. Without it
//! the tests say so and pass; CI (`.ci/run`) refuses to start without it.

use crate::common;

use std::path::PathBuf;

use common::*;

fn real_data() -> Option<PathBuf> {
    let root = std::env::var_os("SM_REAL_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo_root().join("../shared/data/real"));
    if root.join("office/gt/poses.json").is_file() {
        Some(root)
    } else {
        eprintln!(
            "skipped: real data not found at {} (set SM_REAL_DATA)",
            root.display()
        );
        None
    }
}

fn bench_real(scene: &std::path::Path, extra: &[&str]) -> serde_json::Value {
    let scene = scene.display().to_string();
    let mut args = vec![
        "bench",
        "real",
        "--scene",
        &scene,
        "--reference",
        "data/real-reference/office/objects.json",
        "--json",
    ];
    args.extend_from_slice(extra);
    let o = run(&args);
    assert!(o.status.success(), "smrun bench real failed:\n{}", text(&o));
    serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|e| panic!("bench real printed no JSON ({e}):\n{}", text(&o)))
}

/// `bench real` of the office at its own 30 fps with the default graph, run once for the
/// tests that read it.
fn office_report(data: &std::path::Path) -> &'static serde_json::Value {
    static REPORT: std::sync::OnceLock<serde_json::Value> = std::sync::OnceLock::new();
    REPORT.get_or_init(|| bench_real(&data.join("office"), &[]))
}

fn reference_score<'a>(report: &'a serde_json::Value, name: &str) -> &'a serde_json::Value {
    report["reference"]["objects"]
        .as_array()
        .and_then(|a| a.iter().find(|o| o["name"] == name))
        .unwrap_or_else(|| panic!("no reference object {name} in {report}"))
}

fn f(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

/// Labels of the memory's objects, sorted.
fn labels(report: &serde_json::Value) -> Vec<String> {
    let mut l: Vec<String> = report["objects"]
        .as_array()
        .expect("objects")
        .iter()
        .map(|o| o["label"].as_str().unwrap_or_default().to_string())
        .collect();
    l.sort();
    l
}

/// The office with the real detector: the fragment that holds the root aligns whole and
/// within 2.5 cm of the ground-truth trajectory (2.0 cm measured, docs/RESULTS.md), the
/// floor is found and lies on the reference floor, and each of the three reference chairs
/// is in the memory once, measured right, with no other chair beside them.
#[test]
fn office_rgbd_with_the_real_detector_against_ground_truth() {
    let Some(data) = real_data() else { return };
    let r = office_report(&data);
    assert_eq!(r["provenance"], "pipeline", "no oracle may contribute: {r}");
    let root = r["fragments"]
        .as_array()
        .and_then(|a| a.iter().find(|f| f["contains_root"] == true))
        .unwrap_or_else(|| panic!("no fragment holds the root: {r}"));
    let share = f(&root["aligned"]) / f(&root["keyframes"]);
    assert!(share >= 0.9, "root fragment aligned {share}: {r}");
    assert!(f(&r["ate_mean_m"]) <= 0.025, "ATE {}", r["ate_mean_m"]);
    assert_eq!(r["floor_found"], true, "{r}");
    let floor = &r["reference"]["floor"];
    assert!(f(&floor["height_max_abs_m"]) <= 0.05, "floor {floor}");
    assert!(f(&floor["tilt_deg"]) <= 2.0, "floor {floor}");
    for name in ["chair_1", "chair_2", "chair_3"] {
        let chair = reference_score(r, name);
        assert_eq!(chair["found"], 1, "{chair}");
        assert!(f(&chair["longest_side_rel_err"]).abs() <= 0.2, "{chair}");
        assert!(f(&chair["centre_err_m"]) <= 0.15, "{chair}");
    }
    let chairs = labels(r).iter().filter(|l| *l == "chair").count();
    assert_eq!(chairs, 3, "one memory object per chair: {r}");
    // The key frames left out are named in the memory and its text, so an answerer knows
    // that the memory covers only part of the walk.
    let out = std::path::Path::new(r["out"].as_str().expect("out"));
    let poses: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("poses.json")).expect("poses.json"))
            .expect("poses.json parses");
    let memory: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("memory.json")).expect("memory.json"))
            .expect("memory.json parses");
    let unaligned: Vec<u64> = serde_json::from_value(poses["unaligned"].clone()).expect("list");
    let unplaced: Vec<u64> =
        serde_json::from_value(memory["unplaced_frames"].clone()).expect("unplaced_frames");
    let outside_root: f64 = r["fragments"]
        .as_array()
        .expect("fragments")
        .iter()
        .map(|g| f(&g["keyframes"]) - f(&g["aligned"]))
        .sum();
    assert_eq!(unplaced.len() as f64, outside_root, "{r}");
    assert_eq!(unplaced, unaligned);
    let text = std::fs::read_to_string(out.join("memory.txt")).expect("memory.txt");
    let named = format!(
        "not placed: {} key frame(s) of the video (frames {});",
        unaligned.len(),
        unaligned
            .iter()
            .map(u64::to_string)
            .collect::<Vec<_>>()
            .join(", ")
    );
    assert!(text.contains(&named), "{text}");
}

/// The same walk at 30, 15 and 10 fps (every frame, every 2nd, every 3rd, renumbered with
/// the rate in camera.json): the root's fragment aligns the same share of its key frames
/// (within one frame) and the memory holds the same objects, of the same sizes.
#[test]
fn office_at_30_15_and_10_fps_builds_the_same_memory() {
    let Some(data) = real_data() else { return };
    let tmp = tempfile::tempdir().expect("temp dir");
    let mut reports = vec![office_report(&data).clone()];
    for every in ["2", "3"] {
        let scene = tmp.path().join(format!("every{every}"));
        let out = scene.display().to_string();
        let office = data.join("office").display().to_string();
        let o = run(&[
            "scene", "resample", "--input", &office, "--every", every, "--out", &out,
        ]);
        assert!(o.status.success(), "{}", text(&o));
        reports.push(bench_real(&scene, &[]));
    }
    let root_missing = |r: &serde_json::Value| -> f64 {
        let root = r["fragments"]
            .as_array()
            .and_then(|a| a.iter().find(|f| f["contains_root"] == true))
            .unwrap_or_else(|| panic!("no fragment holds the root: {r}"));
        f(&root["keyframes"]) - f(&root["aligned"])
    };
    let base = &reports[0];
    for r in &reports[1..] {
        assert!(
            (root_missing(r) - root_missing(base)).abs() <= 1.0,
            "unaligned key frames of the root's fragment differ:\n{base}\n{r}"
        );
        assert_eq!(labels(r), labels(base), "{base}\n{r}");
        for name in ["chair_1", "chair_2", "chair_3"] {
            let (a, b) = (reference_score(base, name), reference_score(r, name));
            assert_eq!(a["found"], b["found"], "{name}: {a} vs {b}");
            if a["found"] != 0 {
                let d = f(&a["longest_side_rel_err"]) - f(&b["longest_side_rel_err"]);
                assert!(d.abs() <= 0.1, "{name}: {a} vs {b}");
            }
        }
    }
}

/// A walk without ground-truth poses cannot be scored: a usage error naming the folder,
/// before anything starts.
#[test]
fn bench_real_refuses_a_walk_without_poses() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let scene = tmp.path().join("walk");
    std::fs::create_dir_all(scene.join("frames")).expect("frames/");
    std::fs::write(
        scene.join("camera.json"),
        r#"{"fx": 500, "fy": 500, "cx": 3.5, "cy": 2.5, "width": 8, "height": 6}"#,
    )
    .expect("camera.json");
    image::RgbImage::new(8, 6)
        .save(scene.join("frames/000000.png"))
        .expect("frame");
    let dir = scene.display().to_string();
    let o = run(&["bench", "real", "--scene", &dir, "--json"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert_eq!(
        String::from_utf8_lossy(&o.stderr).trim(),
        format!("error: {dir}: no gt/poses.json (a real walk needs its ground-truth poses)")
    );
}

/// Resampling needs a positive step, and a reference file that does not parse is named.
#[test]
fn resample_and_reference_errors_name_what_is_wrong() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let out = tmp.path().join("out").display().to_string();
    let o = run(&[
        "scene", "resample", "--input", "graphs", "--every", "0", "--out", &out,
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert_eq!(
        String::from_utf8_lossy(&o.stderr).trim(),
        "error: --every must be >= 1"
    );
    let Some(data) = real_data() else { return };
    let bad = tmp.path().join("objects.json");
    std::fs::write(&bad, "{\"objects\": []}").expect("write");
    let (scene, reference) = (
        data.join("office").display().to_string(),
        bad.display().to_string(),
    );
    let o = run(&[
        "bench",
        "real",
        "--scene",
        &scene,
        "--reference",
        &reference,
        "--json",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert_eq!(
        String::from_utf8_lossy(&o.stderr).trim(),
        format!("error: {reference}: missing field `reference_from_world` at line 1 column 15")
    );
}

/// PyDNet++ converted by `tools/convert-pydnet.sh` (its weights stay outside the project).
fn pydnet_manifest() -> Option<PathBuf> {
    let m = repo_root().join(".cache/models/manifest.toml");
    if m.is_file() {
        Some(m)
    } else {
        eprintln!(
            "skipped: {} not found (run tools/convert-pydnet.sh with the PyDNet++ weights)",
            m.display()
        );
        None
    }
}

/// RGB only: PyDNet++ scaled per frame from CenterNet's boxes of objects of known height,
/// with no sensor anywhere, is within AbsRel 0.25 of the office's sensor depth.
#[test]
fn office_monocular_depth_scaled_without_a_sensor() {
    let (Some(data), Some(manifest)) = (real_data(), pydnet_manifest()) else {
        return;
    };
    let (m, scene) = (
        manifest.display().to_string(),
        data.join("office").display().to_string(),
    );
    let o = std::process::Command::new(bin_dir().join("perceive-bench"))
        .args(["mono-depth", "--manifest", &m, "--model", "depth.pydnet"])
        .args(["--scene", &scene, "--frame-step", "10"])
        .output()
        .expect("start perceive-bench");
    assert!(o.status.success(), "{}", text(&o));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON");
    let known = &r["known_heights"];
    assert_eq!(known["no_sensor"], true);
    assert!(f(&known["frames_scaled"]) >= 6.0, "{r}");
    assert!(f(&known["abs_rel"]) <= 0.25, "{r}");
    // The oracle per-frame fit is the floor any recovery can reach.
    assert!(
        f(&r["per_frame_fit"]["abs_rel"]) <= f(&known["abs_rel"]),
        "{r}"
    );
}

/// The RGB-only graph on the office: runs end to end with no depth sensor, gives every key
/// frame one scale level with the key frames it shares points with, aligns the key frames
/// of one fragment whole within 3 cm, and measures the chair it sees whole.
#[test]
fn office_rgb_only_graph_without_a_depth_sensor() {
    let (Some(data), Some(_)) = (real_data(), pydnet_manifest()) else {
        return;
    };
    let out = tempfile::tempdir().expect("temp dir");
    let out = out.path().to_str().expect("utf-8 path");
    let r = bench_real(
        &data.join("office"),
        &["--graph", "graphs/paper-rgb.toml", "--out", out],
    );
    assert_eq!(r["provenance"], "pipeline", "{r}");
    let whole = r["fragments"]
        .as_array()
        .expect("fragments")
        .iter()
        .any(|fr| f(&fr["keyframes"]) > 0.0 && fr["aligned"] == fr["keyframes"]);
    assert!(whole, "no fragment aligned whole: {r}");
    // One scale level for key frames that see the same points: 1.96 cm (3.32 cm with each
    // key frame's own known-height scale).
    assert!(f(&r["ate_mean_m"]) <= 0.03, "{r}");
    let chair = reference_score(&r, "chair_1");
    assert_eq!(chair["found"], 1, "{chair}");
    assert!(f(&chair["longest_side_rel_err"]).abs() <= 0.1, "{chair}");
    assert!(f(&chair["centre_err_m"]) <= 0.15, "{chair}");
    let log = std::fs::read_to_string(format!("{out}/depth.depth.jsonl")).expect("depth log");
    let chained = log
        .lines()
        .filter(|l| l.contains("\"chained over the key frames that see the same points\""))
        .count();
    assert_eq!(chained, f(&r["keyframes"]) as usize, "{log}");
}
