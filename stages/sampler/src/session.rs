//! What a sampler stage holds between messages: the chosen sampler, the last selection and the
//! budgeted key frame set, so that a `Control::SetBudget` answers with a warm transition
//! instead of a new search.

use sm_messages::{Grounding, KeyFrames};

use crate::budget::KeyFrameSelector;
use crate::detect::Detector;
use crate::samplers::{Sampler, Selection};
use crate::similarity::WindowSimilarity;
use crate::SamplerError;

/// A sampler plus its run-time budget.
pub struct SamplerSession {
    sampler: Box<dyn Sampler>,
    selector: KeyFrameSelector,
    index_of: Option<Vec<u64>>,
    last: Option<Selection>,
}

impl SamplerSession {
    /// `budget` = B_t; `margin` = hysteresis of key frame replacement (utility units).
    pub fn new(sampler: Box<dyn Sampler>, budget: usize, margin: f64) -> Self {
        Self {
            sampler,
            selector: KeyFrameSelector::new(budget, margin),
            index_of: None,
            last: None,
        }
    }

    /// Temporal non-maximum suppression of the budgeted key frames (see
    /// [`KeyFrameSelector::with_nms_radius`]).
    pub fn with_nms_radius(mut self, radius: usize) -> Self {
        self.selector = self.selector.with_nms_radius(radius);
        self
    }

    /// Stage kind of the sampler.
    pub fn name(&self) -> &'static str {
        self.sampler.name()
    }

    /// Runs the sampler on a video of `len` frames and fills the candidate buffer with what
    /// it selected. `index_of[p]` is the frame index of position `p` (the filter's kept
    /// frames); `None` when positions are frame indices.
    pub fn select(
        &mut self,
        len: usize,
        grounding: &Grounding,
        detector: &mut dyn Detector,
        similarity: &mut dyn WindowSimilarity,
        index_of: Option<Vec<u64>>,
    ) -> Result<KeyFrames, SamplerError> {
        if let Some(m) = &index_of {
            if m.len() != len {
                return Err(SamplerError::BadParams(format!(
                    "{} frame indices for {len} positions",
                    m.len()
                )));
            }
        }
        let sel = self.sampler.sample(len, grounding, detector, similarity)?;
        self.selector
            .update(sel.selected.iter().map(|&p| (p, sel.utilities[p])));
        self.index_of = index_of;
        self.last = Some(sel);
        Ok(self.key_frames())
    }

    /// Warm transition to a new budget (Eq. 2).
    pub fn set_budget(&mut self, budget: usize) -> KeyFrames {
        self.selector.set_budget(budget);
        self.key_frames()
    }

    /// The current key frames message.
    pub fn key_frames(&self) -> KeyFrames {
        let scored: &[usize] = self
            .last
            .as_ref()
            .map(|s| s.scored.as_slice())
            .unwrap_or(&[]);
        self.selector.key_frames(self.index_of.as_deref(), scored)
    }

    /// The last full selection (all frames at `S ≥ γ`, before the budget).
    pub fn last_selection(&self) -> Option<&Selection> {
        self.last.as_ref()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::samplers::IterativeSampler;
    use crate::similarity::PrecomputedSimilarity;
    use crate::IterativeParams;
    use sm_messages::{Detection, Detections, WeightedLabel};

    #[test]
    fn session_budgets_a_selection_and_maps_indices() {
        let len = 12;
        let mut det = |p: &[usize]| -> Vec<Detections> {
            p.iter()
                .map(|&i| Detections {
                    index: i as u64,
                    detections: if (3..9).contains(&i) {
                        vec![Detection {
                            bbox: [0.0; 4],
                            label: "cup".into(),
                            score: 1.0,
                        }]
                    } else {
                        vec![]
                    },
                    source: "test".into(),
                })
                .collect()
        };
        let g = Grounding {
            targets: vec![WeightedLabel {
                label: "cup".into(),
                phrase: "cup".into(),
                weight: 1.0,
            }],
            cues: vec![],
        };
        let sampler = IterativeSampler {
            params: IterativeParams {
                iterations: 1,
                batch: len,
                ..IterativeParams::default()
            },
        };
        let mut s = SamplerSession::new(Box::new(sampler), 3, 0.1);
        let index_of: Vec<u64> = (0..len as u64).map(|p| 100 + 2 * p).collect();
        let kf = s
            .select(
                len,
                &g,
                &mut det,
                &mut PrecomputedSimilarity(vec![0.0; len]),
                Some(index_of),
            )
            .unwrap();
        assert_eq!(kf.indices.len(), 3);
        assert_eq!(kf.scored.len(), len);
        assert!(kf.indices.iter().all(|i| (106..=116).contains(i)), "{kf:?}");
        let bigger = s.set_budget(6);
        assert_eq!(bigger.indices, vec![106, 108, 110, 112, 114, 116]);
        let smaller = s.set_budget(2);
        assert_eq!(smaller.indices.len(), 2);
        assert!(smaller.indices.iter().all(|i| bigger.indices.contains(i)));
    }
}
