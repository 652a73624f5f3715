//! Sampler evaluation against rendered ground truth (Appendix C, Tables 7 and 8) and the
//! `bench sampler` report.

use std::collections::{BTreeMap, BTreeSet};

use serde::Serialize;
use sm_messages::Grounding;

use crate::budget::KeyFrameSelector;
use crate::detect::OracleDetector;
use crate::iterative::IterativeParams;
use crate::samplers::{
    uniform_positions, AllSampler, ExhaustiveSampler, IterativeSampler, Sampler, UniformSampler,
};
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
    /// Fraction of the target object instances (visible above the pixel threshold somewhere
    /// in the video) that some selected frame shows: what the spatial memory can contain.
    pub target_coverage: f64,
    /// Fraction of target occurrences (runs of frames showing one target instance) with a
    /// selected frame ([`occurrence_coverage`]).
    pub occurrence_coverage: f64,
}

/// One object instance visible in a frame.
#[derive(Debug, Clone, PartialEq)]
pub struct VisibleInstance {
    pub id: u32,
    pub label: String,
    pub pixels: u64,
}

/// Per target instance (id, label; id 0 without instance data), the frames that show it at
/// ≥ `min_pixels`, ascending.
fn target_frames(scene: &BenchScene, min_pixels: u64) -> BTreeMap<(u32, String), Vec<usize>> {
    let targets: BTreeSet<&str> = scene
        .grounding
        .targets
        .iter()
        .map(|t| t.label.as_str())
        .collect();
    let mut out: BTreeMap<(u32, String), Vec<usize>> = BTreeMap::new();
    for frame in 0..scene.visibility.len() {
        let seen: Vec<(u32, String)> = if scene.instances.is_empty() {
            scene.visibility[frame]
                .iter()
                .filter(|(l, &px)| px >= min_pixels && targets.contains(l.as_str()))
                .map(|(l, _)| (0, l.clone()))
                .collect()
        } else {
            scene
                .instances
                .get(frame)
                .map(|f| {
                    f.iter()
                        .filter(|v| v.pixels >= min_pixels && targets.contains(v.label.as_str()))
                        .map(|v| (v.id, v.label.clone()))
                        .collect()
                })
                .unwrap_or_default()
        };
        for key in seen {
            out.entry(key).or_default().push(frame);
        }
    }
    out
}

/// Fraction of target instances that `selected` shows at ≥ `min_pixels`, of those visible
/// that well anywhere: what the spatial memory can contain. Without instance data every
/// label counts as one instance. 1 when no target is visible at all.
pub fn target_coverage(selected: &[usize], scene: &BenchScene, min_pixels: u64) -> f64 {
    let sel: BTreeSet<usize> = selected.iter().copied().collect();
    let all = target_frames(scene, min_pixels);
    if all.is_empty() {
        return 1.0;
    }
    let covered = all
        .values()
        .filter(|frames| frames.iter().any(|f| sel.contains(f)))
        .count();
    covered as f64 / all.len() as f64
}

/// Fraction of target *occurrences* — maximal runs of consecutive frames showing one target
/// instance — that have a selected frame: the camera passing the same object twice is two
/// occurrences, two viewpoints of it for the memory. 1 when no target is visible.
pub fn occurrence_coverage(selected: &[usize], scene: &BenchScene, min_pixels: u64) -> f64 {
    let sel: BTreeSet<usize> = selected.iter().copied().collect();
    let (mut total, mut covered) = (0usize, 0usize);
    for frames in target_frames(scene, min_pixels).values() {
        let mut run_hit = false;
        for (k, &f) in frames.iter().enumerate() {
            if k > 0 && frames[k - 1] + 1 != f {
                total += 1;
                covered += usize::from(run_hit);
                run_hit = false;
            }
            run_hit |= sel.contains(&f);
        }
        if !frames.is_empty() {
            total += 1;
            covered += usize::from(run_hit);
        }
    }
    if total == 0 {
        1.0
    } else {
        covered as f64 / total as f64
    }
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
    /// Per frame: the object instances visible (for [`target_coverage`]); may be empty.
    pub instances: Vec<Vec<VisibleInstance>>,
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
    /// Other parameter sets of Algorithm 1, reported as `iterative.NAME` together with a
    /// `uniform.NAME` at their selection size (default: `paper`, the paper's exact rule).
    pub variants: Vec<(String, IterativeParams)>,
    /// Key frame budget `B_t` of the budgeted figures (`iterative.budget`,
    /// `iterative.budget.by_utility`, `uniform.budget`); 0 leaves them out.
    pub budget: usize,
    /// NMS radius of `iterative.budget` ([`KeyFrameSelector::with_nms_radius`]).
    pub nms_radius: usize,
}

impl Default for BenchConfig {
    fn default() -> Self {
        Self {
            params: IterativeParams::default(),
            min_pixels: 200,
            scored_fraction: Some(0.25),
            seeds: (0..5).collect(),
            variants: vec![("paper".to_string(), IterativeParams::paper())],
            budget: 24,
            nms_radius: DEFAULT_NMS_RADIUS,
        }
    }
}

/// The paper's rule and each default departure added one at a time, then the two measured
/// and left off, each on top of the defaults: `paper`, `mask_selected`, `min_gap` (+ mask;
/// the defaults add [`IterativeParams::promote_cues`] to it), `explore` (defaults + ε = 0.2),
/// `drop_misses` (defaults + [`IterativeParams::drop_scored_misses`]).
pub fn ablation_variants() -> Vec<(String, IterativeParams)> {
    let paper = IterativeParams::paper();
    let d = IterativeParams::default();
    let mask = IterativeParams {
        mask_selected: d.mask_selected,
        ..paper.clone()
    };
    let gap = IterativeParams {
        min_gap: d.min_gap,
        ..mask.clone()
    };
    let explore = IterativeParams {
        explore: 0.2,
        ..d.clone()
    };
    let drop = IterativeParams {
        drop_scored_misses: true,
        ..d
    };
    vec![
        ("paper".into(), paper),
        ("mask_selected".into(), mask),
        ("min_gap".into(), gap),
        ("explore".into(), explore),
        ("drop_misses".into(), drop),
    ]
}

/// NMS radius of the budgeted key frames the benchmark chose (positions; see
/// [`KeyFrameSelector::with_nms_radius`]).
pub const DEFAULT_NMS_RADIUS: usize = 4;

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
        self.sum.target_coverage += f.target_coverage;
        self.sum.occurrence_coverage += f.occurrence_coverage;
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
            target_coverage: self.sum.target_coverage / n,
            occurrence_coverage: self.sum.occurrence_coverage / n,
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
        let with_batch = |p: &IterativeParams| {
            let mut p = p.clone();
            if let Some(f) = cfg.scored_fraction {
                p.batch = IterativeParams::batch_for_fraction(len, p.iterations, f);
            }
            p
        };
        let mut params = with_batch(&cfg.params);
        let mut oracle = OracleDetector {
            visibility: scene.visibility.clone(),
            min_pixels: cfg.min_pixels,
        };
        let mut sim = PrecomputedSimilarity(scene.similarity.clone());
        let figures = |selected: &[usize]| {
            let (precision, recall, f1) = precision_recall_f1(selected, &relevant);
            SamplerFigures {
                precision,
                recall,
                f1,
                selected: selected.len() as f64,
                target_coverage: target_coverage(selected, scene, cfg.min_pixels),
                occurrence_coverage: occurrence_coverage(selected, scene, cfg.min_pixels),
                ..SamplerFigures::default()
            }
        };
        let mut run =
            |s: &mut dyn Sampler, oracle: &mut OracleDetector| -> Result<_, SamplerError> {
                let sel = s.sample(len, &scene.grounding, oracle, &mut sim)?;
                let fig = SamplerFigures {
                    scored_fraction: sel.scored.len() as f64 / len as f64,
                    detector_ms: sel.detector_ms,
                    ..figures(&sel.selected)
                };
                Ok((sel, fig))
            };
        let mut add =
            |name: &str, fig: SamplerFigures| acc.entry(name.to_string()).or_default().add(fig);
        for &seed in &seeds {
            params.seed = seed;
            let (sel, fig) = run(
                &mut IterativeSampler {
                    params: params.clone(),
                },
                &mut oracle,
            )?;
            add("iterative", fig);
            let (_, fig) = run(
                &mut UniformSampler {
                    budget: sel.selected.len().max(1),
                },
                &mut oracle,
            )?;
            add("uniform", fig);
            for (name, variant) in &cfg.variants {
                let mut variant = with_batch(variant);
                variant.seed = seed;
                let (vsel, fig) = run(&mut IterativeSampler { params: variant }, &mut oracle)?;
                add(&format!("iterative.{name}"), fig);
                let budget = vsel.selected.len().max(1);
                let (_, fig) = run(&mut UniformSampler { budget }, &mut oracle)?;
                add(&format!("uniform.{name}"), fig);
            }
            if cfg.budget > 0 {
                let candidates = || sel.selected.iter().map(|&p| (p, sel.utilities[p]));
                let mut nms =
                    KeyFrameSelector::new(cfg.budget, 0.1).with_nms_radius(cfg.nms_radius);
                add("iterative.budget", figures(&nms.update(candidates())));
                let mut top = KeyFrameSelector::new(cfg.budget, 0.1);
                add(
                    "iterative.budget.by_utility",
                    figures(&top.update(candidates())),
                );
                add(
                    "uniform.budget",
                    figures(&uniform_positions(len, cfg.budget)),
                );
            }
            check_transitions(&sel.selected, &sel.utilities, cfg.nms_radius, &mut warm);
            check_transitions(&sel.selected, &sel.utilities, 0, &mut warm);
        }
        let (_, fig) = run(&mut AllSampler { fps: scene.fps }, &mut oracle)?;
        add("all", fig);
        let (_, fig) = run(
            &mut ExhaustiveSampler {
                params: params.clone(),
            },
            &mut oracle,
        )?;
        add("exhaustive", fig);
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
fn check_transitions(
    selected: &[usize],
    utilities: &[f64],
    nms_radius: usize,
    out: &mut TransitionFigures,
) {
    let n = selected.len();
    if n < 2 {
        return;
    }
    let mut selector = KeyFrameSelector::new(n, 0.1).with_nms_radius(nms_radius);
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

    #[test]
    fn occurrences_are_runs_of_one_instance() {
        // One chair seen in frames 2..=5 and again in 10..=12; a tv (a cue) in 7.
        let len = 15;
        let mut visibility = vec![BTreeMap::new(); len];
        let mut instances = vec![Vec::new(); len];
        for f in (2..=5).chain(10..=12) {
            visibility[f].insert("chair".to_string(), 5000);
            instances[f].push(VisibleInstance {
                id: 4,
                label: "chair".into(),
                pixels: 5000,
            });
        }
        visibility[7].insert("tv".to_string(), 5000);
        let scene = BenchScene {
            name: "runs".into(),
            visibility,
            grounding: Grounding {
                targets: vec![sm_messages::WeightedLabel {
                    label: "chair".into(),
                    phrase: "chair".into(),
                    weight: 1.0,
                }],
                cues: vec![],
            },
            similarity: vec![0.0; len],
            fps: 5.0,
            instances,
        };
        assert_eq!(target_coverage(&[3], &scene, 1000), 1.0);
        assert_eq!(occurrence_coverage(&[3], &scene, 1000), 0.5);
        assert_eq!(occurrence_coverage(&[3, 4, 5], &scene, 1000), 0.5);
        assert_eq!(occurrence_coverage(&[5, 10], &scene, 1000), 1.0);
        assert_eq!(target_coverage(&[7], &scene, 1000), 0.0);
        assert_eq!(occurrence_coverage(&[7], &scene, 1000), 0.0);
        // Above the pixel threshold nothing is visible: nothing to miss.
        assert_eq!(occurrence_coverage(&[], &scene, 9000), 1.0);
    }
}
