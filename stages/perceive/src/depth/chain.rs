//! Scales that agree across key frames. A monocular model's scale drifts from frame to
//! frame, and each frame's own known-height scale is only as good as the detector's boxes
//! and the height prior (±10 % and more); two views of one surface that disagree by a few
//! per cent in scale are refused by alignment's view check. Two frames that see the same
//! points fix the ratio of their scales much more tightly than either frame alone: a
//! similarity (scale, rotation, translation) fitted to their matched points gives it. Those
//! ratios, chained over the key frames, make the scales consistent, and the frames'
//! known-height scales, all together, set their common level.

use nalgebra::{DMatrix, DVector, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sm_geometry::kabsch::{fit_similarity, SimilarityFit};
use sm_geometry::DisjointSets;

/// How a pair's scale ratio is fitted and when it is trusted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RatioParams {
    /// A match is an inlier when the fitted similarity puts its point within this share of
    /// its depth of the other frame's point (the model's depth is smooth, not exact).
    pub inlier_share_of_depth: f64,
    /// Fewer inliers than this, or than `min_inlier_ratio` of the matches, and the pair
    /// says nothing (frames that do not see the same surfaces).
    pub min_inliers: usize,
    pub min_inlier_ratio: f64,
    pub iterations: usize,
}

impl Default for RatioParams {
    fn default() -> Self {
        RatioParams {
            inlier_share_of_depth: 0.06,
            min_inliers: 30,
            min_inlier_ratio: 0.3,
            iterations: 300,
        }
    }
}

/// `ln(s_a / s_b)`: the scale that frame `a`'s depth needs against frame `b`'s for their
/// matched points to be one rigid scene, with the inlier count it rests on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScaleRatio {
    pub log_ratio: f64,
    pub inliers: usize,
    pub matches: usize,
}

/// The scale ratio of two frames from their matched points (each in its own camera frame,
/// in its own relative units): RANSAC over similarities `b ≈ s R a + t`, refitted on the
/// inliers; `s` is `s_a / s_b`. `None` when too few matches agree.
pub fn scale_ratio(a: &[Vector3<f64>], b: &[Vector3<f64>], p: &RatioParams) -> Option<ScaleRatio> {
    let n = a.len().min(b.len());
    if n < p.min_inliers.max(3) {
        return None;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(n as u64);
    let mut best: Vec<usize> = Vec::new();
    for _ in 0..p.iterations {
        let pick = [
            rng.random_range(0..n),
            rng.random_range(0..n),
            rng.random_range(0..n),
        ];
        if pick[0] == pick[1] || pick[1] == pick[2] || pick[0] == pick[2] {
            continue;
        }
        let Some(sim) = umeyama(&pick.map(|k| (a[k], b[k]))) else {
            continue;
        };
        let inliers = inliers_of(&sim, a, b, p.inlier_share_of_depth);
        if inliers.len() > best.len() {
            best = inliers;
        }
    }
    let refit: Vec<_> = best.iter().map(|&k| (a[k], b[k])).collect();
    let sim = umeyama(&refit)?;
    let inliers = inliers_of(&sim, a, b, p.inlier_share_of_depth).len();
    let trusted = inliers >= p.min_inliers && inliers as f64 >= p.min_inlier_ratio * n as f64;
    (trusted && sim.scale > 0.0).then(|| ScaleRatio {
        log_ratio: sim.scale.ln(),
        inliers,
        matches: n,
    })
}

type Similarity = SimilarityFit;

fn inliers_of(sim: &Similarity, a: &[Vector3<f64>], b: &[Vector3<f64>], share: f64) -> Vec<usize> {
    (0..a.len().min(b.len()))
        .filter(|&k| (sim.apply(&a[k]) - b[k]).norm() <= share * b[k].z.abs())
        .collect()
}

/// [`fit_similarity`] of point pairs `(a, b)`.
fn umeyama(pairs: &[(Vector3<f64>, Vector3<f64>)]) -> Option<Similarity> {
    let (a, b): (Vec<Point3<f64>>, Vec<Point3<f64>>) = pairs
        .iter()
        .map(|(a, b)| (Point3::from(*a), Point3::from(*b)))
        .unzip();
    fit_similarity(&a, &b)
}

/// One frame's metres: the chained scale, with what it rests on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChainedScale {
    pub scale: f64,
    /// Key frames this one is joined to by trusted ratios, itself included.
    pub group: usize,
    /// Known-height scales among them.
    pub anchors: usize,
}

/// Relative weight of one pair's ratio against one frame's known-height scale: a ratio
/// rests on tens of matched points, a known-height scale on one or two boxes and a prior
/// of typical heights (about 3 % against about 15 % error: (0.15 / 0.03)^2).
pub const RATIO_WEIGHT: f64 = 25.0;

/// Scales for `own.len()` frames from each frame's own known-height scale (`None`
/// without one) and trusted ratios `(a, b, ln(s_a / s_b))` between frame positions:
/// least squares in log scale. A group of joined frames with no known-height scale among
/// them takes the median of all known-height scales. `None` when no frame has one.
pub fn chain_scales(
    own: &[Option<f64>],
    ratios: &[(usize, usize, f64)],
) -> Option<Vec<ChainedScale>> {
    let n = own.len();
    let mut logs: Vec<f64> = own
        .iter()
        .flatten()
        .filter(|s| **s > 0.0)
        .map(|s| s.ln())
        .collect();
    logs.sort_by(f64::total_cmp);
    let median = *logs.get(logs.len() / 2)?;
    let groups = groups_of(n, ratios);
    let mut normal = DMatrix::<f64>::zeros(n, n);
    let mut rhs = DVector::<f64>::zeros(n);
    for &(a, b, c) in ratios.iter().filter(|r| r.0 < n && r.1 < n && r.0 != r.1) {
        normal[(a, a)] += RATIO_WEIGHT;
        normal[(b, b)] += RATIO_WEIGHT;
        normal[(a, b)] -= RATIO_WEIGHT;
        normal[(b, a)] -= RATIO_WEIGHT;
        rhs[a] += RATIO_WEIGHT * c;
        rhs[b] -= RATIO_WEIGHT * c;
    }
    let anchors: Vec<usize> = (0..n)
        .map(|i| {
            (0..n)
                .filter(|&j| groups[j] == groups[i] && own[j].is_some_and(|s| s > 0.0))
                .count()
        })
        .collect();
    for i in 0..n {
        let (target, weight) = match own[i].filter(|s| *s > 0.0) {
            Some(s) => (s.ln(), 1.0),
            // Unanchored groups float: pin them (gently) to the walk's median.
            None if anchors[i] == 0 => (median, 1.0),
            None => (median, 1e-6),
        };
        normal[(i, i)] += weight;
        rhs[i] += weight * target;
    }
    let x = normal.cholesky()?.solve(&rhs);
    Some(
        (0..n)
            .map(|i| ChainedScale {
                scale: x[i].exp(),
                group: groups.iter().filter(|&&g| g == groups[i]).count(),
                anchors: anchors[i],
            })
            .collect(),
    )
}

/// Connected components of the ratio graph, as a component id per frame.
fn groups_of(n: usize, ratios: &[(usize, usize, f64)]) -> Vec<usize> {
    let mut sets = DisjointSets::new(n);
    for &(a, b, _) in ratios.iter().filter(|r| r.0 < n && r.1 < n) {
        sets.union(a, b);
    }
    (0..n).map(|i| sets.find(i)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, Vector3};

    /// Points of a room-like scene in front of a camera, seen by a second camera moved and
    /// turned, each in its own units (`scale_*`: metres per unit).
    fn two_views(
        scale_a: f64,
        scale_b: f64,
        outliers: usize,
    ) -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
        let b_from_a = Rotation3::from_euler_angles(0.05, 0.3, -0.02);
        let t = Vector3::new(0.4, -0.05, 0.2);
        let mut a = Vec::new();
        let mut b = Vec::new();
        for k in 0..80 {
            let p = Vector3::new(
                (k % 9) as f64 * 0.3 - 1.2,
                (k % 5) as f64 * 0.25 - 0.5,
                2.0 + (k % 7) as f64 * 0.4,
            );
            a.push(p / scale_a);
            b.push((b_from_a * p + t) / scale_b);
        }
        for k in 0..outliers {
            a.push(Vector3::new(k as f64 * 0.1, 0.3, 3.0));
            b.push(Vector3::new(-(k as f64) * 0.2, -0.4, 1.5 + k as f64 * 0.05));
        }
        (a, b)
    }

    #[test]
    fn the_ratio_of_two_scales_is_recovered_through_outliers() {
        // Depth of a in units where metres = 2.0 * value, of b where metres = 2.5 * value.
        let (a, b) = two_views(2.0, 2.5, 30);
        let r = scale_ratio(&a, &b, &RatioParams::default()).expect("trusted");
        assert!((r.log_ratio - (2.0f64 / 2.5).ln()).abs() < 1e-9, "{r:?}");
        assert_eq!((r.inliers, r.matches), (80, 110));
    }

    #[test]
    fn unrelated_points_give_no_ratio() {
        let (a, _) = two_views(1.0, 1.0, 0);
        let b: Vec<_> = (0..80)
            .map(|k| {
                Vector3::new(
                    ((k * 37) % 11) as f64 * 0.4,
                    ((k * 13) % 7) as f64 * 0.3,
                    1.0 + ((k * 7) % 5) as f64,
                )
            })
            .collect();
        assert_eq!(scale_ratio(&a, &b, &RatioParams::default()), None);
    }

    #[test]
    fn chained_ratios_share_one_level_set_by_all_known_heights() {
        // True metres per unit: 1.0, 1.1, 0.9, 1.2. Known heights say 1.0·1.1, 1.1·0.9,
        // 0.9·1.0 (±10 %), none for the last; ratios are exact.
        let truth: [f64; 4] = [1.0, 1.1, 0.9, 1.2];
        let own = [Some(1.1), Some(0.99), Some(0.9), None];
        let ratios: Vec<_> = (0..3)
            .map(|i| (i, i + 1, (truth[i] / truth[i + 1]).ln()))
            .collect();
        let s = chain_scales(&own, &ratios).expect("scales");
        // Consistent: every ratio holds exactly...
        for i in 0..3 {
            assert!(
                ((s[i].scale / s[i + 1].scale) - truth[i] / truth[i + 1]).abs() < 0.01,
                "{s:?}"
            );
        }
        // ...and the level is the known heights' geometric mean error (1.1·0.9·1.0)^(1/3).
        let level = (1.1f64 * 0.9 * 1.0).powf(1.0 / 3.0);
        assert!((s[0].scale / truth[0] - level).abs() < 0.01, "{s:?}");
        assert!(s.iter().all(|c| c.group == 4 && c.anchors == 3));
    }

    #[test]
    fn a_frame_joined_to_nothing_keeps_its_own_scale_or_the_median() {
        let own = [Some(2.0), Some(3.0), None, Some(4.0)];
        let s = chain_scales(&own, &[]).expect("scales");
        let scales: Vec<f64> = s.iter().map(|c| (c.scale * 1e6).round() / 1e6).collect();
        assert_eq!(scales, vec![2.0, 3.0, 3.0, 4.0]);
        assert!(s.iter().all(|c| c.group == 1));
        assert_eq!(chain_scales(&[None, None], &[]), None);
    }
}
