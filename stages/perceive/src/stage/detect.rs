//! `detect.centernet`, `detect.nanodet`, `detect.oracle` as stages: the detector service
//! (`score`) for grounding and the sampler, then one `Detections` per final key frame.
//!
//! The run has four phases over one input loop (`StageContext::events`), none of which
//! spins:
//! 1. hold the whole frame store (until its end or `Frame::total` frames), taking key frame
//!    revisions as they come, so that their producer never blocks on a full queue;
//! 2. serve requests until every client has gone (`ServerPort::recv` blocks in the
//!    kernel), taking the key frame revisions queued meanwhile after each answer;
//! 3. read the key frames to end-of-stream (blocking);
//! 4. score the final revision's frames not scored yet (in batches of `batch`) and publish
//!    them, ascending.
//!
//! Phases 2 and 3 are sequential because `ServerPort` has no timed receive. A client that
//! keeps its connection while sending more than a queue's worth (4) of key frame revisions
//! without calling would block on the fifth until it disconnects; the sampler sends its
//! revisions after its calls, so the demo graphs never do this.

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;

use anyhow::Context;
use serde::Deserialize;
use sm_graph::NodeConfig;
use sm_messages::{Detections, KeyFrames};
use sm_runtime::{Event, Events, Held, OutputOptions, PortOptions, Stage, StageContext};
use sm_scene_format::SceneDir;

use super::artefacts::write_jsonl;
use super::held::rgb_view;
use super::service::{
    batches, final_targets, positive, DetectRequest, DetectResponse, DetectionCache,
};
use crate::detect::{load_detector, oracle_detections, DetectConfig, Detector, ORACLE_KIND};

/// Initial size of a response; responses grow on demand.
const RESPONSE_BYTES: usize = 256 * 1024;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelParams {
    pub batch: i64,
    pub score_threshold: f64,
    pub iou_threshold: f64,
    pub max_detections: i64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OracleParams {
    pub scene: PathBuf,
    pub min_pixels: i64,
}

/// `detect.centernet` / `detect.nanodet` (the kind comes from the node).
pub struct ModelDetect {
    scorer: Scorer,
}

/// `detect.oracle`.
pub struct OracleDetect {
    scorer: Scorer,
}

enum Backend {
    Model(Box<dyn Detector>),
    Oracle(Oracle),
}

struct Oracle {
    scene: SceneDir,
    labels: BTreeMap<u32, String>,
    min_pixels: usize,
}

/// What a detector stage scores frames with, and what it scored.
struct Scorer {
    kind: String,
    backend: Backend,
    vocabulary: Vec<String>,
    batch: usize,
    cache: DetectionCache,
}

impl Stage for ModelDetect {
    type Params = ModelParams;

    fn new(p: ModelParams, config: &NodeConfig) -> anyhow::Result<Self> {
        for (name, v) in [
            ("score_threshold", p.score_threshold),
            ("iou_threshold", p.iou_threshold),
        ] {
            anyhow::ensure!(
                (0.0..=1.0).contains(&v),
                "parameter {name} must lie in [0, 1], got {v}"
            );
        }
        let batch = positive("batch", p.batch)?;
        let detect = DetectConfig {
            score_threshold: p.score_threshold as f32,
            iou_threshold: p.iou_threshold as f32,
            max_detections: positive("max_detections", p.max_detections)?,
            batch_size: batch,
        };
        let kind = config.kind.clone();
        let detector =
            load_detector(&kind, detect).with_context(|| format!("loading the {kind} model"))?;
        let manifest = sm_onnx::Manifest::discover()?;
        let vocabulary = manifest
            .labels(manifest.entry(&kind)?)
            .with_context(|| format!("reading the labels of {kind}"))?;
        Ok(ModelDetect {
            scorer: Scorer {
                kind,
                backend: Backend::Model(detector),
                vocabulary,
                batch,
                cache: DetectionCache::default(),
            },
        })
    }

    fn port_options(&self) -> PortOptions {
        response_options()
    }

    fn run(&mut self, ctx: &mut StageContext) -> anyhow::Result<()> {
        run_detector(ctx, &mut self.scorer)
    }
}

impl Stage for OracleDetect {
    type Params = OracleParams;

    fn new(p: OracleParams, _config: &NodeConfig) -> anyhow::Result<Self> {
        let min_pixels = positive("min_pixels", p.min_pixels)?;
        let scene = SceneDir::open(&p.scene)
            .with_context(|| format!("opening scene {}", p.scene.display()))?;
        let objects = scene.objects()?.with_context(|| {
            format!(
                "scene {} has no gt/objects.json: detect.oracle needs a rendered scene",
                p.scene.display()
            )
        })?;
        let labels: BTreeMap<u32, String> =
            objects.iter().map(|o| (o.id, o.label.clone())).collect();
        let vocabulary: Vec<String> = labels
            .values()
            .cloned()
            .collect::<BTreeSet<_>>()
            .into_iter()
            .collect();
        tracing::warn!(
            "ORACLE detector: boxes come from the ground-truth instance masks of {} (source {ORACLE_KIND})",
            p.scene.display()
        );
        Ok(OracleDetect {
            scorer: Scorer {
                kind: ORACLE_KIND.to_string(),
                backend: Backend::Oracle(Oracle {
                    scene,
                    labels,
                    min_pixels,
                }),
                vocabulary,
                batch: 16,
                cache: DetectionCache::default(),
            },
        })
    }

    fn port_options(&self) -> PortOptions {
        response_options()
    }

    fn run(&mut self, ctx: &mut StageContext) -> anyhow::Result<()> {
        run_detector(ctx, &mut self.scorer)
    }
}

fn response_options() -> PortOptions {
    PortOptions::default().output(
        "score",
        OutputOptions {
            initial_max_len: RESPONSE_BYTES,
            ..Default::default()
        },
    )
}

impl Scorer {
    fn needs_pixels(&self) -> bool {
        matches!(self.backend, Backend::Model(_))
    }

    /// Scores the frames of `indices` that are not cached, `batch` at a time, and releases
    /// their pixels (the cache answers for them from now on).
    fn score(
        &mut self,
        frames: &mut Held,
        available: &BTreeSet<u64>,
        indices: &[u64],
    ) -> anyhow::Result<()> {
        let missing = self.cache.missing(indices);
        if let Some(i) = missing.iter().find(|i| !available.contains(i)) {
            anyhow::bail!(
                "frame {i} is not in the frame store ({} frames, {}..={})",
                available.len(),
                available.first().copied().unwrap_or(0),
                available.last().copied().unwrap_or(0)
            );
        }
        for batch in batches(&missing, self.batch) {
            let found = match &mut self.backend {
                Backend::Model(detector) => {
                    for &i in batch {
                        frames.fetch(i)?;
                    }
                    let views = batch
                        .iter()
                        .map(|&i| {
                            frames
                                .get(i)
                                .with_context(|| format!("frame {i} is no longer held"))
                                .and_then(rgb_view)
                        })
                        .collect::<anyhow::Result<Vec<_>>>()?;
                    detector.detect(&views)?
                }
                Backend::Oracle(oracle) => batch
                    .iter()
                    .map(|&i| oracle.detect(i))
                    .collect::<anyhow::Result<Vec<_>>>()?,
            };
            anyhow::ensure!(
                found.len() == batch.len(),
                "{} returned {} results for {} frames",
                self.kind,
                found.len(),
                batch.len()
            );
            for (&i, d) in batch.iter().zip(found) {
                self.cache.insert(i, d);
                frames.release(i);
            }
        }
        Ok(())
    }

    fn answer(
        &mut self,
        frames: &mut Held,
        available: &BTreeSet<u64>,
        request: &DetectRequest,
    ) -> anyhow::Result<Vec<Detections>> {
        self.score(frames, available, &request.indices)?;
        self.cache
            .collect(&request.indices, &self.kind)
            .context("a requested frame was not scored")
    }
}

impl Oracle {
    fn detect(&self, index: u64) -> anyhow::Result<Vec<sm_messages::Detection>> {
        let cam = self.scene.camera();
        let ids = self
            .scene
            .instances(index as usize)?
            .with_context(|| format!("the scene has no gt/instances/{index:06}.png"))?;
        Ok(oracle_detections(
            &ids,
            cam.width,
            cam.height,
            &self.labels,
            self.min_pixels,
        )?)
    }
}

/// Takes an event of the detector's inputs: a frame into the store (closing the store once
/// it holds all of its frames), or a key frame revision as the newest.
fn take(
    events: &mut Events,
    event: Event,
    frames: &mut Held,
    last: &mut Option<KeyFrames>,
) -> anyhow::Result<()> {
    match event {
        Event::Input {
            port: "frames",
            message,
        } => {
            if frames.insert_frame(message) {
                events.close("frames");
            }
        }
        Event::Input { message, .. } => {
            *last = Some(message.meta().context("decoding KeyFrames")?);
        }
        Event::InputEnded { .. } => {}
    }
    Ok(())
}

fn run_detector(ctx: &mut StageContext, scorer: &mut Scorer) -> anyhow::Result<()> {
    let mut events = ctx.events(&["frames", "keyframes"])?;
    let keyframes_wired = events.is_wired("keyframes");
    let mut server = ctx.server("score")?;
    let mut out = ctx.output("detections")?;
    let mut frames = ctx.held("frames");
    let mut last: Option<KeyFrames> = None;

    // 1. The whole store: until its end-of-stream, or as soon as it holds `Frame::total`
    //    frames (a source may end its stores only after other readers let go).
    while events.is_open("frames") {
        let Some(event) = events.recv()? else { break };
        take(&mut events, event, &mut frames, &mut last)?;
    }
    let available: BTreeSet<u64> = frames.arrived().collect();
    if !scorer.needs_pixels() {
        frames.release_all_but(&BTreeSet::new());
    }
    tracing::info!("{} frames in the store", available.len());

    // 2. The service, until every client has gone.
    let mut served = 0usize;
    while let Some(req) = server.recv()? {
        let result = req
            .meta::<DetectRequest>()
            .context("decoding a DetectService request")
            .and_then(|r| scorer.answer(&mut frames, &available, &r));
        match result {
            Ok(detections) => {
                served += 1;
                req.respond(&DetectResponse {
                    detections,
                    vocabulary: scorer.vocabulary.clone(),
                    error: None,
                })?;
            }
            Err(e) => {
                req.respond(&DetectResponse {
                    detections: Vec::new(),
                    vocabulary: scorer.vocabulary.clone(),
                    error: Some(format!("{e:#}")),
                })?;
                return Err(e.context("serving a DetectService request"));
            }
        }
        while let Some(event) = events.try_recv()? {
            take(&mut events, event, &mut frames, &mut last)?;
        }
    }

    // 3. The final key frame revision.
    while let Some(event) = events.recv()? {
        take(&mut events, event, &mut frames, &mut last)?;
    }
    drop(events);
    let all: Vec<u64> = available.iter().copied().collect();
    let targets = final_targets(keyframes_wired, last.as_ref(), &all);
    if keyframes_wired && last.is_none() {
        tracing::warn!("no key frames arrived: publishing no detections");
    }
    frames.release_all_but(&targets.iter().copied().collect());

    // 4. Detections of the final key frames.
    let mut published = Vec::with_capacity(targets.len());
    for batch in batches(&targets, scorer.batch) {
        scorer.score(&mut frames, &available, batch)?;
        let detections = scorer
            .cache
            .collect(batch, &scorer.kind)
            .context("a key frame was not scored")?;
        for d in detections {
            out.send(&d)?;
            published.push(serde_json::to_value(&d)?);
        }
    }
    drop(frames);
    out.close()?;
    let path = write_jsonl(
        ctx.out_dir(),
        &format!("{}.detections.jsonl", ctx.id()),
        &published,
    )?;
    tracing::info!(
        "{} requests served, {} frames scored, {} key frames published ({}) -> {}",
        served,
        scorer.cache.len(),
        published.len(),
        scorer.kind,
        path.display()
    );
    Ok(())
}
