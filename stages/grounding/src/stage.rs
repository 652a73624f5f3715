//! `grounding.lexical` and `grounding.vlm` as stages: the question (and, when wired, the
//! detector and the video) in, one `Grounding` out, and `OUT/grounding.json`.
//!
//! Both ask the detector service for its vocabulary first (an empty request), so the labels
//! they produce are exactly what the graph's detector reports: COCO-80 for CenterNet, the
//! scene's own categories for `detect.oracle`. Without a detector the vocabulary is
//! `models/coco80_labels.txt`.

use std::time::{Duration, Instant};

use anyhow::Context;
use serde::{Deserialize, Serialize};
use sm_graph::{NodeConfig, ParamDecl, ParamType, PortDecl, StageDescriptor};
use sm_messages::{Detections, Frame, Grounding, Query};
use sm_openai::{ChatClient, ChatConfig};
use sm_runtime::{ClientPort, Event, Held, Stage, StageContext};

use crate::{
    read_labels, sample_positions, vlm_grounding, vlm_prompt, LabelMapper, LabelMatch,
    LexicalGrounder, LexicalParams, MiniLm, QuestionKind, SYNONYM_PRIOR,
};

const INPUTS: &[PortDecl] = &[
    PortDecl::input("query", "Query", "the question"),
    PortDecl::optional(
        "frames",
        "Frame",
        "the video (frame store): a few random frames are scored for cue objects",
    ),
    PortDecl::client(
        "detector",
        "DetectService",
        false,
        "the detector: its vocabulary, and detections of the sampled frames",
    )
    .feedback(),
];
const OUTPUTS: &[PortDecl] = &[PortDecl::output(
    "grounding",
    "Grounding",
    "ranked targets and weighted cues in the detector's vocabulary",
)];

pub const LEXICAL: StageDescriptor = StageDescriptor {
    kind: "grounding.lexical",
    binary: "sm-grounding",
    doc: "Question templates + MiniLM embeddings map object words onto the detector vocabulary; cues from a few sampled frames",
    inputs: INPUTS,
    outputs: OUTPUTS,
    params: &[
        ParamDecl::new("sample_frames", ParamType::Int, Some("4"), "random frames scored by the detector for cue objects").min(0.0),
        ParamDecl::new("seed", ParamType::Int, Some("0"), "seed of the frame sample"),
        ParamDecl::new("min_template_score", ParamType::Float, Some("0.55"), "label score a template's object phrase needs to become a target"),
        ParamDecl::new("min_free_form_score", ParamType::Float, Some("0.55"), "label score a free-form phrase needs"),
        ParamDecl::new("max_cues", ParamType::Int, Some("6"), "at most this many cues").min(0.0),
        ParamDecl::new("min_cue_relevance", ParamType::Float, Some("0.15"), "cues less relevant than this are dropped"),
        ParamDecl::new("cue_scale", ParamType::Float, Some("0.7"), "cue weight = cue_scale x relevance (below every target weight)"),
        ParamDecl::new("min_detection_score", ParamType::Float, Some("0.3"), "detections in the sampled frames below this are ignored"),
    ],
};

pub const VLM: StageDescriptor = StageDescriptor {
    kind: "grounding.vlm",
    binary: "sm-grounding",
    doc: "An OpenAI-compatible VLM lists targets and cues from the question and a sampled frame; names mapped onto the detector vocabulary",
    inputs: INPUTS,
    outputs: OUTPUTS,
    params: &[
        ParamDecl::new("base_url", ParamType::String, Some("\"http://127.0.0.1:8080\""), "endpoint (http only)"),
        ParamDecl::new("model", ParamType::String, Some("\"default\""), "model name sent in the request"),
        ParamDecl::new("api_key_env", ParamType::String, Some("\"OPENAI_API_KEY\""), "environment variable holding the API key (unset = none)"),
        ParamDecl::new("timeout_s", ParamType::Float, Some("120.0"), "whole-request timeout"),
        ParamDecl::new("retries", ParamType::Int, Some("2"), "extra attempts after the first").min(0.0),
        ParamDecl::new("max_tokens", ParamType::Int, Some("256"), "reply length limit").min(1.0),
        ParamDecl::new("send_frame", ParamType::Bool, Some("true"), "attach one randomly sampled frame (PNG) to the prompt"),
        ParamDecl::new("seed", ParamType::Int, Some("0"), "seed of the frame sample"),
        ParamDecl::new("min_score", ParamType::Float, Some("0.5"), "label score a named object needs to be kept"),
    ],
};

pub const DESCRIPTORS: &[StageDescriptor] = &[LEXICAL, VLM];

pub use sm_messages::{DetectRequest, DetectResponse};

/// Calls the detector service and decodes its answer.
pub fn detect(client: &mut ClientPort, indices: &[u64]) -> anyhow::Result<DetectResponse> {
    let resp = client
        .call(&DetectRequest {
            indices: indices.to_vec(),
        })
        .context("calling the detector service")?;
    let r: DetectResponse = resp
        .meta()
        .context("the detector's response is not {detections, vocabulary}")?;
    if let Some(e) = &r.error {
        anyhow::bail!("the detector failed: {e}");
    }
    anyhow::ensure!(
        r.detections.len() == indices.len(),
        "the detector answered {} frames for {} asked",
        r.detections.len(),
        indices.len()
    );
    Ok(r)
}

/// Where the vocabulary came from, for `grounding.json`.
#[derive(Debug, Clone, Serialize)]
pub struct VocabularyInfo {
    pub source: String,
    pub size: usize,
}

/// The vocabulary of the graph's detector, or COCO-80 from the models folder without one.
fn vocabulary(detector: Option<&mut ClientPort>) -> anyhow::Result<(Vec<String>, VocabularyInfo)> {
    if let Some(client) = detector {
        let r = detect(client, &[])?;
        anyhow::ensure!(
            !r.vocabulary.is_empty(),
            "the detector service returned an empty vocabulary"
        );
        let info = VocabularyInfo {
            source: "detector".into(),
            size: r.vocabulary.len(),
        };
        return Ok((r.vocabulary, info));
    }
    let path = MiniLm::models_dir()?.join("coco80_labels.txt");
    let labels = read_labels(&path)?;
    let info = VocabularyInfo {
        source: path.display().to_string(),
        size: labels.len(),
    };
    Ok((labels, info))
}

/// What grounding reads: the question, and the frames' indices.
struct Inputs {
    query: Query,
    /// Every frame index of the store, in arrival order.
    indices: Vec<u64>,
    /// The frames themselves when asked to hold them (else each is let go of at once: a
    /// frame-store reader that keeps frames it does not need holds the producer up).
    held: Held,
}

/// Reads `frames` (when wired) and `query` together until both ended.
fn read_inputs(ctx: &mut StageContext, hold: bool) -> anyhow::Result<Inputs> {
    let mut events = ctx.events(&["frames", "query"])?;
    let mut query = None;
    let mut indices = Vec::new();
    let mut held = ctx.held("frames");
    while let Some(event) = events.recv()? {
        match event {
            Event::Input {
                port: "query",
                message,
            } => query = Some(message.meta::<Query>().context("bad Query message")?),
            Event::Input { message, .. } => {
                let frame: Frame = message.meta().context("bad Frame header")?;
                indices.push(frame.index);
                if hold {
                    held.insert(message);
                }
            }
            Event::InputEnded { port: "query" } if query.is_none() => {
                anyhow::bail!("no question arrived on input `query`")
            }
            Event::InputEnded { .. } => {}
        }
    }
    Ok(Inputs {
        query: query.context("no question arrived on input `query`")?,
        indices,
        held,
    })
}

/// `n` frame indices drawn at random (seeded) from `indices`.
pub fn sample_indices(indices: &[u64], n: usize, seed: u64) -> Vec<u64> {
    sample_positions(indices.len(), n, seed)
        .into_iter()
        .map(|p| indices[p])
        .collect()
}

/// `OUT/grounding.json`.
#[derive(Debug, Serialize)]
pub struct GroundingReport {
    pub kind: &'static str,
    pub question: String,
    pub question_kind: Option<QuestionKind>,
    pub targets: Vec<sm_messages::WeightedLabel>,
    pub cues: Vec<sm_messages::WeightedLabel>,
    pub matches: Vec<LabelMatch>,
    pub unmapped: Vec<String>,
    pub vocabulary: VocabularyInfo,
    /// Frames the detector scored for cues (or the frame shown to the VLM).
    pub sampled_indices: Vec<u64>,
    /// Stage kind of the detector that scored them.
    pub detector: Option<String>,
    /// The VLM's raw reply (`grounding.vlm`).
    pub reply: Option<String>,
    pub ms: f64,
}

fn publish(ctx: &mut StageContext, report: &GroundingReport) -> anyhow::Result<()> {
    let path = ctx.out_dir().join("grounding.json");
    std::fs::write(&path, serde_json::to_vec_pretty(report)?)
        .with_context(|| format!("writing {}", path.display()))?;
    let labels = |l: &[sm_messages::WeightedLabel]| {
        l.iter()
            .map(|w| w.label.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    };
    tracing::info!(
        "targets [{}], cues [{}] ({:.0} ms)",
        labels(&report.targets),
        labels(&report.cues),
        report.ms
    );
    let mut out = ctx.output("grounding")?;
    out.send(&Grounding {
        targets: report.targets.clone(),
        cues: report.cues.clone(),
    })?;
    Ok(())
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LexicalStageParams {
    pub sample_frames: i64,
    pub seed: i64,
    pub min_template_score: f64,
    pub min_free_form_score: f64,
    pub max_cues: i64,
    pub min_cue_relevance: f64,
    pub cue_scale: f64,
    pub min_detection_score: f64,
}

impl LexicalStageParams {
    pub fn lexical_params(&self) -> anyhow::Result<LexicalParams> {
        anyhow::ensure!(
            self.max_cues >= 0,
            "parameter max_cues must be >= 0, got {}",
            self.max_cues
        );
        for (name, v) in [
            ("min_template_score", self.min_template_score),
            ("min_free_form_score", self.min_free_form_score),
            ("min_cue_relevance", self.min_cue_relevance),
            ("cue_scale", self.cue_scale),
            ("min_detection_score", self.min_detection_score),
        ] {
            anyhow::ensure!(v.is_finite(), "parameter {name} must be finite, got {v}");
        }
        Ok(LexicalParams {
            min_template_score: self.min_template_score,
            min_free_form_score: self.min_free_form_score,
            max_cues: self.max_cues as usize,
            min_cue_relevance: self.min_cue_relevance,
            cue_scale: self.cue_scale,
            min_detection_score: self.min_detection_score as f32,
        })
    }
}

/// `grounding.lexical`.
pub struct Lexical {
    params: LexicalParams,
    sample_frames: usize,
    seed: u64,
    embedder: Option<MiniLm>,
}

impl Stage for Lexical {
    type Params = LexicalStageParams;

    fn new(p: LexicalStageParams, _config: &NodeConfig) -> anyhow::Result<Self> {
        anyhow::ensure!(
            p.sample_frames >= 0,
            "parameter sample_frames must be >= 0, got {}",
            p.sample_frames
        );
        Ok(Lexical {
            params: p.lexical_params()?,
            sample_frames: p.sample_frames as usize,
            seed: p.seed as u64,
            embedder: Some(MiniLm::load().context("loading the MiniLM text encoder")?),
        })
    }

    fn run(&mut self, ctx: &mut StageContext) -> anyhow::Result<()> {
        let start = Instant::now();
        let Inputs { query, indices, .. } = read_inputs(ctx, false)?;
        let mut detector = if ctx.has_input("detector") {
            Some(ctx.client("detector")?)
        } else {
            None
        };
        let (labels, vocab) = vocabulary(detector.as_mut())?;
        let mut sampled_indices = Vec::new();
        let mut sampled: Vec<Detections> = Vec::new();
        if let Some(client) = detector.as_mut() {
            sampled_indices = sample_indices(&indices, self.sample_frames, self.seed);
            if !sampled_indices.is_empty() {
                sampled = detect(client, &sampled_indices)?.detections;
            }
        }
        // Disconnect before publishing: the detector ends only once every client has gone,
        // and closing `grounding` waits for consumers that may wait on the detector.
        drop(detector);
        let embedder = self
            .embedder
            .take()
            .context("grounding.lexical runs once per process")?;
        let mapper = LabelMapper::new(embedder, labels, SYNONYM_PRIOR)?;
        let mut grounder = LexicalGrounder::new(mapper, self.params.clone());
        let result = grounder.ground(&query.text, &sampled)?;
        let report = GroundingReport {
            kind: LEXICAL.kind,
            question: query.text.clone(),
            question_kind: Some(result.kind),
            targets: result.grounding.targets,
            cues: result.grounding.cues,
            matches: result.matches,
            unmapped: result.unmapped,
            vocabulary: vocab,
            sampled_indices,
            detector: sampled.first().map(|d| d.source.clone()),
            reply: None,
            ms: start.elapsed().as_secs_f64() * 1e3,
        };
        publish(ctx, &report)
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VlmStageParams {
    pub base_url: String,
    pub model: String,
    pub api_key_env: String,
    pub timeout_s: f64,
    pub retries: i64,
    pub max_tokens: i64,
    pub send_frame: bool,
    pub seed: i64,
    pub min_score: f64,
}

/// `grounding.vlm`.
pub struct Vlm {
    client: ChatClient,
    send_frame: bool,
    seed: u64,
    min_score: f64,
    embedder: Option<MiniLm>,
}

impl Stage for Vlm {
    type Params = VlmStageParams;

    fn new(p: VlmStageParams, _config: &NodeConfig) -> anyhow::Result<Self> {
        anyhow::ensure!(
            p.timeout_s.is_finite() && p.timeout_s > 0.0,
            "parameter timeout_s must be > 0"
        );
        anyhow::ensure!(p.retries >= 0, "parameter retries must be >= 0");
        anyhow::ensure!(p.max_tokens > 0, "parameter max_tokens must be > 0");
        let config = ChatConfig {
            base_url: p.base_url,
            model: p.model,
            api_key: std::env::var(&p.api_key_env).ok().filter(|k| !k.is_empty()),
            timeout: Duration::from_secs_f64(p.timeout_s),
            retries: p.retries as u32,
            max_tokens: p.max_tokens as u32,
            ..ChatConfig::default()
        };
        Ok(Vlm {
            client: ChatClient::new(config),
            send_frame: p.send_frame,
            seed: p.seed as u64,
            min_score: p.min_score,
            embedder: Some(MiniLm::load().context("loading the MiniLM text encoder")?),
        })
    }

    fn run(&mut self, ctx: &mut StageContext) -> anyhow::Result<()> {
        let start = Instant::now();
        let mut png = None;
        let mut sampled_indices = Vec::new();
        let Inputs {
            query,
            indices,
            mut held,
        } = read_inputs(ctx, self.send_frame)?;
        if self.send_frame {
            sampled_indices = sample_indices(&indices, 1, self.seed);
            let first = match sampled_indices.first() {
                Some(&i) => held.fetch(i)?,
                None => None,
            };
            if let Some(m) = first {
                let meta: Frame = m.meta().context("bad Frame header")?;
                png = Some(
                    encode_png(meta.width, meta.height, m.blob())
                        .with_context(|| format!("encoding frame {}", meta.index))?,
                );
            }
        }
        drop(held);
        let mut detector = if ctx.has_input("detector") {
            Some(ctx.client("detector")?)
        } else {
            None
        };
        let (labels, vocab) = vocabulary(detector.as_mut())?;
        drop(detector);
        let prompt = vlm_prompt(&query.text, &labels, usize::from(png.is_some()));
        let reply = self
            .client
            .chat(&prompt, png.as_deref())
            .context("grounding.vlm: the VLM endpoint failed")?;
        let embedder = self
            .embedder
            .take()
            .context("grounding.vlm runs once per process")?;
        let mut mapper = LabelMapper::new(embedder, labels, SYNONYM_PRIOR)?;
        let grounding = vlm_grounding(&reply, &mut mapper, self.min_score)
            .context("grounding.vlm: the VLM's reply")?;
        let report = GroundingReport {
            kind: VLM.kind,
            question: query.text.clone(),
            question_kind: None,
            targets: grounding.targets,
            cues: grounding.cues,
            matches: Vec::new(),
            unmapped: Vec::new(),
            vocabulary: vocab,
            sampled_indices,
            detector: None,
            reply: Some(reply),
            ms: start.elapsed().as_secs_f64() * 1e3,
        };
        publish(ctx, &report)
    }
}

/// RGB8 pixels as PNG bytes.
pub fn encode_png(width: u32, height: u32, rgb: &[u8]) -> anyhow::Result<Vec<u8>> {
    let n = width as usize * height as usize * 3;
    anyhow::ensure!(
        n > 0 && rgb.len() >= n,
        "frame {width}x{height} has {} bytes of RGB8",
        rgb.len()
    );
    let img = image::RgbImage::from_raw(width, height, rgb[..n].to_vec())
        .context("frame buffer does not match its size")?;
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png)?;
    Ok(out.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn defaults(d: &StageDescriptor) -> serde_json::Value {
        sm_graph::default_params(d).expect("descriptor defaults")
    }

    #[test]
    fn lexical_defaults_are_the_library_defaults() {
        let p: LexicalStageParams = serde_json::from_value(defaults(&LEXICAL)).unwrap();
        assert_eq!(p.lexical_params().unwrap(), LexicalParams::default());
        assert_eq!(p.sample_frames, 4);
    }

    #[test]
    fn vlm_defaults_decode() {
        let p: VlmStageParams = serde_json::from_value(defaults(&VLM)).unwrap();
        assert!(p.send_frame);
        assert_eq!(p.max_tokens, 256);
    }

    #[test]
    fn sampled_indices_come_from_the_stream() {
        let indices: Vec<u64> = (0..50).map(|i| 10 + 3 * i).collect();
        let s = sample_indices(&indices, 4, 3);
        assert_eq!(s.len(), 4);
        assert!(s.iter().all(|i| indices.contains(i)));
        assert!(s.windows(2).all(|w| w[0] < w[1]));
        assert!(sample_indices(&[], 4, 3).is_empty());
    }

    #[test]
    fn detector_response_decodes_with_defaults() {
        let r: DetectResponse = serde_json::from_str(r#"{"vocabulary":["sofa","table"]}"#).unwrap();
        assert!(r.detections.is_empty());
        assert_eq!(r.vocabulary, vec!["sofa", "table"]);
    }

    #[test]
    fn png_round_trips() {
        let rgb: Vec<u8> = (0..4 * 3 * 3).map(|v| v as u8).collect();
        let png = encode_png(4, 3, &rgb).unwrap();
        let back = image::load_from_memory(&png).unwrap().to_rgb8();
        assert_eq!(back.as_raw(), &rgb);
        assert!(encode_png(4, 3, &rgb[..10]).is_err());
    }
}
