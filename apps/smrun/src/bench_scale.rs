//! `smrun bench scale`: how a graph's cost grows with the walk's length. One long walk
//! through a bundled layout is rendered once (or reused), the graph runs on its first N
//! frames for each N (`max_frames` of its `source.scene` node), and every run's wall time,
//! shared memory and summed peak RSS are printed as one JSON object.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use serde_json::{json, Value};

use crate::args::ScaleArgs;
use crate::run::{bench_request, execute};
use crate::tools::data_dir;
use crate::Exit;

pub fn bench_scale(args: &ScaleArgs) -> Result<(), Exit> {
    let mut lengths = args.frames.clone();
    lengths.sort_unstable();
    lengths.dedup();
    let longest = match lengths.last() {
        Some(&n) if lengths[0] > 0 => n,
        _ => {
            return Err(Exit::usage(
                "--frames: every length must be at least 1 frame",
            ))
        }
    };
    let source = source_node(&args.graph)?;
    let walk = args
        .walk
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("scenes-out/scale/{}-{longest}", args.layout)));
    let rendered_s = ensure_walk(args, &walk, longest)?;
    let out = args.run.out.clone().unwrap_or_else(|| {
        std::env::temp_dir().join(format!("sm-bench-scale-{}", std::process::id()))
    });
    let mut runs = Vec::new();
    for n in lengths {
        runs.push(run_length(
            args,
            &walk,
            &source,
            n,
            &out.join(n.to_string()),
        )?);
    }
    let command: Vec<String> = std::env::args().collect();
    let report = json!({
        "command": command.join(" "),
        "graph": args.graph,
        "walk": walk,
        "render_s": rendered_s,
        "runs": runs,
    });
    println!("{report}");
    Ok(())
}

/// The id of the graph's `source.scene` node, whose `max_frames` cuts the walk.
fn source_node(graph: &Path) -> Result<String, Exit> {
    let g = sm_graph::load_graph(graph, &crate::registry::registry(), &[])
        .map_err(|e| Exit::usage(e.to_string()))?;
    g.nodes
        .iter()
        .find(|n| n.kind == "source.scene")
        .map(|n| n.id.clone())
        .ok_or_else(|| {
            Exit::usage(format!(
                "{}: no source.scene node: bench scale runs the graph on a rendered walk",
                graph.display()
            ))
        })
}

/// Renders `frames` frames of the layout into `walk` unless it holds that many already;
/// returns the seconds spent rendering (0 when reused).
fn ensure_walk(args: &ScaleArgs, walk: &Path, frames: u64) -> Result<f64, Exit> {
    if walk.exists() {
        let scene = sm_scene::SceneDir::open(walk).map_err(|e| Exit::usage(e.to_string()))?;
        if scene.len() as u64 >= frames {
            return Ok(0.0);
        }
        return Err(Exit::usage(format!(
            "--walk {}: holds {} frames, fewer than the {frames} asked: remove it or name another folder",
            walk.display(),
            scene.len()
        )));
    }
    let layouts =
        sm_memory::vsibench::load(&args.vsibench).map_err(|e| Exit::usage(e.to_string()))?;
    let layout = layouts
        .into_iter()
        .find(|(id, _)| *id == args.layout)
        .map(|(_, m)| m)
        .ok_or_else(|| {
            Exit::usage(format!(
                "--layout {}: no such layout in {}",
                args.layout,
                args.vsibench.display()
            ))
        })?;
    let opts = sm_scene::RenderOptions {
        frames: frames as usize,
        seed: args.seed,
        images_dir: data_dir().join("images"),
        name: args.layout.clone(),
        source: format!("vsibench:{}#{}", args.vsibench.display(), args.layout),
        ..Default::default()
    };
    let started = Instant::now();
    sm_scene::render_scene(&layout, &opts, walk)
        .with_context(|| format!("rendering the walk into {}", walk.display()))?;
    Ok(started.elapsed().as_secs_f64())
}

/// One run on the first `n` frames, and what it cost.
fn run_length(
    args: &ScaleArgs,
    walk: &Path,
    source: &str,
    n: u64,
    out: &Path,
) -> Result<Value, Exit> {
    let mut set = args.run.set.clone();
    set.push(format!("{source}.max_frames={n}"));
    let req = bench_request(
        &args.graph,
        set,
        walk,
        &args.run.query,
        out,
        args.run.timeout,
    );
    let started = Instant::now();
    let out = execute(&req).map_err(|e| Exit {
        code: e.code,
        message: format!(
            "{n} frames: {} (log: {})",
            e.message,
            out.join("log.txt").display()
        ),
    })?;
    let wall_s = started.elapsed().as_secs_f64();
    let stats = read(&out.join("stats.json"))?;
    let poses = read(&out.join("poses.json"))?;
    let keyframes = read(&out.join("keyframes.json"))?;
    let answer = read(&out.join("answer.json"))?;
    let last_revision = keyframes["revisions"].as_array().and_then(|r| r.last());
    Ok(json!({
        "frames": n,
        "wall_s": wall_s,
        "wall_s_per_1000_frames": wall_s * 1000.0 / n as f64,
        "shm_peak_bytes": stats["totals"]["shm_peak_bytes"],
        "shm_store_bytes": stats["totals"]["shm_bytes"],
        "rss_peak_bytes_sum": stats["totals"]["peak_rss_bytes_sum"],
        "rss_peak_bytes_max": stats["totals"]["peak_rss_bytes_max"],
        "cpu_s": stats["totals"]["cpu_s"],
        "keyframes": last_revision.and_then(|r| r["indices"].as_array()).map(Vec::len),
        "aligned": poses["poses"].as_array().map(Vec::len),
        "answer": answer["parsed"],
        "out": out,
    }))
}

fn read(path: &Path) -> Result<Value, Exit> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| Exit::failure(format!("{}: {e}", path.display())))?;
    serde_json::from_str(&text).map_err(|e| Exit::failure(format!("{}: {e}", path.display())))
}
