//! The detector service contract (`DetectService`, docs/PIPELINE.md) and the bookkeeping
//! of what a detector stage has scored: request/response meta, the per-frame cache that
//! keeps every frame scored once, and which frames get published at the end.

use std::collections::{BTreeMap, BTreeSet};

use sm_messages::{Detection, Detections, KeyFrames};

pub use sm_messages::{DetectRequest, DetectResponse};

/// Detections of every frame scored so far, by frame index.
#[derive(Debug, Default)]
pub struct DetectionCache {
    frames: BTreeMap<u64, Vec<Detection>>,
}

impl DetectionCache {
    /// Indices of `wanted` not scored yet, first occurrence order, without repeats.
    pub fn missing(&self, wanted: &[u64]) -> Vec<u64> {
        let mut seen = BTreeSet::new();
        wanted
            .iter()
            .copied()
            .filter(|i| !self.frames.contains_key(i) && seen.insert(*i))
            .collect()
    }

    pub fn insert(&mut self, index: u64, detections: Vec<Detection>) {
        self.frames.insert(index, detections);
    }

    pub fn contains(&self, index: u64) -> bool {
        self.frames.contains_key(&index)
    }

    pub fn len(&self) -> usize {
        self.frames.len()
    }

    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// The cached detections of `indices` in that order; `None` if one is not scored.
    pub fn collect(&self, indices: &[u64], source: &str) -> Option<Vec<Detections>> {
        indices
            .iter()
            .map(|&index| {
                self.frames.get(&index).map(|d| Detections {
                    index,
                    detections: d.clone(),
                    source: source.to_string(),
                })
            })
            .collect()
    }
}

/// The frames a keyframe-driven stage works on once its inputs ended: the final key frame
/// revision when `keyframes` is wired (nothing if it never sent one), every frame of the
/// store when it is not. Ascending, without repeats.
pub fn final_targets(wired: bool, last: Option<&KeyFrames>, available: &[u64]) -> Vec<u64> {
    let set: BTreeSet<u64> = if wired {
        last.map(|k| k.indices.iter().copied().collect())
            .unwrap_or_default()
    } else {
        available.iter().copied().collect()
    };
    set.into_iter().collect()
}

/// `indices` in consecutive batches of at most `batch` (at least 1).
pub fn batches(indices: &[u64], batch: usize) -> std::slice::Chunks<'_, u64> {
    indices.chunks(batch.max(1))
}

/// A positive integer parameter.
pub fn positive(name: &str, value: i64) -> anyhow::Result<usize> {
    anyhow::ensure!(value >= 1, "parameter {name} must be >= 1, got {value}");
    usize::try_from(value).map_err(|_| anyhow::anyhow!("parameter {name} is too large: {value}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn det(label: &str) -> Detection {
        Detection {
            bbox: [1.0, 2.0, 3.0, 4.0],
            label: label.into(),
            score: 0.5,
        }
    }

    #[test]
    fn requests_and_responses_use_the_pipeline_field_names() {
        let r: DetectRequest = serde_json::from_str(r#"{"indices":[4,2]}"#).expect("request");
        assert_eq!(r.indices, vec![4, 2]);
        let empty: DetectRequest = serde_json::from_str("{}").expect("vocabulary request");
        assert!(empty.indices.is_empty());
        assert!(serde_json::from_str::<DetectRequest>(r#"{"index":3}"#).is_err());
        let resp = DetectResponse {
            detections: vec![Detections {
                index: 4,
                detections: vec![det("cup")],
                source: "detect.oracle".into(),
            }],
            vocabulary: vec!["cup".into()],
            error: None,
        };
        let v = serde_json::to_value(&resp).expect("json");
        assert_eq!(v["detections"][0]["index"], 4);
        assert_eq!(v["detections"][0]["detections"][0]["label"], "cup");
        assert_eq!(v["vocabulary"][0], "cup");
        assert!(v.get("error").is_none(), "no error field when served: {v}");
        let back: DetectResponse = serde_json::from_value(v).expect("round trip");
        assert_eq!(back, resp);
    }

    #[test]
    fn the_cache_scores_each_frame_once_and_answers_in_request_order() {
        let mut cache = DetectionCache::default();
        assert_eq!(cache.missing(&[5, 3, 5, 7]), vec![5, 3, 7]);
        cache.insert(3, vec![det("a")]);
        cache.insert(5, vec![]);
        assert_eq!(cache.missing(&[5, 3, 5, 7]), vec![7]);
        assert!(cache.collect(&[5, 7], "x").is_none());
        cache.insert(7, vec![det("b"), det("c")]);
        let got = cache
            .collect(&[7, 3, 5, 3], "detect.centernet")
            .expect("all cached");
        let order: Vec<u64> = got.iter().map(|d| d.index).collect();
        assert_eq!(order, vec![7, 3, 5, 3]);
        assert_eq!(got[0].detections.len(), 2);
        assert_eq!(got[1].detections[0].label, "a");
        assert!(got.iter().all(|d| d.source == "detect.centernet"));
        assert_eq!(cache.len(), 3);
    }

    #[test]
    fn targets_are_the_final_revision_or_every_frame_when_unwired() {
        let kf = KeyFrames {
            revision: 3,
            budget: 3,
            indices: vec![9, 2, 9, 4],
            scores: vec![1.0; 4],
            scored: vec![],
        };
        assert_eq!(final_targets(true, Some(&kf), &[0, 1, 2]), vec![2, 4, 9]);
        assert_eq!(final_targets(true, None, &[0, 1, 2]), Vec::<u64>::new());
        assert_eq!(final_targets(false, Some(&kf), &[2, 0, 1]), vec![0, 1, 2]);
    }

    #[test]
    fn batches_cover_every_index_once_in_order() {
        let idx: Vec<u64> = (10..17).collect();
        let b: Vec<Vec<u64>> = batches(&idx, 3).map(<[u64]>::to_vec).collect();
        assert_eq!(b, vec![vec![10, 11, 12], vec![13, 14, 15], vec![16]]);
        assert_eq!(batches(&idx, 0).count(), 7, "batch 0 counts as 1");
        assert!(positive("batch", 0).is_err());
        assert_eq!(positive("batch", 4).expect("ok"), 4);
    }
}
