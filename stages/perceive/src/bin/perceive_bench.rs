//! Perception benchmarks, one JSON object per line.
//!
//! `perceive-bench all [--runs N]`: every model in its own child process (so peak RSS is
//! per model): warm-up run, then the median ms per frame of N runs.
//! `perceive-bench model NAME [--runs N] [--batch B]`: one model in this process.
//! `perceive-bench match --left L --right R [--disparity D.npz] [--runs N]`: stereo matching.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use serde_json::json;
use sm_perceive::depth::depth_from_u16;
use sm_perceive::detect::{load_detector, DetectConfig};
use sm_perceive::embed::Embedder;
use sm_perceive::matching::{bench_match, XFeat, XFeatConfig};
use sm_perceive::objects::{points_in_camera_for_frame, ObjectParams};
use sm_perceive::{load_depth_u16, load_rgb, RgbImage};

const MODELS: [&str; 5] = [
    "detect.centernet",
    "detect.nanodet",
    "embed.mobilenetv2",
    "match.xfeat",
    "objects.depth_cluster",
];

fn repo_file(relative: &str) -> Result<PathBuf> {
    for root in sm_onnx::search_roots() {
        let candidate = root.join(relative);
        if candidate.is_file() {
            return Ok(candidate);
        }
    }
    bail!("{relative} not found above the executable or the crate")
}

fn arg(args: &[String], name: &str) -> Option<String> {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .cloned()
}

/// Peak resident set size of this process, from /proc (MiB).
fn peak_rss_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Times `f` (one call = `frames` frames): one warm-up call, then `runs` calls.
fn time_per_frame(runs: usize, frames: usize, mut f: impl FnMut() -> Result<()>) -> Result<f64> {
    f()?;
    let mut times = Vec::new();
    for _ in 0..runs.max(1) {
        let start = Instant::now();
        f()?;
        times.push(start.elapsed().as_secs_f64() * 1000.0 / frames as f64);
    }
    Ok(median(times))
}

fn bench_model(name: &str, runs: usize, batch: usize) -> Result<serde_json::Value> {
    let coffee = load_rgb(&repo_file("data/images/coffee.png")?)?;
    let frames: Vec<RgbImage> = vec![coffee; batch.max(1)];
    let views: Vec<_> = frames.iter().map(RgbImage::view).collect();
    let load_start = Instant::now();
    let ms = match name {
        "detect.centernet" | "detect.nanodet" => {
            let mut detector = load_detector(
                name,
                DetectConfig {
                    batch_size: batch,
                    ..DetectConfig::default()
                },
            )?;
            time_per_frame(runs, views.len(), || {
                detector.detect(&views).map(|_| ()).map_err(Into::into)
            })?
        }
        "embed.mobilenetv2" => {
            let mut embedder = Embedder::load(batch)?;
            time_per_frame(runs, views.len(), || {
                embedder.embed(&views).map(|_| ()).map_err(Into::into)
            })?
        }
        "match.xfeat" => {
            let left = load_rgb(&repo_file("data/images/motorcycle_left.png")?)?;
            let right = load_rgb(&repo_file("data/images/motorcycle_right.png")?)?;
            let mut xfeat = XFeat::load(XFeatConfig::default())?;
            // A pair = two frames.
            time_per_frame(runs, 2, || {
                xfeat
                    .match_frames(&left, &right, None)
                    .map(|_| ())
                    .map_err(Into::into)
            })?
        }
        "objects.depth_cluster" => {
            let (w, h, raw) = load_depth_u16(&repo_file("data/rgbd/TUM_depth.png")?)?;
            let depth = depth_from_u16(&raw, w, h, 5000.0)?;
            let tum = load_rgb(&repo_file("data/rgbd/TUM_color.png")?)?;
            let mut detector = load_detector("detect.centernet", DetectConfig::default())?;
            let detections = detector.detect(&[tum.view()])?.remove(0);
            let camera = sm_messages::CameraIntrinsics {
                fx: 525.0,
                fy: 525.0,
                cx: 319.5,
                cy: 239.5,
                width: w,
                height: h,
            };
            let params = ObjectParams::default();
            time_per_frame(runs, 1, || {
                points_in_camera_for_frame(0, &detections, None, &depth, &camera, &params)
                    .map(|_| ())
                    .map_err(Into::into)
            })?
        }
        other => bail!("unknown model `{other}` (one of {MODELS:?})"),
    };
    Ok(json!({
        "model": name,
        "batch": batch,
        "ms_per_frame": (ms * 100.0).round() / 100.0,
        "runs": runs,
        "load_and_bench_s": (load_start.elapsed().as_secs_f64() * 100.0).round() / 100.0,
        "peak_rss_mib": peak_rss_mib().map(|m| m.round()),
    }))
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let runs: usize = arg(&args, "--runs")
        .map(|s| s.parse())
        .transpose()
        .context("--runs")?
        .unwrap_or(10);
    let batch: usize = arg(&args, "--batch")
        .map(|s| s.parse())
        .transpose()
        .context("--batch")?
        .unwrap_or(1);
    match args.get(1).map(String::as_str) {
        Some("model") => {
            let name = args.get(2).context("usage: perceive-bench model NAME")?;
            println!("{}", bench_model(name, runs, batch)?);
        }
        Some("all") => {
            let exe = std::env::current_exe().context("own executable")?;
            for name in MODELS {
                let out = std::process::Command::new(&exe)
                    .args(["model", name, "--runs", &runs.to_string(), "--batch", &batch.to_string()])
                    .output()
                    .with_context(|| format!("running the {name} benchmark"))?;
                if !out.status.success() {
                    bail!("{name}: {}", String::from_utf8_lossy(&out.stderr));
                }
                print!("{}", String::from_utf8_lossy(&out.stdout));
            }
        }
        Some("match") => {
            let left = arg(&args, "--left").context("--left L.png")?;
            let right = arg(&args, "--right").context("--right R.png")?;
            let disparity = arg(&args, "--disparity");
            let result = bench_match(Path::new(&left), Path::new(&right), disparity.as_deref().map(Path::new), XFeatConfig::default(), runs)?;
            println!("{}", serde_json::to_string(&result)?);
        }
        _ => bail!("usage: perceive-bench all|model NAME|match --left L --right R [--disparity D.npz] [--runs N] [--batch B]"),
    }
    Ok(())
}
