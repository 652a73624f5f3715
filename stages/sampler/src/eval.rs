//! Sampler evaluation against rendered ground truth (Appendix C, Tables 7 and 8) and the
//! `bench sampler` report.

use std::collections::{BTreeMap, BTreeSet};

use serde::Serialize;
use sm_messages::Grounding;

use crate::budget::KeyFrameSelector;
use crate::detect::OracleDetector;
use crate::iterative::IterativeParams;
use crate::samplers::{AllSampler, ExhaustiveSampler, IterativeSampler, Sampler, UniformSampler};
use crate::similarity::PrecomputedSimilarity;
use crate::SamplerError;

/// Precision/recall/F1 of a selection plus its cost.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct SamplerFigures {
    pub precision: f64,
    pub recall: f64,
    pub f1: f64,
    /// Fraction of the frames DETECT ran on.
    pub scored_fraction: f64,
    pub detector_ms: f64,
    /// Mean number of selected frames (extra to the required fields).
    pub selected: f64,
}

/// Frames where a target or cue shows at least `min_pixels` pixels.
pub fn relevant_frames(
    visibility: &[BTreeMap<String, u64>],
    grounding: &Grounding,
    min_pixels: u64,
) -> BTreeSet<usize> {
    let labels: BTreeSet<&str> = grounding
        .targets
        .iter()
        .chain(&grounding.cues)
        .map(|l| l.label.as_str())
        .collect();
    visibility
        .iter()
        .enumerate()
        .filter(|(_, f)| {
            f.iter()
                .any(|(label, &px)| px >= min_pixels && labels.contains(label.as_str()))
        })
        .map(|(i, _)| i)
        .collect()
}

/// Precision, recall and F1 of `selected` against `relevant`. An empty selection has
/// precision 0; with nothing relevant, recall is 1 (nothing was missed).
pub fn precision_recall_f1(selected: &[usize], relevant: &BTreeSet<usize>) -> (f64, f64, f64) {
    let sel: BTreeSet<usize> = selected.iter().copied().collect();
    let hit = sel.iter().filter(|i| relevant.contains(i)).count() as f64;
    let precision = if sel.is_empty() {
        0.0
    } else {
        hit / sel.len() as f64
    };
    let recall = if relevant.is_empty() {
        1.0
    } else {
        hit / relevant.len() as f64
    };
    let f1 = if precision + recall > 0.0 {
        2.0 * precision * recall / (precision + recall)
    } else {
        0.0
    };
    (precision, recall, f1)
}

/// One scene of the benchmark.
#[derive(Debug, Clone)]
pub struct BenchScene {
    pub name: String,
    /// Per frame: label -> visible pixel count (the scene renderer's `gt/visibility.json`).
    pub visibility: Vec<BTreeMap<String, u64>>,
    /// What the sampler looks for.
    pub grounding: Grounding,
    /// Windowed histogram similarity per frame (see [`crate::HistogramSimilarity::all`]).
    pub similarity: Vec<f64>,
    /// Frame rate, for `sampler.all`.
    pub fps: f64,
}

/// Benchmark settings.
#[derive(Debug, Clone)]
pub struct BenchConfig {
    pub params: IterativeParams,
    /// Pixel threshold for both ground-truth relevance and the oracle detector.
    pub min_pixels: u64,
    /// When set, the batch m per scene is chosen so the iterations score this fraction.
    pub scored_fraction: Option<f64>,
    /// Seeds to average the randomised sampler over.
    pub seeds: Vec<u64>,
    /// Also report Algorithm 1 with [`IterativeParams::mask_selected`] flipped.
    pub with_variant: bool,
}

impl Default for BenchConfig {
    fn default() -> Self {
        Self {
            params: IterativeParams::default(),
            min_pixels: 200,
            scored_fraction: Some(0.25),
            seeds: (0..5).collect(),
            with_variant: true,
        }
    }
}

/// Warm-transition check: how many budget changes kept ≥ min(B_old, B_new) − 1 key frames.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct TransitionFigures {
    pub transitions: usize,
    pub kept_min_minus_one: usize,
    /// Smallest `overlap / min(B_old, B_new)` seen.
    pub worst_overlap_ratio: f64,
}

/// The JSON of `smrun bench sampler`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BenchReport {
    pub samplers: BTreeMap<String, SamplerFigures>,
    /// DETECT used: the oracle built from ground-truth visibility.
    pub detector: String,
    pub scenes: usize,
    pub warm_transitions: TransitionFigures,
}

#[derive(Default)]
struct Acc {
    sum: SamplerFigures,
    n: f64,
}

impl Acc {
    fn add(&mut self, f: SamplerFigures) {
        self.sum.precision += f.precision;
        self.sum.recall += f.recall;
        self.sum.f1 += f.f1;
        self.sum.scored_fraction += f.scored_fraction;
        self.sum.detector_ms += f.detector_ms;
        self.sum.selected += f.selected;
        self.n += 1.0;
    }
    fn mean(&self) -> SamplerFigures {
        let n = self.n.max(1.0);
        SamplerFigures {
            precision: self.sum.precision / n,
            recall: self.sum.recall / n,
            f1: self.sum.f1 / n,
            scored_fraction: self.sum.scored_fraction / n,
            detector_ms: self.sum.detector_ms / n,
            selected: self.sum.selected / n,
        }
    }
}

/// Runs iterative, uniform (at the iterative selection's size), all (1 fps) and exhaustive
/// on every scene with the oracle detector; figures are means over scenes and seeds.
pub fn bench_sampler(
    scenes: &[BenchScene],
    cfg: &BenchConfig,
) -> Result<BenchReport, SamplerError> {
    let mut acc: BTreeMap<String, Acc> = BTreeMap::new();
    let mut warm = TransitionFigures {
        worst_overlap_ratio: 1.0,
        ..Default::default()
    };
    let seeds: Vec<u64> = if cfg.seeds.is_empty() {
        vec![0]
    } else {
        cfg.seeds.clone()
    };
    for scene in scenes {
        let len = scene.visibility.len();
        if len == 0 {
            continue;
        }
        if scene.similarity.len() != len {
            return Err(SamplerError::BadParams(format!(
                "scene {}: {} similarities for {} frames",
                scene.name,
                scene.similarity.len(),
                len
            )));
        }
        let relevant = relevant_frames(&scene.visibility, &scene.grounding, cfg.min_pixels);
        let mut params = cfg.params.clone();
        if let Some(f) = cfg.scored_fraction {
            params.batch = IterativeParams::batch_for_fraction(len, params.iterations, f);
        }
        let mut oracle = OracleDetector {
            visibility: scene.visibility.clone(),
            min_pixels: cfg.min_pixels,
        };
        let mut sim = PrecomputedSimilarity(scene.similarity.clone());
        let mut run =
            |s: &mut dyn Sampler, oracle: &mut OracleDetector| -> Result<_, SamplerError> {
                let sel = s.sample(len, &scene.grounding, oracle, &mut sim)?;
                let (precision, recall, f1) = precision_recall_f1(&sel.selected, &relevant);
                let figures = SamplerFigures {
                    precision,
                    recall,
                    f1,
                    scored_fraction: sel.scored.len() as f64 / len as f64,
                    detector_ms: sel.detector_ms,
                    selected: sel.selected.len() as f64,
                };
                Ok((sel, figures))
            };
        for &seed in &seeds {
            params.seed = seed;
            let (sel, fig) = run(
                &mut IterativeSampler {
                    params: params.clone(),
                },
                &mut oracle,
            )?;
            acc.entry("iterative".into()).or_default().add(fig);
            if cfg.with_variant {
                let mut variant = params.clone();
                variant.mask_selected = !variant.mask_selected;
                let suffix = if params.mask_selected {
                    "paper"
                } else {
                    "mask_selected"
                };
                let (vsel, fig) = run(&mut IterativeSampler { params: variant }, &mut oracle)?;
                acc.entry(format!("iterative.{suffix}"))
                    .or_default()
                    .add(fig);
                let budget = vsel.selected.len().max(1);
                let (_, fig) = run(&mut UniformSampler { budget }, &mut oracle)?;
                acc.entry(format!("uniform.{suffix}")).or_default().add(fig);
            }
            let budget = sel.selected.len().max(1);
            let (_, fig) = run(&mut UniformSampler { budget }, &mut oracle)?;
            acc.entry("uniform".into()).or_default().add(fig);
            check_transitions(&sel.selected, &sel.utilities, &mut warm);
        }
        let (_, fig) = run(&mut AllSampler { fps: scene.fps }, &mut oracle)?;
        acc.entry("all".into()).or_default().add(fig);
        let (_, fig) = run(
            &mut ExhaustiveSampler {
                params: params.clone(),
            },
            &mut oracle,
        )?;
        acc.entry("exhaustive".into()).or_default().add(fig);
    }
    Ok(BenchReport {
        samplers: acc.iter().map(|(k, a)| (k.clone(), a.mean())).collect(),
        detector: OracleDetector::SOURCE.to_string(),
        scenes: scenes.len(),
        warm_transitions: warm,
    })
}

/// Drives a selector through a fixed budget schedule around the selection size and counts
/// transitions that kept at least `min(B_old, B_new) − 1` key frames.
fn check_transitions(selected: &[usize], utilities: &[f64], out: &mut TransitionFigures) {
    let n = selected.len();
    if n < 2 {
        return;
    }
    let mut selector = KeyFrameSelector::new(n, 0.1);
    let mut prev = selector.update(selected.iter().map(|&p| (p, utilities[p])));
    let schedule = [n / 2, n, n / 4 + 1, n.saturating_sub(1), 3 * n / 4, n];
    for &b in &schedule {
        let old_b = prev.len();
        let next = selector.set_budget(b);
        let kept = prev.iter().filter(|p| next.contains(p)).count();
        let floor = old_b.min(b);
        out.transitions += 1;
        if kept + 1 >= floor {
            out.kept_min_minus_one += 1;
        }
        if floor > 0 {
            out.worst_overlap_ratio = out.worst_overlap_ratio.min(kept as f64 / floor as f64);
        }
        prev = next;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metrics_on_known_sets() {
        let rel: BTreeSet<usize> = [1, 2, 3, 4].into_iter().collect();
        let (p, r, f) = precision_recall_f1(&[2, 3, 9], &rel);
        assert!((p - 2.0 / 3.0).abs() < 1e-12);
        assert!((r - 0.5).abs() < 1e-12);
        assert!((f - 2.0 * (2.0 / 3.0) * 0.5 / (2.0 / 3.0 + 0.5)).abs() < 1e-12);
        assert_eq!(precision_recall_f1(&[], &rel), (0.0, 0.0, 0.0));
    }
}
