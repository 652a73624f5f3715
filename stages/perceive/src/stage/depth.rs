//! `depth.model` as a stage: monocular depth of the final key frames, scale-aligned per
//! frame to the metric cue when one is wired, published as a frame store keyed by frame
//! index (so consumers read it exactly like the sensor's depth).
//!
//! No depth weights ship with the project: the stage fails at start with the name of the
//! manifest entry it needs until the user adds their export.

use anyhow::Context;
use serde::Deserialize;
use sm_graph::NodeConfig;
use sm_onnx::Manifest;
use sm_runtime::{OutputOptions, PortOptions, Stage, StageContext};

use super::artefacts::write_jsonl;
use super::held::{depth_map, rgb_view};
use super::keyframed::gather;
use super::service::{batches, positive};
use crate::depth::{align_depth, DepthModel, MetricCue, OutputKind};

/// Initial size of one depth message (640x480 f32 + meta); grows on demand.
const DEPTH_BYTES: usize = 640 * 480 * 4 + 4096;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DepthParams {
    pub model: String,
    pub batch: i64,
    pub max_frames: i64,
}

pub struct DepthStage {
    model: DepthModel,
    name: String,
    batch: usize,
    capacity: usize,
}

impl Stage for DepthStage {
    type Params = DepthParams;

    fn new(p: DepthParams, _config: &NodeConfig) -> anyhow::Result<Self> {
        let batch = positive("batch", p.batch)?;
        let capacity = positive("max_frames", p.max_frames)?;
        let manifest = Manifest::discover()?;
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
        let mut g = gather(ctx, Some("depth"))?;
        anyhow::ensure!(
            g.targets.len() <= self.capacity,
            "{} key frames exceed the output store's capacity (parameter max_frames = {})",
            g.targets.len(),
            self.capacity
        );
        let source = format!("model:{}", self.name);
        let mut log = Vec::with_capacity(g.targets.len());
        for batch in batches(&g.targets, self.batch) {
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
        drop(g);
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
