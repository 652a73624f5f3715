//! Perception benchmarks, one JSON object per line.
//!
//! `perceive-bench all [--runs N]`: every model in its own child process (so peak RSS is
//! per model): warm-up run, then the median ms per frame of N runs.
//! `perceive-bench model NAME [--runs N] [--batch B]`: one model in this process.
//! `perceive-bench match --left L --right R [--disparity D.npz] [--runs N]`: stereo matching.
//! `perceive-bench masks --scenes DIR... [--frame-step N] [--floor-fraction F]
//! [--border-weight W]`: the depth-cluster masks of the
//! ground-truth instance boxes (detect.oracle's boxes; ORACLE boxes, model-free masks) against
//! the instance images, with and without the background planes.
//! `perceive-bench mono-depth --manifest M --model NAME --scene DIR [--frame-step N]`: a
//! monocular depth model (e.g. PyDNet++ from `tools/models/pydnet_to_onnx.py`, whose
//! manifest it writes beside the model) on a scene's frames against its sensor depth,
//! scaled by the sensor itself (ORACLE scale): per frame (scale and shift fitted to each
//! frame) and once for the whole walk (one scale and shift fitted to every frame pooled),
//! AbsRel and δ < 1.25 over sensor pixels up to 10 m. `--scales RUN/depth.depth.jsonl`
//! also scores the scales a `depth.model` run chose for its key frames (no sensor), beside
//! each key frame's own known-height scale and the sensor's on the same frames.
//! `perceive-bench real-boxes [--data DIR] [--detectors centernet,nanodet]`: the model
//! detectors on real ScanNet frames, scored against the scene's 3D boxes projected into each
//! frame (recall at IoU 0.5 and 0.3 per COCO class, unmatched detections), at the stage's
//! default score threshold and at 0.1; one JSON object. `DIR` holds `scannet0000/` (or is
//! it); default `SM_REAL_DATA`, else `../shared/data/real` from the workspace root. No depth
//! is used, so occluded boxes still count as visible.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use serde_json::json;
use sm_perceive::depth::depth_from_u16;
use sm_perceive::depth::{DepthMap, OutputKind};
use sm_perceive::detect::oracle_instances;
use sm_perceive::detect::real_boxes::{self, ClassRecall, RealBoxes, VisibilityRule};
use sm_perceive::detect::{load_detector, DetectConfig};
use sm_perceive::embed::Embedder;
use sm_perceive::matching::{bench_match, XFeat, XFeatConfig};
use sm_perceive::objects::{
    background_in_box, dominant_depth_mask_without, find_planes, points_in_camera_for_frame,
    remove_outliers, resolve_shared_pixels, score_mask, BoxMask, MaskParams, MaskScore,
    ObjectParams, StructureParams,
};
use sm_perceive::{load_depth_u16, load_rgb, RgbImage};
use sm_scene_format::SceneDir;
use std::collections::BTreeMap;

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

/// The value after `name`, parsed; `None` when the flag is absent.
fn parsed<T: std::str::FromStr>(args: &[String], name: &str) -> Result<Option<T>>
where
    T::Err: std::error::Error + Send + Sync + 'static,
{
    arg(args, name)
        .map(|s| s.parse())
        .transpose()
        .with_context(|| format!("{name}: expected a number"))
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

/// Totals of one mask variant.
#[derive(Default)]
struct MaskTotals {
    ious: Vec<f64>,
    /// Per mask: metres by which the points' trimmed extent (3 % per side and axis, as
    /// fusion trims) reaches past the instance's, summed over both sides of x, y, z.
    overreach: Vec<f64>,
    /// The same for the instance's extent reaching past the points' (what the mask missed).
    underreach: Vec<f64>,
    per_label: BTreeMap<String, Vec<f64>>,
    sum: MaskScore,
    seconds: f64,
}

impl MaskTotals {
    fn add(&mut self, label: &str, s: MaskScore) {
        self.ious.push(s.iou());
        self.per_label
            .entry(label.to_string())
            .or_default()
            .push(s.iou());
        self.sum.hit += s.hit;
        self.sum.on_room += s.on_room;
        self.sum.on_other += s.on_other;
        self.sum.truth += s.truth;
    }

    fn json(&self, variant: &str, frames: usize) -> serde_json::Value {
        let masked = self.sum.mask_pixels().max(1) as f64;
        let n = self.ious.len().max(1) as f64;
        json!({
            "bench": "masks",
            "variant": variant,
            "boxes": "detect.oracle (ORACLE boxes)",
            "frames": frames,
            "masks": self.ious.len(),
            "mean_iou": self.ious.iter().sum::<f64>() / n,
            "median_iou": if self.ious.is_empty() { 0.0 } else { median(self.ious.clone()) },
            "precision": self.sum.hit as f64 / masked,
            "room_share": self.sum.on_room as f64 / masked,
            "other_object_share": self.sum.on_other as f64 / masked,
            "recall": self.sum.hit as f64 / self.sum.truth.max(1) as f64,
            "ms_per_frame": 1e3 * self.seconds / frames.max(1) as f64,
            "median_overreach_m": if self.overreach.is_empty() { 0.0 } else { median(self.overreach.clone()) },
            "mean_overreach_m": self.overreach.iter().sum::<f64>() / self.overreach.len().max(1) as f64,
            "mean_underreach_m": self.underreach.iter().sum::<f64>() / self.underreach.len().max(1) as f64,
            "mean_iou_per_label": self.per_label.iter().map(|(l, v)| (l.clone(), json!(v.iter().sum::<f64>() / v.len() as f64))).collect::<serde_json::Map<_, _>>(),
        })
    }
}

/// Per axis, the 3rd and 97th percentiles of the points (`None` for fewer than 10 points).
fn trimmed_extent(points: &[[f64; 3]]) -> Option<([f64; 3], [f64; 3])> {
    if points.len() < 10 {
        return None;
    }
    let mut lo = [0.0; 3];
    let mut hi = [0.0; 3];
    for a in 0..3 {
        let mut v: Vec<f64> = points.iter().map(|p| p[a]).collect();
        v.sort_by(f64::total_cmp);
        let k = v.len() * 3 / 100;
        lo[a] = v[k];
        hi[a] = v[v.len() - 1 - k];
    }
    Some((lo, hi))
}

/// Depth-cluster masks of every ground-truth instance box of every `step`-th frame, scored
/// against the instance images; one JSON line per variant.
fn bench_masks(scenes: &[PathBuf], step: usize, base: &MaskParams) -> Result<()> {
    // (name, background planes, exclusive pixels between the frame's masks)
    let variants: [(&str, Option<StructureParams>, bool); 3] = [
        ("depth_cluster", None, false),
        (
            "depth_cluster+background_planes",
            Some(StructureParams::default()),
            false,
        ),
        (
            "depth_cluster+background_planes+exclusive",
            Some(StructureParams::default()),
            true,
        ),
    ];
    let mut totals: Vec<MaskTotals> = variants.iter().map(|_| MaskTotals::default()).collect();
    let mut frames = 0;
    for dir in scenes {
        let scene = SceneDir::open(dir).with_context(|| format!("opening {}", dir.display()))?;
        let labels: BTreeMap<u32, String> = scene
            .objects()?
            .with_context(|| format!("{} has no gt/objects.json", dir.display()))?
            .into_iter()
            .map(|o| (o.id, o.label))
            .collect();
        let cam = scene.camera();
        let camera = cam.intrinsics();
        for index in (0..scene.len()).step_by(step) {
            let (Some(ids), Some(values)) = (scene.instances(index)?, scene.depth(index)?) else {
                bail!(
                    "{} frame {index}: needs depth/ and gt/instances/",
                    dir.display()
                );
            };
            let depth = DepthMap {
                width: cam.width,
                height: cam.height,
                values,
                kind: OutputKind::Metric,
            };
            let instances = oracle_instances(&ids, cam.width, cam.height, &labels, 100)?;
            frames += 1;
            let valid = |x: u32, y: u32| depth.at(x, y).is_some_and(|z| z > 0.0);
            for ((_, structure, exclusive), total) in variants.iter().zip(totals.iter_mut()) {
                let start = Instant::now();
                let planes = structure
                    .as_ref()
                    .map(|s| (find_planes(&depth, &camera, s), s));
                let params = MaskParams {
                    structure: structure.clone(),
                    ..base.clone()
                };
                let mut masks: Vec<BoxMask> = instances
                    .iter()
                    .map(|(_, d)| {
                        let background = planes
                            .as_ref()
                            .and_then(|(p, s)| background_in_box(p, d.bbox, s));
                        dominant_depth_mask_without(&depth, d.bbox, &params, background.as_deref())
                    })
                    .collect();
                if *exclusive {
                    resolve_shared_pixels(&mut masks, &depth);
                }
                for ((id, d), mask) in instances.iter().zip(&masks) {
                    let id = u16::try_from(*id).context("instance id above u16")?;
                    total.add(&d.label, score_mask(mask, &ids, cam.width, id, valid));
                    let truth: Vec<(u32, u32)> = (mask.y0..mask.y0 + mask.height)
                        .flat_map(|y| (mask.x0..mask.x0 + mask.width).map(move |x| (x, y)))
                        .filter(|&(x, y)| ids[(y * cam.width + x) as usize] == id)
                        .collect();
                    let lift = |px: &mut dyn Iterator<Item = (u32, u32)>| -> Vec<[f64; 3]> {
                        px.filter_map(|(x, y)| {
                            let z = f64::from(depth.at(x, y)?);
                            (z > 0.0).then(|| {
                                [
                                    (f64::from(x) - cam.cx) * z / cam.fx,
                                    (f64::from(y) - cam.cy) * z / cam.fy,
                                    z,
                                ]
                            })
                        })
                        .collect()
                    };
                    // As the segmenter does: its outlier cut, then fusion's trim.
                    let kept: Vec<[f32; 3]> = remove_outliers(
                        &lift(&mut mask.pixels())
                            .iter()
                            .map(|p| [p[0] as f32, p[1] as f32, p[2] as f32])
                            .collect::<Vec<_>>(),
                        ObjectParams::default().outlier_k,
                    );
                    let got = trimmed_extent(
                        &kept
                            .iter()
                            .map(|p| [f64::from(p[0]), f64::from(p[1]), f64::from(p[2])])
                            .collect::<Vec<_>>(),
                    );
                    let want = trimmed_extent(&lift(&mut truth.into_iter()));
                    if let (Some(got), Some(want)) = (got, want) {
                        total.overreach.push(
                            (0..3)
                                .map(|a| {
                                    (want.0[a] - got.0[a]).max(0.0)
                                        + (got.1[a] - want.1[a]).max(0.0)
                                })
                                .sum(),
                        );
                        total.underreach.push(
                            (0..3)
                                .map(|a| {
                                    (got.0[a] - want.0[a]).max(0.0)
                                        + (want.1[a] - got.1[a]).max(0.0)
                                })
                                .sum(),
                        );
                    }
                }
                total.seconds += start.elapsed().as_secs_f64();
            }
        }
    }
    for ((name, _, _), total) in variants.iter().zip(&totals) {
        println!("{}", total.json(name, frames));
    }
    Ok(())
}

/// Rounds for printing: three decimals are well inside what three frames can resolve.
fn round3(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

fn recall_json(c: &ClassRecall) -> serde_json::Value {
    json!({
        "gt": c.gt,
        "recall_iou50": c.recall_iou50().map(round3),
        "recall_iou30": c.recall_iou30().map(round3),
    })
}

/// The low score threshold every detector also runs at, after the stage's default: what a
/// looser setting would add.
const LOW_THRESHOLD: f32 = 0.1;

/// `perceive-bench mono-depth`: see the module doc.
fn bench_mono_depth(
    manifest: &Path,
    name: &str,
    scene_dir: &Path,
    step: usize,
    run_scales: &[(usize, f64)],
) -> Result<serde_json::Value> {
    use sm_perceive::depth::metrics::{
        depth_scores, fit_affine, known_height_boxes, scale_from_known_heights,
        KNOWN_HEIGHT_BORDER_PX,
    };
    use sm_perceive::depth::{align_depth, DepthModel, MetricCue};
    const MAX_M: f32 = 10.0;
    let manifest =
        sm_onnx::Manifest::load(manifest).with_context(|| manifest.display().to_string())?;
    let mut model = DepthModel::load(&manifest, name, 1)?;
    let scene = SceneDir::open(scene_dir)?;
    anyhow::ensure!(
        scene.has_depth(),
        "{}: no depth/ to score against",
        scene_dir.display()
    );
    let mut detector = load_detector("detect.centernet", DetectConfig::default())?;
    let fy = scene.camera().fy as f32;
    let (mut per_frame, mut maps, mut ms) = (Vec::new(), Vec::new(), Vec::new());
    let (mut median_fit, mut known) = (Vec::new(), Vec::new());
    let mut on_key_frames = KeyFrameScores::default();
    let frames: Vec<usize> = if run_scales.is_empty() {
        (0..scene.len()).step_by(step.max(1)).collect()
    } else {
        run_scales.iter().map(|(i, _)| *i).collect()
    };
    for i in frames {
        let rgb = scene.frame(i)?;
        let frame = RgbImage::new(rgb.width(), rgb.height(), rgb.into_raw())?;
        let truth = scene
            .depth(i)?
            .with_context(|| format!("frame {i}: no depth"))?;
        let t0 = Instant::now();
        let pred = model.predict(&[frame.view()])?.remove(0);
        ms.push(t0.elapsed().as_secs_f64() * 1e3);
        let truth_map = sm_perceive::depth::DepthMap {
            width: pred.width,
            height: pred.height,
            values: truth.clone(),
            kind: OutputKind::Metric,
        };
        let (aligned, _) = align_depth(&pred, &MetricCue::Dense(&truth_map))?;
        per_frame.push(
            depth_scores(&aligned.values, &truth, MAX_M)
                .with_context(|| format!("frame {i}: no valid pixel"))?,
        );
        let scaled =
            |s: f64| -> Vec<f32> { pred.values.iter().map(|p| (s * *p as f64) as f32).collect() };
        // Scale only, from the sensor (an oracle): the median of truth / prediction.
        let mut r: Vec<f64> = pred
            .values
            .iter()
            .zip(&truth)
            .filter(|(p, t)| **p > 0.0 && **t > 0.0 && **t <= MAX_M)
            .map(|(p, t)| f64::from(*t) / f64::from(*p))
            .collect();
        r.sort_by(f64::total_cmp);
        let sensor_scale = r.get(r.len() / 2).copied();
        if let Some(s) = sensor_scale {
            median_fit.extend(depth_scores(&scaled(s), &truth, MAX_M));
        }
        // Scale only, from CenterNet boxes of objects of known height (no sensor).
        let boxes = known_height_boxes(&detector.detect(&[frame.view()])?.remove(0));
        let own = scale_from_known_heights(&pred, &boxes, fy, KNOWN_HEIGHT_BORDER_PX).map(|s| s.0);
        if let Some(s) = own {
            known.extend(depth_scores(&scaled(s), &truth, MAX_M));
        }
        if let Some((_, s)) = run_scales.iter().find(|(k, _)| *k == i) {
            let score = |s: f64| depth_scores(&scaled(s), &truth, MAX_M);
            on_key_frames.run.extend(score(*s));
            on_key_frames.own.extend(own.and_then(score));
            on_key_frames.sensor.extend(sensor_scale.and_then(score));
            if let Some(truth_s) = sensor_scale {
                on_key_frames.scale_errors.push(s / truth_s - 1.0);
            }
        }
        maps.push((pred, truth));
    }
    // One scale and shift for the whole walk, from every 7th valid pixel of every frame.
    let pairs: Vec<(f64, f64)> = maps
        .iter()
        .flat_map(|(p, t)| p.values.iter().zip(t).step_by(7))
        .filter(|(_, &t)| t > 0.0 && t <= MAX_M)
        .map(|(&p, &t)| (p as f64, t as f64))
        .collect();
    let (scale, shift) = fit_affine(&pairs).context("no pixel to fit the walk's scale to")?;
    let walk: Vec<_> = maps
        .iter()
        .filter_map(|(p, t)| {
            let v: Vec<f32> = p
                .values
                .iter()
                .map(|x| (scale * *x as f64 + shift) as f32)
                .collect();
            depth_scores(&v, t, MAX_M)
        })
        .collect();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    Ok(json!({
        "bench": "mono-depth",
        "model": name,
        "scene": scene_dir.display().to_string(),
        "frames": per_frame.len(),
        "oracle": "per_frame_fit, walk_fit and per_frame_scale_only take the scale from the sensor depth; known_heights does not",
        "per_frame_fit": { "abs_rel": mean(&per_frame.iter().map(|s| s.abs_rel).collect::<Vec<_>>()), "delta1": mean(&per_frame.iter().map(|s| s.delta1).collect::<Vec<_>>()) },
        "walk_fit": { "scale": scale, "shift": shift, "abs_rel": mean(&walk.iter().map(|s| s.abs_rel).collect::<Vec<_>>()), "delta1": mean(&walk.iter().map(|s| s.delta1).collect::<Vec<_>>()) },
        "per_frame_scale_only": { "abs_rel": mean(&median_fit.iter().map(|s| s.abs_rel).collect::<Vec<_>>()), "delta1": mean(&median_fit.iter().map(|s| s.delta1).collect::<Vec<_>>()) },
        "known_heights": { "no_sensor": true, "detector": "detect.centernet", "frames_scaled": known.len(), "abs_rel": mean(&known.iter().map(|s| s.abs_rel).collect::<Vec<_>>()), "delta1": mean(&known.iter().map(|s| s.delta1).collect::<Vec<_>>()) },
        "ms_per_frame": median(ms),
        "run_scales": (!run_scales.is_empty()).then(|| on_key_frames.to_json()),
    }))
}

/// `--scales`: a run's key-frame scales scored beside the frames' own known-height scales
/// and the sensor's (an oracle), on the same key frames.
#[derive(Default)]
struct KeyFrameScores {
    run: Vec<sm_perceive::depth::metrics::DepthScores>,
    own: Vec<sm_perceive::depth::metrics::DepthScores>,
    sensor: Vec<sm_perceive::depth::metrics::DepthScores>,
    /// The run's scale against the sensor's, minus one, per key frame.
    scale_errors: Vec<f64>,
}

impl KeyFrameScores {
    fn to_json(&self) -> serde_json::Value {
        let summary = |v: &[sm_perceive::depth::metrics::DepthScores]| {
            let n = v.len().max(1) as f64;
            json!({
                "frames": v.len(),
                "abs_rel": v.iter().map(|s| s.abs_rel).sum::<f64>() / n,
                "delta1": v.iter().map(|s| s.delta1).sum::<f64>() / n,
            })
        };
        let e = &self.scale_errors;
        let n = e.len().max(1) as f64;
        let mean = e.iter().sum::<f64>() / n;
        let spread = (e.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
        json!({
            "run": summary(&self.run),
            "own_known_heights": summary(&self.own),
            "sensor_oracle": summary(&self.sensor),
            "scale_vs_sensor": { "mean": mean, "spread": spread },
        })
    }
}

/// `(frame index, scale)` of every line of a `depth.model` run's `depth.depth.jsonl`.
fn read_run_scales(path: &Path) -> Result<Vec<(usize, f64)>> {
    let text = std::fs::read_to_string(path).with_context(|| path.display().to_string())?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(n, l)| {
            let v: serde_json::Value = serde_json::from_str(l)
                .with_context(|| format!("{}:{}: not JSON", path.display(), n + 1))?;
            match (v["index"].as_u64(), v["scale"].as_f64()) {
                (Some(i), Some(s)) => Ok((i as usize, s)),
                _ => bail!(
                    "{}:{}: expected \"index\" and \"scale\"",
                    path.display(),
                    n + 1
                ),
            }
        })
        .collect()
}

/// `perceive-bench real-boxes`: see the module doc.
fn bench_real_boxes(data: &Path, detectors: &[String]) -> Result<serde_json::Value> {
    let dir = real_boxes::scene_dir(data);
    let rule = VisibilityRule::default();
    let scene = RealBoxes::load(&dir, &rule)
        .with_context(|| format!("loading the real frames at {}", dir.display()))?;
    let frame_name = |f: usize| {
        scene
            .annotations
            .frames
            .get(f)
            .map_or_else(|| f.to_string(), |fr| fr.image.clone())
    };
    let default_threshold = DetectConfig::default().score_threshold;
    let mut runs = Vec::new();
    for name in detectors {
        let kind = if name.starts_with("detect.") {
            name.clone()
        } else {
            format!("detect.{name}")
        };
        for threshold in [default_threshold, LOW_THRESHOLD] {
            let mut detector = load_detector(
                &kind,
                DetectConfig {
                    score_threshold: threshold,
                    ..DetectConfig::default()
                },
            )
            .with_context(|| format!("loading {kind}"))?;
            // The first call pays for session warm-up; time the second.
            scene
                .detect(detector.as_mut())
                .with_context(|| format!("{kind}: warm-up"))?;
            let start = Instant::now();
            let detections = scene
                .detect(detector.as_mut())
                .with_context(|| format!("{kind}: detecting"))?;
            let ms = start.elapsed().as_secs_f64() * 1000.0 / scene.images.len().max(1) as f64;
            let report = scene.score(&detections)?;
            runs.push(json!({
                "kind": kind,
                "threshold": round3(f64::from(threshold)),
                "per_class": report
                    .per_class
                    .iter()
                    .map(|(c, r)| (c.clone(), recall_json(r)))
                    .collect::<serde_json::Map<_, _>>(),
                "recall_iou50": report.recall_iou50().map(round3),
                "recall_iou30": report.recall_iou30().map(round3),
                "annotated_class_detections": report.annotated_class_detections,
                "unmatched_detections": report.unmatched_detections,
                "ignored_detections": report.ignored_detections,
                "unannotated_class_detections": report.unannotated_class_detections,
                "hits_iou30": report.hits.iter().map(|h| json!({
                    "frame": frame_name(h.frame),
                    "object": h.object,
                    "label": h.label,
                    "iou": round3(f64::from(h.iou)),
                    "score": round3(f64::from(h.score)),
                })).collect::<Vec<_>>(),
                "ms_per_frame": (ms * 100.0).round() / 100.0,
            }));
        }
    }
    Ok(json!({
        "bench": "real-boxes",
        "data": dir.display().to_string(),
        "frames": scene.images.len(),
        "gt_boxes": scene.scored_boxes(),
        "gt_boxes_per_frame_all_labels": scene.kept_per_frame(),
        "visibility": {
            "near_m": rule.near_m,
            "min_visible_fraction": rule.min_visible_fraction,
            "min_area_px": rule.min_area_px,
            "centre_in_image": true,
        },
        "note": "no depth: occlusion not tested (a hidden box in view still counts); GT 2D boxes are projections of world-axis-aligned 3D boxes (looser than drawn boxes, hence IoU 0.3 too); unmatched_detections counts detections of annotated COCO classes matching no kept box at IoU 0.3 and no partly visible (dropped) box of their class; detections of classes the scene does not annotate (chairs are visible but unannotated) are listed, not judged",
        "detectors": runs,
        "skipped_labels": real_boxes::skipped_labels(&scene.annotations),
        "skipped_visible": scene.skipped_visible(),
    }))
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let runs: usize = parsed(&args, "--runs")?.unwrap_or(10);
    let batch: usize = parsed(&args, "--batch")?.unwrap_or(1);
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
        Some("masks") => {
            let scenes: Vec<PathBuf> = args
                .iter()
                .skip_while(|a| *a != "--scenes")
                .skip(1)
                .take_while(|a| !a.starts_with("--"))
                .map(PathBuf::from)
                .collect();
            anyhow::ensure!(!scenes.is_empty(), "usage: perceive-bench masks --scenes DIR... [--frame-step N]");
            let step: usize = parsed(&args, "--frame-step")?.unwrap_or(10);
            let mut base = MaskParams::default();
            if let Some(v) = parsed(&args, "--floor-fraction")? {
                base.floor_fraction = v;
            }
            if let Some(v) = parsed(&args, "--border-weight")? {
                base.border_weight = v;
            }
            bench_masks(&scenes, step.max(1), &base)?;
        }
        Some("mono-depth") => {
            let usage = "usage: perceive-bench mono-depth --manifest M --model NAME --scene DIR [--frame-step N] [--scales RUN/depth.depth.jsonl]";
            let manifest = arg(&args, "--manifest").context(usage)?;
            let model = arg(&args, "--model").context(usage)?;
            let scene = arg(&args, "--scene").context(usage)?;
            let step: usize = parsed(&args, "--frame-step")?.unwrap_or(10);
            let scales = match arg(&args, "--scales") {
                Some(f) => read_run_scales(Path::new(&f))?,
                None => Vec::new(),
            };
            println!("{}", bench_mono_depth(Path::new(&manifest), &model, Path::new(&scene), step, &scales)?);
        }
        Some("real-boxes") => {
            let data = arg(&args, "--data").map_or_else(real_boxes::default_data_root, PathBuf::from);
            let detectors: Vec<String> = arg(&args, "--detectors")
                .unwrap_or_else(|| String::from("centernet,nanodet"))
                .split(',')
                .filter(|s| !s.is_empty())
                .map(str::to_string)
                .collect();
            anyhow::ensure!(!detectors.is_empty(), "--detectors: expected e.g. centernet,nanodet");
            println!("{}", bench_real_boxes(&data, &detectors)?);
        }
        _ => bail!("usage: perceive-bench all|model NAME|masks --scenes DIR...|match --left L --right R [--disparity D.npz]|mono-depth --manifest M --model NAME --scene DIR|real-boxes [--data DIR] [--detectors centernet,nanodet] [--runs N] [--batch B]"),
    }
    Ok(())
}
