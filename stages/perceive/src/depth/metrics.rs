//! Monocular depth against sensor depth: the standard error figures, and the walk-wide
//! affine fit that tells how far one scale for a whole video is from a scale per frame.

/// Depth error over the pixels where both maps have a value.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct DepthScores {
    /// Mean |pred - truth| / truth.
    pub abs_rel: f64,
    /// Share of pixels with max(pred / truth, truth / pred) < 1.25.
    pub delta1: f64,
    pub pixels: usize,
}

/// Scores of `pred` against `truth` (metres, 0 = no value) over pixels where both are
/// positive and `truth <= max_m`; `None` when there is no such pixel or the lengths differ.
pub fn depth_scores(pred: &[f32], truth: &[f32], max_m: f32) -> Option<DepthScores> {
    if pred.len() != truth.len() {
        return None;
    }
    let (mut rel, mut good, mut n) = (0.0f64, 0usize, 0usize);
    for (&p, &t) in pred.iter().zip(truth) {
        if p > 0.0 && t > 0.0 && t <= max_m {
            let (p, t) = (p as f64, t as f64);
            rel += (p - t).abs() / t;
            good += usize::from((p / t).max(t / p) < 1.25);
            n += 1;
        }
    }
    (n > 0).then(|| DepthScores {
        abs_rel: rel / n as f64,
        delta1: good as f64 / n as f64,
        pixels: n,
    })
}

/// Least-squares `truth ≈ scale * pred + shift` over `(pred, truth)` pairs; `None` for
/// fewer than two distinct predictions.
pub fn fit_affine(pairs: &[(f64, f64)]) -> Option<(f64, f64)> {
    let n = pairs.len() as f64;
    if pairs.len() < 2 {
        return None;
    }
    let (sx, sy) = pairs
        .iter()
        .fold((0.0, 0.0), |(a, b), (x, y)| (a + x, b + y));
    let (mx, my) = (sx / n, sy / n);
    let (mut sxx, mut sxy) = (0.0, 0.0);
    for (x, y) in pairs {
        sxx += (x - mx) * (x - mx);
        sxy += (x - mx) * (y - my);
    }
    if sxx <= f64::EPSILON * n {
        return None;
    }
    let scale = sxy / sxx;
    Some((scale, my - scale * mx))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scores_of_a_map_off_by_ten_percent_and_with_holes() {
        let truth = [1.0f32, 2.0, 0.0, 4.0, 9.0];
        let pred = [1.1f32, 2.2, 3.0, 4.4, 0.0];
        let s = depth_scores(&pred, &truth, 5.0).unwrap();
        assert_eq!(s.pixels, 3);
        assert!((s.abs_rel - 0.1).abs() < 1e-6);
        assert_eq!(s.delta1, 1.0);
        let far = [2.0f32, 2.0, 0.0, 4.0, 9.0];
        let s = depth_scores(&far, &truth, 5.0).unwrap();
        assert!((s.delta1 - 2.0 / 3.0).abs() < 1e-12);
        assert!(depth_scores(&pred[..2], &truth, 5.0).is_none());
        assert!(depth_scores(&[0.0], &[1.0], 5.0).is_none());
    }

    #[test]
    fn the_affine_fit_recovers_scale_and_shift() {
        let pairs: Vec<(f64, f64)> = (0..10).map(|i| (i as f64, 0.5 * i as f64 + 2.0)).collect();
        let (s, t) = fit_affine(&pairs).unwrap();
        assert!((s - 0.5).abs() < 1e-12 && (t - 2.0).abs() < 1e-12);
        assert!(fit_affine(&[(1.0, 1.0), (1.0, 2.0)]).is_none());
    }
}

/// Typical real heights of COCO classes whose height varies little, metres: a prior for
/// recovering a monocular model's scale without a depth sensor. Tables and chairs follow
/// office and dining furniture norms (seat-back chairs 0.80–0.90 m, tables 0.72–0.76 m).
pub const KNOWN_HEIGHTS_M: &[(&str, f32)] = &[
    ("chair", 0.85),
    ("couch", 0.85),
    ("dining table", 0.75),
    ("toilet", 0.75),
    ("refrigerator", 1.75),
    ("person", 1.70),
];

/// Boxes this close to the image border are cut objects: too short for a height cue.
pub const KNOWN_HEIGHT_BORDER_PX: f32 = 2.0;

/// The detections of [`KNOWN_HEIGHTS_M`] classes, each with its class's height.
pub fn known_height_boxes(detections: &[sm_messages::Detection]) -> Vec<([f32; 4], f32)> {
    detections
        .iter()
        .filter_map(|d| {
            KNOWN_HEIGHTS_M
                .iter()
                .find(|(l, _)| *l == d.label)
                .map(|(_, h)| (d.bbox, *h))
        })
        .collect()
}

/// The scale that turns relative depth `pred` into metres in one frame from detections of
/// objects of known height: each box that does not touch the image border (a cut box is
/// shorter than its object) gives `z = fy * height / box height` against the median
/// prediction in the central half of its box; the frame's scale is the median of `z / p`.
/// Returns the scale and the number of boxes used; `None` without a usable box.
pub fn scale_from_known_heights(
    pred: &super::DepthMap,
    boxes: &[([f32; 4], f32)],
    fy: f32,
    border_px: f32,
) -> Option<(f64, usize)> {
    let (w, h) = (pred.width as f32, pred.height as f32);
    let mut ratios: Vec<f64> = boxes
        .iter()
        .filter(|(b, height)| {
            *height > 0.0
                && b[0] > border_px
                && b[1] > border_px
                && b[2] < w - border_px
                && b[3] < h - border_px
                && b[3] - b[1] > 8.0
        })
        .filter_map(|(b, height)| {
            let z = f64::from(fy * height / (b[3] - b[1]));
            let (qw, qh) = ((b[2] - b[0]) / 4.0, (b[3] - b[1]) / 4.0);
            let mut inside: Vec<f64> = Vec::new();
            for y in (b[1] + qh) as u32..(b[3] - qh) as u32 {
                for x in (b[0] + qw) as u32..(b[2] - qw) as u32 {
                    if let Some(p) = pred.at(x, y).filter(|p| p.is_finite() && *p > 0.0) {
                        inside.push(f64::from(p));
                    }
                }
            }
            inside.sort_by(f64::total_cmp);
            inside.get(inside.len() / 2).map(|p| z / p)
        })
        .collect();
    ratios.sort_by(f64::total_cmp);
    let n = ratios.len();
    ratios.get(n / 2).map(|s| (*s, n))
}

#[cfg(test)]
mod known_height_tests {
    use super::*;
    use crate::depth::{DepthMap, OutputKind};

    #[test]
    fn a_whole_box_of_known_height_sets_the_scale_and_a_cut_one_does_not() {
        // Relative depth 2.0 everywhere; a 0.85 m chair 85 px tall at fy = 200 is 2 m away.
        let pred = DepthMap {
            width: 100,
            height: 100,
            values: vec![2.0; 100 * 100],
            kind: OutputKind::RelativeDepth,
        };
        let whole = ([20.0, 10.0, 60.0, 95.0], 0.85);
        let (s, n) = scale_from_known_heights(&pred, &[whole], 200.0, 2.0).unwrap();
        assert_eq!(n, 1);
        assert!((s - 1.0).abs() < 1e-6, "{s}");
        let cut = ([20.0, 0.0, 60.0, 95.0], 0.85);
        assert!(scale_from_known_heights(&pred, &[cut], 200.0, 2.0).is_none());
    }
}
