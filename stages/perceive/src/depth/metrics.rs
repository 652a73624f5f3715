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
