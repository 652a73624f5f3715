//! `depth.model` as a stage: monocular depth of the final key frames, scale-aligned per
//! frame to the metric cue when one is wired, published as a frame store keyed by frame
//! index (so consumers read it exactly like the sensor's depth).
//!
//! No depth weights ship with the project: the stage fails at start with the name of the
//! manifest entry it needs until the user adds their export.

use anyhow::Context;
use serde::Deserialize;
use sm_graph::NodeConfig;
use sm_messages::{matches_from_values, CameraIntrinsics, MatchRequest, MatchResponse};
use sm_onnx::Manifest;
use sm_runtime::{ClientPort, OutputOptions, PortOptions, Stage, StageContext};

use super::artefacts::write_jsonl;
use super::held::{depth_map, rgb_view};
use super::keyframed::gather_with;
use super::service::{batches, positive};
use crate::depth::chain::{chain_scales, scale_ratio, RatioParams, ScaleRatio};
use crate::depth::metrics::{
    known_height_boxes, scale_from_known_heights, KNOWN_HEIGHTS_M, KNOWN_HEIGHT_BORDER_PX,
};
use crate::depth::{align_depth, DepthMap, DepthModel, MetricCue, OutputKind};

/// A key frame waiting for its metres: index, its own known-height scale and box count
/// (`None` without a whole box of a known height), relative depth.
type Unscaled = (u64, Option<(f64, usize)>, DepthMap);

/// Initial size of one depth message (640x480 f32 + meta); grows on demand.
const DEPTH_BYTES: usize = 640 * 480 * 4 + 4096;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DepthParams {
    pub model: String,
    pub manifest: String,
    pub batch: i64,
    pub scale_span: i64,
    pub max_frames: i64,
}

pub struct DepthStage {
    model: DepthModel,
    name: String,
    batch: usize,
    scale_span: usize,
    capacity: usize,
}

impl Stage for DepthStage {
    type Params = DepthParams;

    fn new(p: DepthParams, _config: &NodeConfig) -> anyhow::Result<Self> {
        let batch = positive("batch", p.batch)?;
        let capacity = positive("max_frames", p.max_frames)?;
        let scale_span = positive("scale_span", p.scale_span)?;
        let manifest = if p.manifest.is_empty() {
            Manifest::discover()?
        } else {
            Manifest::load(std::path::Path::new(&p.manifest))
                .with_context(|| format!("parameter manifest = {:?}", p.manifest))?
        };
        let model = DepthModel::load(&manifest, &p.model, batch).with_context(|| {
            format!(
                "depth.model needs a user-supplied monocular depth ONNX: add a manifest entry \
                 named `{}` (Depth-Anything-V2 signature [1,3,H,W] -> [1,H,W], with \
                 output_kind and [preprocessing]) to {}, or set parameter `model`",
                p.model,
                manifest.dir.join("manifest.toml").display()
            )
        })?;
        Ok(DepthStage {
            model,
            name: p.model,
            batch,
            scale_span,
            capacity,
        })
    }

    fn port_options(&self) -> PortOptions {
        PortOptions::default().output(
            "depth",
            OutputOptions {
                initial_max_len: DEPTH_BYTES,
                buffer: 4,
                max_borrowed: self.capacity + 2,
                growable: true,
            },
        )
    }

    fn run(&mut self, ctx: &mut StageContext) -> anyhow::Result<()> {
        let mut store = ctx.frame_store_writer("depth")?;
        let mut matches = if ctx.has_input("matches") {
            Some(ctx.client("matches")?)
        } else {
            None
        };
        let mut g = gather_with(ctx, Some("depth"), true)?;
        anyhow::ensure!(
            g.targets.len() <= self.capacity,
            "{} key frames exceed the output store's capacity (parameter max_frames = {})",
            g.targets.len(),
            self.capacity
        );
        let source = format!("model:{}", self.name);
        let mut log = Vec::with_capacity(g.targets.len());
        let mut unscaled: Vec<Unscaled> = Vec::new();
        let targets = g.targets.clone();
        for batch in batches(&targets, self.batch) {
            g.fetch(batch)?;
            let predictions = {
                let views = batch
                    .iter()
                    .map(|&i| {
                        g.frames
                            .get(i)
                            .with_context(|| format!("key frame {i} is not in the frame store"))
                            .and_then(rgb_view)
                    })
                    .collect::<anyhow::Result<Vec<_>>>()?;
                self.model.predict(&views)?
            };
            for (&i, prediction) in batch.iter().zip(predictions) {
                let cue = match g.extra.as_ref().and_then(|e| e.get(i)) {
                    Some(m) => Some(depth_map(m)?),
                    None => None,
                };
                let (map, entry) = match cue {
                    Some(cue) if cue.kind == OutputKind::Metric => {
                        let (map, a) = align_depth(&prediction, &MetricCue::Dense(&cue))
                            .with_context(|| format!("aligning the depth of frame {i}"))?;
                        let entry = serde_json::json!({
                            "index": i, "aligned": true, "scale": a.scale, "shift": a.shift,
                            "samples": a.samples, "median_abs_error_m": a.median_abs_error_m,
                        });
                        (map, entry)
                    }
                    Some(_) => anyhow::bail!("the metric cue of frame {i} is not metric depth"),
                    None if g.camera.is_some() && g.detections.contains_key(&i) => {
                        // Published once every key frame's scale is known (see below).
                        unscaled.push((i, known_height_scale(&prediction, &g, i)?, prediction));
                        g.frames.release(i);
                        continue;
                    }
                    None => {
                        if prediction.kind != OutputKind::Metric {
                            tracing::warn!("frame {i}: no metric cue, publishing relative depth");
                        }
                        let entry = serde_json::json!({
                            "index": i, "aligned": false,
                            "metric": prediction.kind == OutputKind::Metric,
                        });
                        (prediction, entry)
                    }
                };
                let (meta, bytes) = map.to_message(i, &source);
                store.publish(i, &meta, bytes.len(), |buf| buf.copy_from_slice(&bytes))?;
                log.push(entry);
                g.frames.release(i);
            }
        }
        let camera = g.camera;
        drop(g);
        let ratios = match (matches.as_mut(), camera.as_ref()) {
            (Some(client), Some(camera)) if unscaled.len() > 1 => {
                scale_ratios(client, &unscaled, camera, self.scale_span)?
            }
            _ => Vec::new(),
        };
        drop(matches);
        for (i, map, entry) in scale_by_known_heights(unscaled, &ratios)? {
            let (meta, bytes) = map.to_message(i, &source);
            store.publish(i, &meta, bytes.len(), |buf| buf.copy_from_slice(&bytes))?;
            log.push(entry);
        }
        let path = write_jsonl(ctx.out_dir(), &format!("{}.depth.jsonl", ctx.id()), &log)?;
        tracing::info!(
            "depth of {} key frames ({source}) -> {}",
            log.len(),
            path.display()
        );
        store.finish()?;
        Ok(())
    }
}

/// A key frame's scale from its detections of objects of known height (no depth sensor):
/// the median over its whole boxes of [`KNOWN_HEIGHTS_M`] classes, with the number of
/// boxes; `None` when it has no such box.
fn known_height_scale(
    prediction: &DepthMap,
    g: &super::keyframed::Gathered,
    i: u64,
) -> anyhow::Result<Option<(f64, usize)>> {
    anyhow::ensure!(
        prediction.kind == OutputKind::RelativeDepth,
        "frame {i}: known-height scaling needs a relative_depth model, not {:?}",
        prediction.kind
    );
    let fy = g.camera.as_ref().map_or(0.0, |c| c.fy as f32);
    let detections = g.detections.get(&i).map(|d| d.detections.as_slice());
    let boxes = known_height_boxes(detections.unwrap_or_default());
    Ok(scale_from_known_heights(
        prediction,
        &boxes,
        fy,
        KNOWN_HEIGHT_BORDER_PX,
    ))
}

/// Trusted scale ratios between each unscaled key frame and the next `span` (in time),
/// from the matcher service's pixel matches back-projected through both frames' relative
/// depth: `(position a, position b, ln(s_a / s_b))`.
fn scale_ratios(
    client: &mut ClientPort,
    frames: &[Unscaled],
    camera: &CameraIntrinsics,
    span: usize,
) -> anyhow::Result<Vec<(usize, usize, f64)>> {
    let mut order: Vec<usize> = (0..frames.len()).collect();
    order.sort_by_key(|&k| frames[k].0);
    let params = RatioParams::default();
    let mut ratios = Vec::new();
    for (n, &a) in order.iter().enumerate() {
        for &b in order.iter().skip(n + 1).take(span) {
            let pixels = ask_matches(client, frames[a].0, frames[b].0)?;
            let (pa, pb): (Vec<_>, Vec<_>) = pixels
                .iter()
                .filter_map(|(xa, xb, _)| {
                    Some((
                        backproject(&frames[a].2, camera, *xa)?,
                        backproject(&frames[b].2, camera, *xb)?,
                    ))
                })
                .unzip();
            if let Some(ScaleRatio { log_ratio, .. }) = scale_ratio(&pa, &pb, &params) {
                ratios.push((a, b, log_ratio));
            }
        }
    }
    Ok(ratios)
}

/// A pixel's point in the camera frame, in the relative depth's units (`None` where the
/// depth is not positive).
fn backproject(
    map: &DepthMap,
    camera: &CameraIntrinsics,
    [x, y]: [f32; 2],
) -> Option<nalgebra::Vector3<f64>> {
    let (u, v) = (x.round(), y.round());
    if u < 0.0 || v < 0.0 {
        return None;
    }
    let z = f64::from(map.at(u as u32, v as u32)?);
    (z > 0.0 && z.is_finite()).then(|| {
        nalgebra::Vector3::new(
            (f64::from(x) - camera.cx) / camera.fx * z,
            (f64::from(y) - camera.cy) / camera.fy * z,
            z,
        )
    })
}

/// The matches of key frames `a` and `b` from the matcher service; its error ends the stage.
fn ask_matches(
    client: &mut ClientPort,
    a: u64,
    b: u64,
) -> anyhow::Result<Vec<sm_messages::PixelMatch>> {
    let context = || format!("match service (frames {a} and {b})");
    let response = client.call(&MatchRequest { a, b }).with_context(context)?;
    let meta: MatchResponse = response.meta().with_context(context)?;
    if let Some(e) = meta.error {
        anyhow::bail!("{}: {e}", context());
    }
    let values = response.blob_f32().with_context(context)?;
    matches_from_values(values, meta.matches).with_context(|| {
        format!(
            "{}: {} values for {} matches",
            context(),
            values.len(),
            meta.matches
        )
    })
}

/// Metres for every key frame from the known-height scales and the ratios between frames
/// ([`chain_scales`]): without ratios each frame keeps its own known-height scale and a
/// frame with none takes the median of the others (the model's scale drifts between
/// frames); frames joined by ratios share one scale level. No frame with a box at all is an
/// error: there is nothing to take metres from.
fn scale_by_known_heights(
    frames: Vec<Unscaled>,
    ratios: &[(usize, usize, f64)],
) -> anyhow::Result<Vec<(u64, DepthMap, serde_json::Value)>> {
    if frames.is_empty() {
        return Ok(Vec::new());
    }
    let own: Vec<Option<f64>> = frames.iter().map(|f| f.1.map(|s| s.0)).collect();
    let Some(chained) = chain_scales(&own, ratios) else {
        anyhow::bail!(
            "no key frame shows a whole object of known height ({}): no metric scale without a depth cue",
            KNOWN_HEIGHTS_M.iter().map(|(l, _)| *l).collect::<Vec<_>>().join(", ")
        );
    };
    Ok(frames
        .into_iter()
        .zip(chained)
        .map(|((i, scale, prediction), c)| {
            let s = c.scale;
            let boxes = scale.map_or(0, |s| s.1);
            let values = prediction
                .values
                .iter()
                .map(|p| (s * f64::from(*p)) as f32)
                .collect();
            let map = DepthMap {
                values,
                kind: OutputKind::Metric,
                ..prediction
            };
            let scale_from = match (c.group > 1, boxes > 0) {
                (true, _) => "chained over the key frames that see the same points",
                (false, true) => "own boxes",
                (false, false) => "median of the other key frames",
            };
            let entry = serde_json::json!({
                "index": i, "aligned": true, "cue": "known_heights", "scale": s,
                "own_scale": scale.map(|s| s.0), "boxes": boxes, "scale_from": scale_from,
                "joined_key_frames": c.group, "known_height_frames_joined": c.anchors,
            });
            (i, map, entry)
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn relative(v: f32) -> DepthMap {
        DepthMap {
            width: 2,
            height: 1,
            values: vec![v, 2.0 * v],
            kind: OutputKind::RelativeDepth,
        }
    }

    #[test]
    fn a_frame_without_a_known_height_takes_the_median_scale_of_the_others() {
        let frames = vec![
            (3, Some((2.0, 1)), relative(1.0)),
            (5, None, relative(1.0)),
            (7, Some((4.0, 2)), relative(1.0)),
            (9, Some((3.0, 1)), relative(1.0)),
        ];
        let out = scale_by_known_heights(frames, &[]).unwrap();
        let scales: Vec<(u64, f32)> = out.iter().map(|(i, m, _)| (*i, m.values[0])).collect();
        assert_eq!(scales, vec![(3, 2.0), (5, 3.0), (7, 4.0), (9, 3.0)]);
        assert!(out.iter().all(|(_, m, _)| m.kind == OutputKind::Metric));
        assert_eq!(out[1].2["scale_from"], "median of the other key frames");
    }

    #[test]
    fn no_frame_with_a_known_height_is_an_error_that_lists_the_classes() {
        let err = scale_by_known_heights(vec![(0, None, relative(1.0))], &[]).unwrap_err();
        assert_eq!(
            err.to_string(),
            "no key frame shows a whole object of known height (chair, couch, dining table, toilet, refrigerator, person): no metric scale without a depth cue"
        );
        assert!(scale_by_known_heights(Vec::new(), &[]).unwrap().is_empty());
    }
}
