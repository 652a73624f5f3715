//! Greedy class-wise non-maximum suppression.

use sm_messages::Detection;

/// Intersection over union of two `[x1, y1, x2, y2]` boxes.
pub fn iou(a: [f32; 4], b: [f32; 4]) -> f32 {
    let iw = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let ih = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = iw * ih;
    let area = |r: [f32; 4]| (r[2] - r[0]).max(0.0) * (r[3] - r[1]).max(0.0);
    let union = area(a) + area(b) - inter;
    if union <= 0.0 {
        0.0
    } else {
        inter / union
    }
}

/// Keeps the best box of every same-label cluster; result sorted by score, best first.
pub fn nms_per_class(mut candidates: Vec<Detection>, iou_threshold: f32) -> Vec<Detection> {
    candidates.sort_by(|a, b| b.score.total_cmp(&a.score));
    let mut kept: Vec<Detection> = Vec::new();
    for candidate in candidates {
        let suppressed = kept
            .iter()
            .any(|k| k.label == candidate.label && iou(k.bbox, candidate.bbox) > iou_threshold);
        if !suppressed {
            kept.push(candidate);
        }
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;

    fn det(bbox: [f32; 4], label: &str, score: f32) -> Detection {
        Detection {
            bbox,
            label: label.to_string(),
            score,
        }
    }

    #[test]
    fn iou_of_half_overlapping_boxes() {
        assert!((iou([0.0, 0.0, 2.0, 1.0], [1.0, 0.0, 3.0, 1.0]) - 1.0 / 3.0).abs() < 1e-6);
        assert_eq!(iou([0.0, 0.0, 1.0, 1.0], [2.0, 2.0, 3.0, 3.0]), 0.0);
    }

    #[test]
    fn suppresses_only_same_label_overlaps() {
        let out = nms_per_class(
            vec![
                det([0.0, 0.0, 10.0, 10.0], "cup", 0.5),
                det([1.0, 1.0, 10.0, 10.0], "cup", 0.9),
                det([1.0, 1.0, 10.0, 10.0], "bowl", 0.4),
                det([50.0, 50.0, 60.0, 60.0], "cup", 0.3),
            ],
            0.5,
        );
        let summary: Vec<(&str, f32)> = out.iter().map(|d| (d.label.as_str(), d.score)).collect();
        assert_eq!(summary, vec![("cup", 0.9), ("bowl", 0.4), ("cup", 0.3)]);
    }
}
