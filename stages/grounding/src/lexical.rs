//! `grounding.lexical`: targets from the question's object phrases, cues from what a few
//! randomly sampled frames show, both in the detector's vocabulary.

use std::collections::{BTreeMap, BTreeSet};

use serde::Serialize;
use sm_messages::{Detections, Grounding, WeightedLabel};

use crate::embed::{cosine, LabelMapper, LabelMatch, MatchVia, TextEmbedder};
use crate::parse::{parse_question, split_questions, QuestionKind};
use crate::GroundingError;

/// Thresholds of lexical grounding.
#[derive(Debug, Clone, PartialEq)]
pub struct LexicalParams {
    /// A template's object phrase needs this label score to become a target. Measured on
    /// COCO-80: real synonyms score ≥ 0.67 (stove→oven, table→dining table 0.69, sofa→couch
    /// 0.86), classes COCO lacks score ≤ 0.50 (bathtub→toilet 0.48, door→knife 0.50).
    pub min_template_score: f64,
    /// A free-form phrase needs this score: it may not be an object at all ("grab" scores
    /// 0.37, "red coffee mug"→cup 0.60).
    pub min_free_form_score: f64,
    /// At most this many cues.
    pub max_cues: usize,
    /// Cues whose relevance is below this are dropped.
    pub min_cue_relevance: f64,
    /// Cue weight = `cue_scale` × relevance; < the lowest target weight keeps cues ranked
    /// after targets.
    pub cue_scale: f64,
    /// Detections in the sampled frames below this confidence are ignored.
    pub min_detection_score: f32,
}

impl Default for LexicalParams {
    fn default() -> Self {
        Self {
            min_template_score: 0.55,
            min_free_form_score: 0.55,
            max_cues: 6,
            min_cue_relevance: 0.15,
            cue_scale: 0.7,
            min_detection_score: 0.3,
        }
    }
}

/// Grounding plus how it was reached.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GroundingResult {
    pub grounding: Grounding,
    pub kind: QuestionKind,
    /// The label chosen for every phrase, kept or not.
    pub matches: Vec<LabelMatch>,
    /// Phrases that matched no label well enough.
    pub unmapped: Vec<String>,
}

/// Floor of cue relevance when the question names no object.
pub const NO_TARGET_RELEVANCE: f64 = 0.5;

/// Target weight by rank: 1, 0.95, 0.9, ... never below 0.75.
pub fn target_weight(rank: usize) -> f64 {
    (1.0 - 0.05 * rank as f64).max(0.75)
}

/// The lexical grounder: a label mapper and its thresholds.
pub struct LexicalGrounder<E: TextEmbedder> {
    pub mapper: LabelMapper<E>,
    pub params: LexicalParams,
}

impl<E: TextEmbedder> LexicalGrounder<E> {
    pub fn new(mapper: LabelMapper<E>, params: LexicalParams) -> Self {
        Self { mapper, params }
    }

    /// Grounds `question`; `sampled` are the detections of a few randomly sampled frames.
    pub fn ground(
        &mut self,
        question: &str,
        sampled: &[Detections],
    ) -> Result<GroundingResult, GroundingError> {
        // Each question of the query is parsed on its own; their phrases are pooled in
        // order (the first question's subject stays the top target).
        let questions = split_questions(question);
        let parsed: Vec<_> = if questions.is_empty() {
            vec![parse_question(question)]
        } else {
            questions.iter().map(|q| parse_question(q)).collect()
        };
        let kind = match parsed.as_slice() {
            [one] => one.kind,
            _ => QuestionKind::Multiple,
        };
        // A question that names no object (room size) makes every visible object a cue.
        let any_without_target = parsed.iter().any(|p| p.phrases.is_empty());
        // Labels seen in the sampled frames, with the number of frames showing them.
        let mut seen: BTreeMap<String, usize> = BTreeMap::new();
        for frame in sampled {
            let labels: BTreeSet<&str> = frame
                .detections
                .iter()
                .filter(|d| d.score >= self.params.min_detection_score)
                .map(|d| d.label.as_str())
                .collect();
            for l in labels {
                *seen.entry(l.to_string()).or_default() += 1;
            }
        }

        let mut matches = Vec::new();
        let mut unmapped = Vec::new();
        let mut targets: Vec<(String, String)> = Vec::new();
        for (q, phrase) in parsed
            .iter()
            .flat_map(|q| q.phrases.iter().map(move |p| (q, p)))
        {
            let min = if q.kind == QuestionKind::FreeForm {
                self.params.min_free_form_score
            } else {
                self.params.min_template_score
            };
            let m = self.mapper.best_label(&phrase.text)?;
            let keep = m.via == MatchVia::Exact || m.score >= min;
            if keep && !targets.iter().any(|(l, _)| *l == m.label) {
                targets.push((m.label.clone(), phrase.text.clone()));
            } else if !keep {
                unmapped.push(phrase.text.clone());
            }
            matches.push(m);
        }
        // Rank by likelihood of appearance: targets seen in the sampled frames first; the
        // question's own order breaks ties (stable sort).
        targets.sort_by_key(|(l, _)| !seen.contains_key(l));
        let targets: Vec<WeightedLabel> = targets
            .into_iter()
            .enumerate()
            .map(|(rank, (label, phrase))| WeightedLabel {
                label,
                phrase,
                weight: target_weight(rank),
            })
            .collect();

        // Cues: other seen classes, by relevance to the targets or the question.
        let question_vec = self.mapper.text_vector(question)?;
        let target_vecs: Vec<Vec<f32>> = targets
            .iter()
            .filter_map(|t| self.mapper.label_vector(&t.label).map(<[f32]>::to_vec))
            .collect();
        let mut cues: Vec<WeightedLabel> = Vec::new();
        for label in seen.keys() {
            if targets.iter().any(|t| &t.label == label) {
                continue;
            }
            let Some(v) = self.mapper.label_vector(label) else {
                continue;
            };
            let to_targets = target_vecs
                .iter()
                .map(|t| cosine(v, t))
                .fold(f64::MIN, f64::max);
            let mut relevance = to_targets.max(cosine(v, &question_vec)).clamp(0.0, 1.0);
            if targets.is_empty() || any_without_target {
                // No target (room size): every visible object bounds the space.
                relevance = relevance.max(NO_TARGET_RELEVANCE);
            }
            if relevance >= self.params.min_cue_relevance {
                cues.push(WeightedLabel {
                    label: label.clone(),
                    phrase: label.clone(),
                    weight: self.params.cue_scale * relevance,
                });
            }
        }
        cues.sort_by(|a, b| b.weight.total_cmp(&a.weight).then(a.label.cmp(&b.label)));
        cues.truncate(self.params.max_cues);

        Ok(GroundingResult {
            grounding: Grounding { targets, cues },
            kind,
            matches,
            unmapped,
        })
    }
}

/// Targets then cues, the order the sampler and the VLM prompt consume them in.
pub fn ranked_labels(g: &Grounding) -> Vec<&WeightedLabel> {
    g.targets.iter().chain(&g.cues).collect()
}

/// The "few randomly sampled frames" whose detections give the cues: `n` distinct positions
/// of `0..len`, ascending, from a seeded splitmix64 (the same seed gives the same frames).
pub fn sample_positions(len: usize, n: usize, seed: u64) -> Vec<usize> {
    let n = n.min(len);
    let mut state = seed;
    let mut next = || {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    };
    let mut picked = std::collections::BTreeSet::new();
    while picked.len() < n {
        picked.insert((next() % len as u64) as usize);
    }
    picked.into_iter().collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sampled_positions_are_distinct_and_seeded() {
        let a = sample_positions(200, 4, 7);
        assert_eq!(a.len(), 4);
        assert!(a.windows(2).all(|w| w[0] < w[1]) && a.iter().all(|&p| p < 200));
        assert_eq!(a, sample_positions(200, 4, 7));
        assert_ne!(a, sample_positions(200, 4, 8));
        assert_eq!(sample_positions(3, 10, 1), vec![0, 1, 2]);
        assert!(sample_positions(0, 4, 1).is_empty());
    }

    #[test]
    fn target_weights_decay_to_a_floor() {
        assert_eq!(target_weight(0), 1.0);
        assert!((target_weight(2) - 0.9).abs() < 1e-12);
        assert_eq!(target_weight(100), 0.75);
    }
}
