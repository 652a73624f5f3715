//! DETECT of Algorithm 1 and the frame utility α_i (line 9).
//!
//! In the pipeline DETECT is a request/response to the detector process, so the sampler only
//! sees the [`Detector`] trait; closures work for tests and in-process use.

use std::collections::{BTreeMap, HashMap};
use std::time::Instant;

use sm_messages::{Detection, Detections, Grounding};

use crate::SamplerError;

/// Runs the detector on the frames at the given positions, one [`Detections`] per position
/// (`Detections::index` = the position asked for; order does not matter).
pub trait Detector {
    fn detect(&mut self, positions: &[usize]) -> Result<Vec<Detections>, SamplerError>;
    /// Stage kind that produced the detections (`detect.oracle`, `detect.centernet`, ...).
    fn source(&self) -> &str {
        "detect"
    }
}

impl<F> Detector for F
where
    F: FnMut(&[usize]) -> Vec<Detections>,
{
    fn detect(&mut self, positions: &[usize]) -> Result<Vec<Detections>, SamplerError> {
        Ok(self(positions))
    }
}

/// Wraps a detector to count the frames it scored and the wall time it took.
pub struct TimedDetector<'a> {
    inner: &'a mut dyn Detector,
    pub frames_scored: usize,
    pub ms: f64,
}

impl<'a> TimedDetector<'a> {
    pub fn new(inner: &'a mut dyn Detector) -> Self {
        Self {
            inner,
            frames_scored: 0,
            ms: 0.0,
        }
    }
}

impl Detector for TimedDetector<'_> {
    fn detect(&mut self, positions: &[usize]) -> Result<Vec<Detections>, SamplerError> {
        let start = Instant::now();
        let out = self.inner.detect(positions);
        self.ms += start.elapsed().as_secs_f64() * 1e3;
        self.frames_scored += positions.len();
        out
    }
    fn source(&self) -> &str {
        self.inner.source()
    }
}

/// Ground-truth detector: a label is "detected" with confidence 1 in a frame when at least
/// `min_pixels` of it are visible there. Labelled `detect.oracle` wherever it reports.
#[derive(Debug, Clone)]
pub struct OracleDetector {
    /// Per frame: label -> visible pixel count.
    pub visibility: Vec<BTreeMap<String, u64>>,
    pub min_pixels: u64,
}

impl OracleDetector {
    pub const SOURCE: &'static str = "detect.oracle";
}

impl Detector for OracleDetector {
    fn detect(&mut self, positions: &[usize]) -> Result<Vec<Detections>, SamplerError> {
        let len = self.visibility.len();
        positions
            .iter()
            .map(|&position| {
                let frame = self
                    .visibility
                    .get(position)
                    .ok_or(SamplerError::FrameOutOfRange { position, len })?;
                let detections = frame
                    .iter()
                    .filter(|(_, &px)| px >= self.min_pixels)
                    .map(|(label, _)| Detection {
                        bbox: [0.0; 4],
                        label: label.clone(),
                        score: 1.0,
                    })
                    .collect();
                Ok(Detections {
                    index: position as u64,
                    detections,
                    source: Self::SOURCE.to_string(),
                })
            })
            .collect()
    }
    fn source(&self) -> &str {
        Self::SOURCE
    }
}

/// The label weights `w_T^ℓ`, `w_C^ℓ` of line 9: the global target/cue weight times the
/// grounding weight of each label. A label that is both target and cue counts as a target.
#[derive(Debug, Clone, PartialEq)]
pub struct Utility {
    targets: HashMap<String, f64>,
    cues: HashMap<String, f64>,
    /// Detections below this confidence are ignored.
    pub min_confidence: f64,
}

impl Utility {
    /// `w_target > w_cue > 0` is Algorithm 1's requirement; it is checked by the caller's
    /// parameters ([`crate::IterativeParams::validate`]).
    pub fn new(grounding: &Grounding, w_target: f64, w_cue: f64, min_confidence: f64) -> Self {
        let mut targets = HashMap::new();
        for t in &grounding.targets {
            let w = w_target * t.weight.max(0.0);
            let e = targets.entry(t.label.clone()).or_insert(0.0_f64);
            *e = e.max(w);
        }
        let mut cues = HashMap::new();
        for c in grounding
            .cues
            .iter()
            .filter(|c| !targets.contains_key(&c.label))
        {
            let w = w_cue * c.weight.max(0.0);
            let e = cues.entry(c.label.clone()).or_insert(0.0_f64);
            *e = e.max(w);
        }
        Self {
            targets,
            cues,
            min_confidence,
        }
    }

    /// The utility of Algorithm 1 for `params`: [`Self::new`] with its weights, and with
    /// [`crate::IterativeParams::promote_cues`] a grounding without targets has its cues
    /// weighted as targets.
    pub fn from_params(grounding: &Grounding, params: &crate::IterativeParams) -> Self {
        if params.promote_cues && grounding.targets.is_empty() {
            let promoted = Grounding {
                targets: grounding.cues.clone(),
                cues: Vec::new(),
            };
            return Self::new(
                &promoted,
                params.w_target,
                params.w_cue,
                params.min_confidence,
            );
        }
        Self::new(
            grounding,
            params.w_target,
            params.w_cue,
            params.min_confidence,
        )
    }

    /// True when `label` is a target or a cue.
    pub fn is_relevant(&self, label: &str) -> bool {
        self.targets.contains_key(label) || self.cues.contains_key(label)
    }

    /// Labels of interest (targets then cues, each sorted).
    pub fn labels(&self) -> Vec<&str> {
        let mut t: Vec<&str> = self.targets.keys().map(String::as_str).collect();
        let mut c: Vec<&str> = self.cues.keys().map(String::as_str).collect();
        t.sort_unstable();
        c.sort_unstable();
        t.extend(c);
        t
    }

    /// `α_i = Σ_{ℓ∈O∩T} w_T^ℓ d^ℓ + Σ_{ℓ∈O∩C} w_C^ℓ d^ℓ` with `d^ℓ` the best confidence of
    /// label ℓ in the frame; `None` when `O_i ∩ (T ∪ C) = ∅` (line 5 skips the frame).
    pub fn alpha(&self, detections: &[Detection]) -> Option<f64> {
        // Ordered, so the sum (and every tie between utilities downstream) is the same on
        // every run.
        let mut best: BTreeMap<&str, f64> = BTreeMap::new();
        for d in detections {
            let score = d.score as f64;
            if !score.is_finite() || score < self.min_confidence || !self.is_relevant(&d.label) {
                continue;
            }
            let e = best.entry(d.label.as_str()).or_insert(0.0);
            *e = e.max(score);
        }
        if best.is_empty() {
            return None;
        }
        Some(
            best.iter()
                .map(|(label, d)| {
                    let w = self
                        .targets
                        .get(*label)
                        .or_else(|| self.cues.get(*label))
                        .copied()
                        .unwrap_or(0.0);
                    w * d
                })
                .sum(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sm_messages::WeightedLabel;

    fn wl(label: &str, weight: f64) -> WeightedLabel {
        WeightedLabel {
            label: label.into(),
            phrase: label.into(),
            weight,
        }
    }

    fn det(label: &str, score: f32) -> Detection {
        Detection {
            bbox: [0.0; 4],
            label: label.into(),
            score,
        }
    }

    #[test]
    fn alpha_weights_targets_over_cues() {
        let g = Grounding {
            targets: vec![wl("chair", 1.0)],
            cues: vec![wl("tv", 0.5), wl("chair", 0.9)],
        };
        let u = Utility::new(&g, 2.0, 1.0, 0.1);
        // chair: 2 * 1 * 0.8, tv: 1 * 0.5 * 0.6; duplicate chair detections count once (best).
        let a = u
            .alpha(&[
                det("chair", 0.8),
                det("chair", 0.3),
                det("tv", 0.6),
                det("bed", 0.9),
            ])
            .unwrap();
        assert!((a - (1.6 + 0.3)).abs() < 1e-6);
        assert_eq!(u.alpha(&[det("bed", 0.9)]), None);
        assert_eq!(u.alpha(&[det("chair", 0.05)]), None);
    }

    #[test]
    fn oracle_thresholds_pixels() {
        let mut vis = vec![BTreeMap::new(); 2];
        vis[0].insert("chair".to_string(), 500);
        vis[1].insert("chair".to_string(), 10);
        let mut o = OracleDetector {
            visibility: vis,
            min_pixels: 100,
        };
        let d = o.detect(&[0, 1]).unwrap();
        assert_eq!(d[0].detections.len(), 1);
        assert!(d[1].detections.is_empty());
        assert!(o.detect(&[2]).is_err());
    }

    #[test]
    fn cues_are_promoted_only_without_targets() {
        let paper = crate::IterativeParams::paper();
        let promoting = crate::IterativeParams::default();
        assert!(promoting.promote_cues && !paper.promote_cues);
        let cue_only = Grounding {
            targets: vec![],
            cues: vec![wl("tv", 0.35), wl("bed", 0.2)],
        };
        let dets = [det("tv", 1.0), det("bed", 0.5)];
        // w_C = 1.5: 1.5·0.35 + 1.5·0.2·0.5; promoted to w_T = 3: twice that.
        let a = Utility::from_params(&cue_only, &paper)
            .alpha(&dets)
            .unwrap();
        assert!((a - (0.525 + 0.15)).abs() < 1e-9, "{a}");
        let b = Utility::from_params(&cue_only, &promoting)
            .alpha(&dets)
            .unwrap();
        assert!((b - 2.0 * (0.525 + 0.15)).abs() < 1e-9, "{b}");
        // With a target the cues keep w_C.
        let with_target = Grounding {
            targets: vec![wl("chair", 1.0)],
            cues: cue_only.cues.clone(),
        };
        let c = Utility::from_params(&with_target, &promoting)
            .alpha(&dets)
            .unwrap();
        assert!((c - (0.525 + 0.15)).abs() < 1e-9, "{c}");
    }
}
