//! The samplers as stages (`sampler.iterative`, `.uniform`, `.all`, `.exhaustive`): frames,
//! the filter's kept set and the grounding in; DETECT through the detector service; one
//! `KeyFrames` revision after the search and one per `Control::SetBudget`; and
//! `OUT/keyframes.json`.
//!
//! Frames are read once as they stream past: each frame's colour histogram is taken and the
//! pixels released, so SIMILARITY never needs the video held in shared memory. The detector
//! reads the pixels from its own frame store reader; requests only carry indices.

use std::collections::{BTreeMap, HashMap};
use std::time::Instant;

use anyhow::Context;
use serde::{Deserialize, Serialize};
use sm_graph::{NodeConfig, ParamDecl, ParamType, PortDecl, StageDescriptor};
use sm_messages::{Control, Detections, Frame, FrameSet, Grounding, KeyFrames};
use sm_messages::{DetectRequest, DetectResponse};
use sm_runtime::{ClientPort, Event, Stage, StageContext};

use crate::detect::Detector;
use crate::iterative::IterativeParams;
use crate::samplers::sampler_by_name;
use crate::session::SamplerSession;
use crate::similarity::{ColourHistogram, HistogramWindows};
use crate::SamplerError;

const INPUTS: &[PortDecl] = &[
    PortDecl::input(
        "frames",
        "Frame",
        "the video (frame store): colour histograms for the window similarity",
    ),
    PortDecl::optional(
        "kept",
        "FrameSet",
        "frames the redundancy filter kept: only these are sampled",
    ),
    PortDecl::input("grounding", "Grounding", "targets and cues to look for"),
    PortDecl::client(
        "detector",
        "DetectService",
        true,
        "DETECT of Algorithm 1 on the sampled frames",
    )
    .feedback(),
    PortDecl::optional(
        "control",
        "Control",
        "SetBudget(n): warm transition to a new frame budget",
    ),
];
const OUTPUTS: &[PortDecl] = &[PortDecl::output(
    "keyframes",
    "KeyFrames",
    "the key frame selection; each revision replaces the previous one",
)];

/// The parameters every sampler kind accepts; only `budget`'s default and lower bound
/// differ by kind (`sampler.uniform` needs at least one frame).
macro_rules! sampler_params {
    ($budget:literal, $budget_min:literal, $budget_doc:literal) => {
        &[
            ParamDecl::new(
                "iterations",
                ParamType::Int,
                Some("20"),
                "search iterations of Algorithm 1",
            )
            .min(0.0),
            ParamDecl::new(
                "batch",
                ParamType::Int,
                Some("4"),
                "select batch m: frames scored per iteration",
            )
            .min(1.0),
            ParamDecl::new(
                "scored_fraction",
                ParamType::Float,
                Some("0.0"),
                "> 0: choose m so the iterations score this fraction of the frames",
            )
            .range(0.0, 1.0),
            ParamDecl::new(
                "gamma",
                ParamType::Float,
                Some("1.5"),
                "utility threshold for selection",
            ),
            ParamDecl::new("window", ParamType::Int, Some("3"), "similarity window r").min(0.0),
            ParamDecl::new(
                "band_k",
                ParamType::Float,
                Some("2.0"),
                "band multiplier k: sigma in [1/k, r/k]",
            ),
            ParamDecl::new(
                "w_target",
                ParamType::Float,
                Some("3.0"),
                "target weight (> w_cue)",
            ),
            ParamDecl::new("w_cue", ParamType::Float, Some("1.5"), "cue weight (> 0)"),
            ParamDecl::new(
                "min_confidence",
                ParamType::Float,
                Some("0.0"),
                "detections below this confidence do not count",
            ),
            ParamDecl::new("budget", ParamType::Int, Some($budget), $budget_doc).min($budget_min),
            ParamDecl::new(
                "margin",
                ParamType::Float,
                Some("0.1"),
                "hysteresis: a candidate must beat a key frame by this much to replace it",
            )
            .min(0.0),
            ParamDecl::new(
                "nms_radius",
                ParamType::Int,
                Some("4"),
                "temporal NMS of the budgeted key frames: one within this many positions of another is redundant (0 = rank by utility, the paper's rule)",
            )
            .min(0.0),
            ParamDecl::new("seed", ParamType::Int, Some("0"), "seed of SAMPLE"),
            ParamDecl::new(
                "fps",
                ParamType::Float,
                Some("0.0"),
                "video frame rate for sampler.all (0 = from the frames' timestamps)",
            )
            .min(0.0),
            ParamDecl::new(
                "mask_selected",
                ParamType::Bool,
                Some("true"),
                "also mask frames already at S >= gamma out of P (false = the paper's rule)",
            ),
            ParamDecl::new(
                "explore",
                ParamType::Float,
                Some("0.0"),
                "exploration share of SAMPLE: (1 - e) NORMALIZE(S * N) + e uniform (0 = the paper's rule)",
            )
            .range(0.0, 1.0),
            ParamDecl::new(
                "min_gap",
                ParamType::Int,
                Some("3"),
                "smallest distance between a sampled frame and every scored one (1 = the paper's rule)",
            )
            .min(1.0),
            ParamDecl::new(
                "drop_scored_misses",
                ParamType::Bool,
                Some("false"),
                "do not select frames DETECT scored and found empty (false = the paper's rule)",
            ),
            ParamDecl::new(
                "promote_cues",
                ParamType::Bool,
                Some("true"),
                "weight the cues as targets when the grounding has no target (false = the paper's rule)",
            ),
            ParamDecl::new(
                "hist_bins",
                ParamType::Int,
                Some("8"),
                "colour histogram bins per channel for SIMILARITY",
            )
            .range(1.0, 64.0),
        ]
    };
}

pub const ITERATIVE: StageDescriptor = StageDescriptor {
    kind: "sampler.iterative",
    binary: "sm-sampler",
    doc: "Algorithm 1: sample, detect, accumulate similarity-width Gaussian kernels, keep S >= gamma within the budget",
    inputs: INPUTS,
    outputs: OUTPUTS,
    params: sampler_params!("16", 0.0, "frame budget B_t (0 = every frame at S >= gamma)"),
};

pub const UNIFORM: StageDescriptor = StageDescriptor {
    kind: "sampler.uniform",
    binary: "sm-sampler",
    doc: "Baseline: budget evenly spaced frames, no detector",
    inputs: INPUTS,
    outputs: OUTPUTS,
    params: sampler_params!("16", 1.0, "number of frames (> 0)"),
};

pub const ALL: StageDescriptor = StageDescriptor {
    kind: "sampler.all",
    binary: "sm-sampler",
    doc: "Baseline: every frame at 1 fps, no detector",
    inputs: INPUTS,
    outputs: OUTPUTS,
    params: sampler_params!("0", 0.0, "frame budget (0 = no cap)"),
};

pub const EXHAUSTIVE: StageDescriptor = StageDescriptor {
    kind: "sampler.exhaustive",
    binary: "sm-sampler",
    doc: "Retrieval baseline: detect every frame, keep S >= gamma",
    inputs: INPUTS,
    outputs: OUTPUTS,
    params: sampler_params!("0", 0.0, "frame budget (0 = every frame at S >= gamma)"),
};

pub const DESCRIPTORS: &[StageDescriptor] = &[ITERATIVE, UNIFORM, ALL, EXHAUSTIVE];

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Params {
    pub iterations: i64,
    pub batch: i64,
    pub scored_fraction: f64,
    pub gamma: f64,
    pub window: i64,
    pub band_k: f64,
    pub w_target: f64,
    pub w_cue: f64,
    pub min_confidence: f64,
    pub budget: i64,
    pub margin: f64,
    pub nms_radius: i64,
    pub seed: i64,
    pub fps: f64,
    pub mask_selected: bool,
    pub explore: f64,
    pub min_gap: i64,
    pub drop_scored_misses: bool,
    pub promote_cues: bool,
    pub hist_bins: i64,
}

fn non_negative(name: &str, v: i64) -> anyhow::Result<usize> {
    usize::try_from(v).map_err(|_| anyhow::anyhow!("parameter {name} must be >= 0, got {v}"))
}

impl Params {
    /// Algorithm 1's parameters, checked.
    pub fn iterative(&self) -> anyhow::Result<IterativeParams> {
        let p = IterativeParams {
            iterations: non_negative("iterations", self.iterations)?,
            batch: non_negative("batch", self.batch)?,
            gamma: self.gamma,
            window: non_negative("window", self.window)?,
            band_k: self.band_k,
            w_target: self.w_target,
            w_cue: self.w_cue,
            min_confidence: self.min_confidence,
            seed: self.seed as u64,
            mask_selected: self.mask_selected,
            explore: self.explore,
            min_gap: non_negative("min_gap", self.min_gap)?,
            drop_scored_misses: self.drop_scored_misses,
            promote_cues: self.promote_cues,
        };
        p.validate()?;
        anyhow::ensure!(
            self.scored_fraction.is_finite() && (0.0..=1.0).contains(&self.scored_fraction),
            "parameter scored_fraction must be in [0, 1], got {}",
            self.scored_fraction
        );
        anyhow::ensure!(
            self.margin.is_finite() && self.margin >= 0.0,
            "parameter margin must be >= 0, got {}",
            self.margin
        );
        anyhow::ensure!(
            self.fps.is_finite() && self.fps >= 0.0,
            "parameter fps must be >= 0, got {}",
            self.fps
        );
        anyhow::ensure!(
            (1..=64).contains(&self.hist_bins),
            "parameter hist_bins must be in 1..=64, got {}",
            self.hist_bins
        );
        Ok(p)
    }
}

/// DETECT through the detector service: positions of the sampled video are mapped to frame
/// indices for the request and back for the answer.
pub struct ServiceDetector<'a> {
    client: &'a mut ClientPort,
    index_of: &'a [u64],
    position_of: HashMap<u64, usize>,
    source: String,
    /// Requests sent.
    pub calls: usize,
}

impl<'a> ServiceDetector<'a> {
    pub fn new(client: &'a mut ClientPort, index_of: &'a [u64]) -> Self {
        let position_of = index_of.iter().enumerate().map(|(p, &i)| (i, p)).collect();
        Self {
            client,
            index_of,
            position_of,
            source: "detect".into(),
            calls: 0,
        }
    }
}

/// Maps a detector's answer (frame indices) back onto positions.
pub fn detections_to_positions(
    detections: Vec<Detections>,
    position_of: &HashMap<u64, usize>,
) -> Result<Vec<Detections>, SamplerError> {
    detections
        .into_iter()
        .map(|mut d| {
            let p = position_of.get(&d.index).ok_or_else(|| {
                SamplerError::Detector(format!(
                    "the detector answered frame {}, which was not asked for",
                    d.index
                ))
            })?;
            d.index = *p as u64;
            Ok(d)
        })
        .collect()
}

impl Detector for ServiceDetector<'_> {
    fn detect(&mut self, positions: &[usize]) -> Result<Vec<Detections>, SamplerError> {
        let len = self.index_of.len();
        let indices = positions
            .iter()
            .map(|&p| {
                self.index_of
                    .get(p)
                    .copied()
                    .ok_or(SamplerError::FrameOutOfRange { position: p, len })
            })
            .collect::<Result<Vec<u64>, _>>()?;
        self.calls += 1;
        let resp = self
            .client
            .call(&DetectRequest {
                indices: indices.clone(),
            })
            .map_err(|e| SamplerError::Detector(format!("calling the detector service: {e}")))?;
        let r: DetectResponse = resp
            .meta()
            .map_err(|e| SamplerError::Detector(format!("bad detector response: {e}")))?;
        if let Some(e) = r.error {
            return Err(SamplerError::Detector(format!("the detector failed: {e}")));
        }
        if r.detections.len() != indices.len() {
            return Err(SamplerError::Detector(format!(
                "the detector answered {} frames for {} asked",
                r.detections.len(),
                indices.len()
            )));
        }
        if let Some(d) = r.detections.first() {
            self.source = d.source.clone();
        }
        detections_to_positions(r.detections, &self.position_of)
    }
    fn source(&self) -> &str {
        &self.source
    }
}

/// Frame rate from capture timestamps: the median spacing of consecutive frames.
pub fn fps_from_timestamps(timestamps_ns: &[u64]) -> Option<f64> {
    let mut d: Vec<u64> = timestamps_ns
        .windows(2)
        .filter_map(|w| w[1].checked_sub(w[0]))
        .filter(|&d| d > 0)
        .collect();
    if d.is_empty() {
        return None;
    }
    d.sort_unstable();
    Some(1e9 / d[d.len() / 2] as f64)
}

/// The positions the sampler works on: the kept frames that streamed past (ascending), or
/// every frame without a filter.
pub fn sampled_indices(streamed: &[u64], kept: Option<&FrameSet>) -> Vec<u64> {
    let mut v: Vec<u64> = match kept {
        Some(set) => set
            .indices
            .iter()
            .copied()
            .filter(|i| streamed.binary_search(i).is_ok())
            .collect(),
        None => streamed.to_vec(),
    };
    v.sort_unstable();
    v.dedup();
    v
}

/// `OUT/keyframes.json`.
#[derive(Debug, Serialize)]
pub struct KeyFramesReport<'a> {
    pub kind: &'a str,
    pub detector: String,
    /// Frames that streamed in.
    pub frames: usize,
    /// Frames the sampler chose from (after the filter).
    pub positions: usize,
    pub filtered: bool,
    pub grounding: &'a Grounding,
    /// Every frame at `S ≥ γ` (before the budget), frame indices.
    pub selected: Vec<u64>,
    /// Frames DETECT ran on, frame indices.
    pub scored: Vec<u64>,
    pub scored_fraction: f64,
    pub detector_ms: f64,
    pub detector_calls: usize,
    pub batch: usize,
    pub fps: f64,
    pub search_ms: f64,
    /// Every published revision, in order.
    pub revisions: &'a [KeyFrames],
}

/// A sampler stage.
pub struct SamplerStage {
    kind: String,
    params: IterativeParams,
    scored_fraction: f64,
    budget: usize,
    margin: f64,
    nms_radius: usize,
    fps: f64,
    hist_bins: usize,
}

impl Stage for SamplerStage {
    type Params = Params;

    fn new(p: Params, config: &NodeConfig) -> anyhow::Result<Self> {
        let params = p.iterative()?;
        let budget = non_negative("budget", p.budget)?;
        anyhow::ensure!(
            !(config.kind == UNIFORM.kind && budget == 0),
            "sampler.uniform needs budget > 0"
        );
        // Fails early on an unknown kind.
        sampler_by_name(&config.kind, &params, budget.max(1), 1.0)?;
        Ok(SamplerStage {
            kind: config.kind.clone(),
            params,
            scored_fraction: p.scored_fraction,
            budget,
            margin: p.margin,
            nms_radius: non_negative("nms_radius", p.nms_radius)?,
            fps: p.fps,
            hist_bins: p.hist_bins as usize,
        })
    }

    fn run(&mut self, ctx: &mut StageContext) -> anyhow::Result<()> {
        let mut control = ctx.optional_input("control")?;
        let mut client = ctx.client("detector")?;
        let mut out = ctx.output("keyframes")?;

        // SIMILARITY's histograms, taken as the frames stream past (each frame is let go of
        // as soon as its histogram is taken); the filter's frame set and the grounding,
        // whenever they come.
        let mut events = ctx.events(&["frames", "kept", "grounding"])?;
        let kept_wired = events.is_wired("kept");
        let mut histograms: BTreeMap<u64, ColourHistogram> = BTreeMap::new();
        let mut timestamps = Vec::new();
        let mut kept: Option<FrameSet> = None;
        let mut grounding: Option<Grounding> = None;
        while let Some(event) = events.recv()? {
            let (port, m) = match event {
                Event::Input { port, message } => (port, message),
                // Said as soon as it is known: the producer's failure is the reason.
                Event::InputEnded { port: "grounding" } if grounding.is_none() => {
                    anyhow::bail!("no Grounding arrived on input `grounding`")
                }
                Event::InputEnded { port: "kept" } if kept.is_none() => {
                    anyhow::bail!("no FrameSet arrived on input `kept`")
                }
                Event::InputEnded { .. } => continue,
            };
            match port {
                "frames" => {
                    let meta: Frame = m.meta().context("bad Frame header")?;
                    let i = meta.index;
                    let h = ColourHistogram::from_rgb(
                        meta.width,
                        meta.height,
                        m.blob(),
                        self.hist_bins,
                    )
                    .with_context(|| format!("frame {i}"))?;
                    histograms.insert(i, h);
                    timestamps.push((i, meta.timestamp_ns));
                }
                "kept" => kept = Some(m.meta().context("bad FrameSet message")?),
                _ => grounding = Some(m.meta().context("bad Grounding message")?),
            }
        }
        // Inputs are let go as soon as they are done with: closing an output waits for its
        // consumers to let go, and the detector (a consumer of `keyframes`) only ends once
        // every client has disconnected.
        drop(events);
        let streamed: Vec<u64> = histograms.keys().copied().collect();
        anyhow::ensure!(!streamed.is_empty(), "no frames arrived on input `frames`");
        anyhow::ensure!(
            !kept_wired || kept.is_some(),
            "no FrameSet arrived on input `kept`"
        );
        let grounding = grounding.context("no Grounding arrived on input `grounding`")?;

        let index_of = sampled_indices(&streamed, kept.as_ref());
        anyhow::ensure!(!index_of.is_empty(), "the filter kept none of the frames");
        let len = index_of.len();
        timestamps.sort_unstable();
        let ts: Vec<u64> = timestamps.iter().map(|t| t.1).collect();
        let fps = if self.fps > 0.0 {
            self.fps
        } else {
            fps_from_timestamps(&ts).unwrap_or(1.0)
        };
        // sampler.all steps through positions: after the filter a second of video spans
        // fewer positions.
        let fps_in_positions = fps * len as f64 / streamed.len() as f64;
        let mut params = self.params.clone();
        if self.scored_fraction > 0.0 {
            params.batch =
                IterativeParams::batch_for_fraction(len, params.iterations, self.scored_fraction);
        }
        let sampler = sampler_by_name(&self.kind, &params, self.budget, fps_in_positions)?;
        let budget = if self.budget == 0 { len } else { self.budget };
        let mut session =
            SamplerSession::new(sampler, budget, self.margin).with_nms_radius(self.nms_radius);
        let mut sim = HistogramWindows(
            index_of
                .iter()
                .filter_map(|i| histograms.remove(i))
                .collect(),
        );

        let search = Instant::now();
        let mut detector = ServiceDetector::new(&mut client, &index_of);
        let first = session.select(
            len,
            &grounding,
            &mut detector,
            &mut sim,
            Some(index_of.clone()),
        )?;
        let search_ms = search.elapsed().as_secs_f64() * 1e3;
        let detector_source = detector.source().to_string();
        let detector_calls = detector.calls;
        drop(client);
        let selection = session
            .last_selection()
            .cloned()
            .context("the sampler produced no selection")?;
        let map = |ps: &[usize]| -> Vec<u64> { ps.iter().map(|&p| index_of[p]).collect() };
        let mut revisions = vec![first];
        let write = |revisions: &[KeyFrames]| -> anyhow::Result<()> {
            let report = KeyFramesReport {
                kind: &self.kind,
                detector: detector_source.clone(),
                frames: streamed.len(),
                positions: len,
                filtered: kept.is_some(),
                grounding: &grounding,
                selected: map(&selection.selected),
                scored: map(&selection.scored),
                scored_fraction: selection.scored.len() as f64 / len as f64,
                detector_ms: selection.detector_ms,
                detector_calls,
                batch: params.batch,
                fps,
                search_ms,
                revisions,
            };
            let path = ctx.out_dir().join("keyframes.json");
            std::fs::write(&path, serde_json::to_vec_pretty(&report)?)
                .with_context(|| format!("writing {}", path.display()))
        };
        write(&revisions)?;
        tracing::info!(
            "{}: {} key frames of {len} (scored {}, {:.1} ms in the detector)",
            self.kind,
            revisions[0].indices.len(),
            selection.scored.len(),
            selection.detector_ms
        );
        out.send(&revisions[0])?;

        if let Some(c) = control.as_mut() {
            while let Some(m) = c.recv()? {
                match m.meta::<Control>().context("bad Control message")? {
                    Control::SetBudget(n) => {
                        let n = usize::try_from(n).unwrap_or(usize::MAX);
                        let kf = session.set_budget(n);
                        tracing::info!("budget {n}: {} key frames", kf.indices.len());
                        out.send(&kf)?;
                        revisions.push(kf);
                        write(&revisions)?;
                    }
                    Control::EndOfStream => break,
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sm_messages::Detection;

    fn defaults(d: &StageDescriptor) -> serde_json::Value {
        sm_graph::default_params(d).expect("descriptor defaults")
    }

    #[test]
    fn descriptor_defaults_are_algorithm_1_defaults() {
        for d in DESCRIPTORS {
            let p: Params = serde_json::from_value(defaults(d)).unwrap();
            assert_eq!(
                p.iterative().unwrap(),
                IterativeParams::default(),
                "{}",
                d.kind
            );
            assert_eq!(p.hist_bins, 8);
        }
        let it: Params = serde_json::from_value(defaults(&ITERATIVE)).unwrap();
        assert_eq!(it.budget, 16);
        // The budgeted key frames use the NMS radius the benchmark chose.
        assert_eq!(it.nms_radius as usize, crate::eval::DEFAULT_NMS_RADIUS);
        let all: Params = serde_json::from_value(defaults(&ALL)).unwrap();
        assert_eq!(all.budget, 0);
    }

    #[test]
    fn bad_params_are_rejected() {
        let mut v = defaults(&ITERATIVE);
        v["w_cue"] = serde_json::json!(5.0);
        let p: Params = serde_json::from_value(v).unwrap();
        assert!(p.iterative().is_err());
        let mut v = defaults(&ITERATIVE);
        v["hist_bins"] = serde_json::json!(0);
        let p: Params = serde_json::from_value(v).unwrap();
        assert!(p.iterative().unwrap_err().to_string().contains("hist_bins"));
    }

    #[test]
    fn fps_is_the_median_frame_spacing() {
        let ts: Vec<u64> = (0..10).map(|i| i * 100_000_000).collect();
        assert!((fps_from_timestamps(&ts).unwrap() - 10.0).abs() < 1e-9);
        // One dropped frame does not move the median.
        let gap = [0, 100_000_000, 300_000_000, 400_000_000, 500_000_000];
        assert!((fps_from_timestamps(&gap).unwrap() - 10.0).abs() < 1e-9);
        assert_eq!(fps_from_timestamps(&[5]), None);
    }

    #[test]
    fn kept_frames_restrict_and_order_positions() {
        let streamed = [0, 2, 4, 6, 8];
        assert_eq!(sampled_indices(&streamed, None), vec![0, 2, 4, 6, 8]);
        let kept = FrameSet {
            indices: vec![8, 2, 3, 2],
            total: 5,
        };
        // 3 never streamed; duplicates and order are normalised.
        assert_eq!(sampled_indices(&streamed, Some(&kept)), vec![2, 8]);
    }

    #[test]
    fn answers_map_back_to_positions() {
        let position_of: HashMap<u64, usize> = [(10, 0), (14, 1), (20, 2)].into_iter().collect();
        let d = |index| Detections {
            index,
            detections: vec![Detection {
                bbox: [0.0; 4],
                label: "chair".into(),
                score: 0.9,
            }],
            source: "detect.oracle".into(),
        };
        let back = detections_to_positions(vec![d(20), d(10)], &position_of).unwrap();
        assert_eq!(back.iter().map(|d| d.index).collect::<Vec<_>>(), vec![2, 0]);
        assert!(detections_to_positions(vec![d(11)], &position_of).is_err());
    }
}
