//! `smrun bench real`: runs a graph on a real walk and scores what it built against the
//! walk's ground-truth poses (and, when given, reference objects measured from the walk's
//! fused depth). Prints one JSON object.

use std::path::Path;
use std::time::Instant;

use nalgebra::Isometry3;
use serde::de::DeserializeOwned;
use serde_json::{json, Value};
use sm_align::kabsch::from_mat4;

use crate::args::RealArgs;
use crate::real::{
    error_stats, floor_agreement, fragments, path_scale, place, pose_fit, score_objects,
    trajectory_error, ReferenceFile, FRAGMENT_GAP_S,
};
use crate::run::{bench_request, execute};
use crate::Exit;

fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T, Exit> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| Exit::failure(format!("{}: {e}", path.display())))?;
    serde_json::from_str(&text).map_err(|e| Exit::failure(format!("{}: {e}", path.display())))
}

/// The run's output poses in the memory's frame: `world_from_root * root_from_camera`.
fn memory_poses(
    out: &Path,
    memory: &sm_memory::Memory,
) -> Result<Vec<(u64, Isometry3<f64>)>, Exit> {
    let poses: Value = read_json(&out.join("poses.json"))?;
    let world_from_root = match &memory.world_from_root_camera {
        Some(m) => from_mat4(m).map_err(|e| Exit::failure(format!("memory.json: {e}")))?,
        None => Isometry3::identity(),
    };
    let list = poses["poses"]
        .as_array()
        .ok_or_else(|| Exit::failure("poses.json: no `poses` array"))?;
    list.iter()
        .map(|p| {
            let frame = p["frame"]
                .as_u64()
                .ok_or_else(|| Exit::failure("poses.json: a pose without `frame`"))?;
            let m: [[f64; 4]; 4] = serde_json::from_value(p["root_from_camera"].clone())
                .map_err(|e| Exit::failure(format!("poses.json: frame {frame}: {e}")))?;
            let root_from_camera =
                from_mat4(&m).map_err(|e| Exit::failure(format!("poses.json: {e}")))?;
            Ok((frame, world_from_root * root_from_camera))
        })
        .collect()
}

/// The key frames of the sampler's last revision.
fn key_frames(out: &Path) -> Result<Vec<u64>, Exit> {
    let report: Value = read_json(&out.join("keyframes.json"))?;
    let last = report["revisions"]
        .as_array()
        .and_then(|r| r.last())
        .ok_or_else(|| Exit::failure("keyframes.json: no revision"))?;
    serde_json::from_value(last["indices"].clone())
        .map_err(|e| Exit::failure(format!("keyframes.json: revisions[-1].indices: {e}")))
}

pub fn bench_real(args: &RealArgs) -> Result<(), Exit> {
    let scene = sm_scene::SceneDir::open(&args.scene).map_err(|e| Exit::usage(e.to_string()))?;
    let gt_poses = scene
        .poses()
        .map_err(|e| Exit::usage(e.to_string()))?
        .ok_or_else(|| {
            Exit::usage(format!(
                "{}: no gt/poses.json (a real walk needs its ground-truth poses)",
                args.scene.display()
            ))
        })?;
    let reference: Option<ReferenceFile> = match &args.reference {
        Some(p) => Some(read_json(p).map_err(|e| Exit::usage(e.message))?),
        None => None,
    };
    let gt: Vec<(u64, Isometry3<f64>)> = gt_poses
        .iter()
        .map(|p| from_mat4(&p.world_from_camera).map(|t| (p.index, t)))
        .collect::<Result<_, _>>()
        .map_err(|e| Exit::usage(format!("{}/gt/poses.json: {e}", args.scene.display())))?;

    let out = match &args.run.out {
        Some(o) => o.clone(),
        None => std::env::temp_dir().join(format!("sm-bench-real-{}", std::process::id())),
    };
    let started = Instant::now();
    let req = bench_request(
        &args.graph,
        args.run.set.clone(),
        &args.scene,
        &args.run.query,
        &out,
        args.run.timeout,
    );
    let log = out.join("log.txt");
    let out = execute(&req).map_err(|e| Exit {
        code: e.code,
        // A graph refused before any process started wrote no log.
        message: if log.exists() {
            format!("{} (log: {})", e.message, log.display())
        } else {
            e.message
        },
    })?;
    let wall_s = started.elapsed().as_secs_f64();
    let timestamps: Vec<f64> = gt_poses.iter().map(|p| p.timestamp_s).collect();
    let walk = Walk {
        scene: &scene,
        gt: &gt,
        timestamps: &timestamps,
    };
    let report = score_run(&out, &walk, reference.as_ref(), args, wall_s)?;
    println!(
        "{}",
        serde_json::to_string(&report).map_err(|e| Exit::failure(e.to_string()))?
    );
    Ok(())
}

/// The walk a run is scored against.
struct Walk<'a> {
    scene: &'a sm_scene::SceneDir,
    /// `(frame, world_from_camera)` from `gt/poses.json`.
    gt: &'a [(u64, Isometry3<f64>)],
    timestamps: &'a [f64],
}

fn score_run(
    out: &Path,
    walk: &Walk,
    reference: Option<&ReferenceFile>,
    args: &RealArgs,
    wall_s: f64,
) -> Result<Value, Exit> {
    let memory = sm_memory::Memory::load(out.join("memory.json"))
        .map_err(|e| Exit::failure(e.to_string()))?;
    let est = memory_poses(out, &memory)?;
    let keys = key_frames(out)?;
    let objects_report: Value = read_json(&out.join("objects.json"))?;
    let up_source = memory
        .up_source
        .as_deref()
        .or(objects_report["up_source"].as_str())
        .unwrap_or("unknown");
    let fit = trajectory_error(&est, walk.gt);
    let errors: Vec<f64> = fit
        .as_ref()
        .map(|f| f.per_frame.iter().map(|p| p.1).collect())
        .unwrap_or_default();
    let stats = error_stats(&errors);
    let scale = path_scale(&est, walk.gt);
    let frags: Vec<Value> = fragments(walk.timestamps, FRAGMENT_GAP_S)
        .into_iter()
        .map(|r| {
            let k = keys.iter().filter(|i| r.contains(i)).count();
            let a = est.iter().filter(|(i, _)| r.contains(i)).count();
            let e: Vec<f64> = fit
                .as_ref()
                .map(|f| {
                    f.per_frame
                        .iter()
                        .filter(|(i, _)| r.contains(i))
                        .map(|p| p.1)
                        .collect()
                })
                .unwrap_or_default();
            let s = error_stats(&e);
            json!({
                "first": r.start, "last": r.end - 1, "keyframes": k, "aligned": a,
                "ate_mean_m": s.map(|s| s.mean), "ate_median_m": s.map(|s| s.median),
                "contains_root": memory.root_frame.is_some_and(|f| r.contains(&f)),
            })
        })
        .collect();
    let objects: Vec<Value> = memory
        .objects
        .iter()
        .map(|o| json!({ "label": o.label, "size": o.bbox.size, "centre": o.bbox.centre, "yaw": o.bbox.yaw }))
        .collect();
    let reference_json = match (reference, pose_fit(&est, walk.gt)) {
        (Some(r), Some(f)) => Some(score_reference(r, f, &memory)?),
        (Some(_), None) => Some(json!({ "error": "no aligned frame: no fit" })),
        _ => None,
    };
    let command: Vec<String> = std::env::args().collect();
    Ok(json!({
        "command": command.join(" "),
        "scene": args.scene,
        "graph": args.graph,
        "provenance": memory.provenance,
        "frames": walk.scene.len(),
        "keyframes": keys.len(),
        "aligned": est.len(),
        "ate_mean_m": stats.map(|s| s.mean),
        "ate_median_m": stats.map(|s| s.median),
        "ate_rmse_m": stats.map(|s| s.rmse),
        "path_scale": scale.map(|s| s.scale),
        "ate_after_scale_mean_m": scale.map(|s| s.ate_mean_m),
        "fragments": frags,
        "root_frame": memory.root_frame,
        "floor_found": up_source == "floor_plane",
        "up_source": up_source,
        "objects": objects,
        "reference": reference_json,
        "wall_s": wall_s,
        "out": out,
    }))
}

fn score_reference(
    r: &ReferenceFile,
    gt_from_memory: Isometry3<f64>,
    memory: &sm_memory::Memory,
) -> Result<Value, Exit> {
    let reference_from_world = from_mat4(&r.reference_from_world)
        .map_err(|e| Exit::usage(format!("reference_from_world: {e}")))?;
    let reference_from_memory = reference_from_world * gt_from_memory;
    let placed: Vec<_> = memory
        .objects
        .iter()
        .map(|o| {
            place(
                &reference_from_memory,
                &o.label,
                o.bbox.centre,
                o.bbox.size,
                o.bbox.yaw,
            )
        })
        .collect();
    let (scores, stray) = score_objects(&placed, &r.objects);
    let centres: Vec<[f64; 3]> = r.objects.iter().map(|o| o.centre).collect();
    Ok(json!({
        "objects": scores,
        "unassigned": stray,
        "floor": floor_agreement(&reference_from_memory, &centres),
    }))
}
