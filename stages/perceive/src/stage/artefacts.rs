//! What the perception stages leave in `OUT/` (named after the node, so two nodes of one
//! kind do not collide): `<id>.detections.jsonl`, `<id>.points.jsonl`,
//! `<id>.similarity.json`, `<id>.depth.jsonl`.

use std::path::{Path, PathBuf};

use anyhow::Context;
use serde::Serialize;
use sm_messages::ObjectPoints;

/// Writes one JSON value per line.
pub(crate) fn write_jsonl(
    dir: &Path,
    name: &str,
    lines: &[serde_json::Value],
) -> anyhow::Result<PathBuf> {
    let mut text = String::new();
    for line in lines {
        text.push_str(&serde_json::to_string(line)?);
        text.push('\n');
    }
    let path = dir.join(name);
    std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

pub(crate) fn write_json(
    dir: &Path,
    name: &str,
    value: &impl Serialize,
) -> anyhow::Result<PathBuf> {
    let path = dir.join(name);
    std::fs::write(&path, serde_json::to_vec_pretty(value)?)
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

/// Per-object summary of one `ObjectPoints` message: the entry fields plus the centroid and
/// the median depth of its points (what a reader checks against ground truth).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ObjectSummary {
    pub detection: u32,
    pub label: String,
    pub score: f32,
    pub bbox: [f32; 4],
    pub count: u64,
    pub centroid: [f32; 3],
    pub median_z: f32,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PointsSummary {
    pub index: u64,
    /// `source` of the Detections the points came from (`detect.oracle` flags oracle use).
    pub detections_source: String,
    pub detections: usize,
    pub objects: Vec<ObjectSummary>,
}

/// Summarises `meta` over its binary part `points`.
pub fn summarise_points(
    meta: &ObjectPoints,
    points: &[[f32; 3]],
    detections_source: &str,
    detections: usize,
) -> PointsSummary {
    let objects = meta
        .objects
        .iter()
        .map(|e| {
            let start = (e.offset as usize).min(points.len());
            let end = (start + e.count as usize).min(points.len());
            let slice = &points[start..end];
            let n = slice.len().max(1) as f32;
            let mut centroid = [0.0f32; 3];
            for p in slice {
                for k in 0..3 {
                    centroid[k] += p[k] / n;
                }
            }
            let mut z: Vec<f32> = slice.iter().map(|p| p[2]).collect();
            z.sort_by(f32::total_cmp);
            ObjectSummary {
                detection: e.detection,
                label: e.label.clone(),
                score: e.score,
                bbox: e.bbox,
                count: e.count,
                centroid,
                median_z: z.get(z.len() / 2).copied().unwrap_or(0.0),
            }
        })
        .collect();
    PointsSummary {
        index: meta.index,
        detections_source: detections_source.to_string(),
        detections,
        objects,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sm_messages::ObjectPointsEntry;

    #[test]
    fn summaries_read_each_object_from_its_own_slice() {
        let entry = |detection, offset, count| ObjectPointsEntry {
            detection,
            label: format!("o{detection}"),
            score: 1.0,
            bbox: [0.0; 4],
            offset,
            count,
        };
        let meta = ObjectPoints {
            source: String::new(),
            index: 7,
            objects: vec![entry(0, 0, 3), entry(2, 3, 2)],
        };
        let points = [
            [0.0, 0.0, 1.0],
            [2.0, 0.0, 5.0],
            [1.0, 3.0, 2.0],
            [4.0, 4.0, 9.0],
            [6.0, 4.0, 9.0],
        ];
        let s = summarise_points(&meta, &points, "detect.oracle", 3);
        assert_eq!((s.index, s.detections, s.objects.len()), (7, 3, 2));
        assert_eq!(s.objects[0].median_z, 2.0);
        assert_eq!(s.objects[0].centroid, [1.0, 1.0, 8.0 / 3.0]);
        assert_eq!(s.objects[1].detection, 2);
        assert_eq!(s.objects[1].centroid, [5.0, 4.0, 9.0]);
        assert_eq!(s.objects[1].median_z, 9.0);
    }
}
