//! Text embeddings and the mapping of object phrases onto the detector vocabulary.

use std::collections::HashMap;

use serde::Serialize;

use crate::GroundingError;

/// Sentence embeddings, unit length.
pub trait TextEmbedder {
    fn embed(&mut self, texts: &[&str]) -> Result<Vec<Vec<f32>>, GroundingError>;
}

/// Cosine of two unit vectors (their dot product; 0 for mismatched lengths).
pub fn cosine(a: &[f32], b: &[f32]) -> f64 {
    if a.len() != b.len() {
        return 0.0;
    }
    a.iter()
        .zip(b)
        .map(|(x, y)| (*x as f64) * (*y as f64))
        .sum()
}

/// Scales a vector to unit length (left as is when it is zero).
pub fn l2_normalise(v: &mut [f32]) {
    let n = v
        .iter()
        .map(|x| (*x as f64) * (*x as f64))
        .sum::<f64>()
        .sqrt();
    if n > 0.0 {
        v.iter_mut().for_each(|x| *x = (*x as f64 / n) as f32);
    }
}

/// How a phrase found its label.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum MatchVia {
    /// The phrase is the label (after lower-casing and plural stripping).
    Exact,
    /// Nearest label by embedding cosine (the synonym prior may have added its bonus).
    Embedding,
}

/// A phrase's best label.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LabelMatch {
    pub phrase: String,
    pub label: String,
    /// Embedding cosine between phrase and label (1 for exact matches), before any prior.
    pub similarity: f64,
    /// Cosine plus the synonym prior's bonus: what the label was chosen by.
    pub score: f64,
    pub via: MatchVia,
    /// Runner-up label and its score, to show how clear the choice was.
    pub runner_up: Option<(String, f64)>,
}

/// A small prior of indoor synonyms whose COCO name differs (VSI-Bench/ARKitScenes naming on
/// the left). It only adds a bonus to the embedding score of its label, so unseen words and
/// the ranking still come from the embedding.
pub const SYNONYM_PRIOR: &[(&str, &str)] = &[
    ("sofa", "couch"),
    ("television", "tv"),
    ("monitor", "tv"),
    ("table", "dining table"),
    ("fridge", "refrigerator"),
    ("phone", "cell phone"),
    ("plant", "potted plant"),
    ("mug", "cup"),
    ("stool", "chair"),
];

/// Detector vocabulary with cached label embeddings.
pub struct LabelMapper<E: TextEmbedder> {
    embedder: E,
    labels: Vec<String>,
    label_vectors: Vec<Vec<f32>>,
    prior: HashMap<String, String>,
    /// Score bonus of a prior synonym's label.
    pub prior_bonus: f64,
    cache: HashMap<String, Vec<f32>>,
}

impl<E: TextEmbedder> LabelMapper<E> {
    /// Embeds every label once. `prior` maps phrases to labels (see [`SYNONYM_PRIOR`]).
    pub fn new(
        mut embedder: E,
        labels: Vec<String>,
        prior: &[(&str, &str)],
    ) -> Result<Self, GroundingError> {
        if labels.is_empty() {
            return Err(GroundingError::Vocabulary(
                "empty detector vocabulary".into(),
            ));
        }
        let refs: Vec<&str> = labels.iter().map(String::as_str).collect();
        let label_vectors = embedder.embed(&refs)?;
        if label_vectors.len() != labels.len() {
            return Err(GroundingError::Embedding(format!(
                "{} vectors for {} labels",
                label_vectors.len(),
                labels.len()
            )));
        }
        let prior = prior
            .iter()
            .filter(|(_, l)| labels.iter().any(|x| x == l))
            .map(|(p, l)| (p.to_string(), l.to_string()))
            .collect();
        Ok(Self {
            embedder,
            labels,
            label_vectors,
            prior,
            prior_bonus: 0.15,
            cache: HashMap::new(),
        })
    }

    /// The detector vocabulary.
    pub fn labels(&self) -> &[String] {
        &self.labels
    }

    /// The embedder, for other texts (the question).
    pub fn embedder(&mut self) -> &mut E {
        &mut self.embedder
    }

    /// Gives the embedder back, so that one loaded model serves several vocabularies (a
    /// benchmark over scenes with different label sets).
    pub fn into_embedder(self) -> E {
        self.embedder
    }

    /// Embedding of a label of the vocabulary.
    pub fn label_vector(&self, label: &str) -> Option<&[f32]> {
        self.labels
            .iter()
            .position(|l| l == label)
            .map(|i| self.label_vectors[i].as_slice())
    }

    /// Embedding of any text (cached).
    pub fn text_vector(&mut self, text: &str) -> Result<Vec<f32>, GroundingError> {
        if let Some(v) = self.cache.get(text) {
            return Ok(v.clone());
        }
        let v = self
            .embedder
            .embed(&[text])?
            .into_iter()
            .next()
            .ok_or_else(|| GroundingError::Embedding("no vector returned".into()))?;
        self.cache.insert(text.to_string(), v.clone());
        Ok(v)
    }

    /// The best label for a phrase.
    pub fn best_label(&mut self, phrase: &str) -> Result<LabelMatch, GroundingError> {
        let p = phrase.trim().to_lowercase();
        for candidate in singular_forms(&p) {
            if let Some(label) = self.labels.iter().find(|l| **l == candidate) {
                return Ok(LabelMatch {
                    phrase: phrase.to_string(),
                    label: label.clone(),
                    similarity: 1.0,
                    score: 1.0,
                    via: MatchVia::Exact,
                    runner_up: None,
                });
            }
        }
        let v = self.text_vector(&p)?;
        let prior: Option<&String> = singular_forms(&p).iter().find_map(|c| self.prior.get(c));
        let mut scored: Vec<(usize, f64, f64)> = self
            .label_vectors
            .iter()
            .enumerate()
            .map(|(i, lv)| {
                let sim = cosine(&v, lv);
                let bonus = if prior == Some(&self.labels[i]) {
                    self.prior_bonus
                } else {
                    0.0
                };
                (i, sim, sim + bonus)
            })
            .collect();
        scored.sort_by(|a, b| b.2.total_cmp(&a.2));
        let (best, sim, score) = scored[0];
        Ok(LabelMatch {
            phrase: phrase.to_string(),
            label: self.labels[best].clone(),
            similarity: sim,
            score,
            via: MatchVia::Embedding,
            runner_up: scored.get(1).map(|(i, _, s)| (self.labels[*i].clone(), *s)),
        })
    }
}

/// The phrase and its plausible singulars ("boxes" → "box", "shelves" → "shelf").
fn singular_forms(p: &str) -> Vec<String> {
    let mut out = vec![p.to_string()];
    if let Some(s) = p.strip_suffix("ies") {
        out.push(format!("{s}y"));
    }
    if let Some(s) = p.strip_suffix("ves") {
        out.push(format!("{s}f"));
    }
    if let Some(s) = p.strip_suffix("es") {
        out.push(s.to_string());
    }
    if let Some(s) = p.strip_suffix('s') {
        out.push(s.to_string());
    }
    out
}
