//! Robust outlier removal for one object's points: distances to the median point beyond
//! `k` median absolute deviations are dropped (mask bleed onto the background, flying pixels
//! at depth edges). O(n log n), no neighbour search.
//!
//! The medians are weighted by the surface each point stands for (z², a pixel's footprint
//! at depth z), not counted per pixel: an object seen along its length (a bathtub, a sofa,
//! a long table) puts most of its pixels on its near end, and per-pixel statistics took its
//! far end for the tail and cut it (on one layout's bathtub, 73 % of the points beyond
//! 0.3 m of its far half went, and the fused box was 1.10 m long against 1.58 m).

/// Keeps the points within `median + k * 1.4826 * MAD` of the median distance to the
/// coordinate-wise median point, every median weighted by z².
pub fn remove_outliers(points: &[[f32; 3]], k: f32) -> Vec<[f32; 3]> {
    if points.len() < 8 {
        return points.to_vec();
    }
    let weights: Vec<f32> = points.iter().map(|p| p[2] * p[2]).collect();
    let centre: [f32; 3] = std::array::from_fn(|a| {
        weighted_median(&points.iter().map(|p| p[a]).collect::<Vec<_>>(), &weights)
    });
    let dist = |p: &[f32; 3]| {
        ((p[0] - centre[0]).powi(2) + (p[1] - centre[1]).powi(2) + (p[2] - centre[2]).powi(2))
            .sqrt()
    };
    let distances: Vec<f32> = points.iter().map(dist).collect();
    let med = weighted_median(&distances, &weights);
    let deviations: Vec<f32> = distances.iter().map(|d| (d - med).abs()).collect();
    let mad = weighted_median(&deviations, &weights);
    let limit = med + k * 1.4826 * mad.max(1e-4);
    points
        .iter()
        .zip(&distances)
        .filter(|(_, d)| **d <= limit)
        .map(|(p, _)| *p)
        .collect()
}

/// The smallest value with at least half the total weight at or below it (the plain median
/// when all weights are equal; non-positive or non-finite weights count as zero, and with no
/// weight at all every value counts once).
pub fn weighted_median(values: &[f32], weights: &[f32]) -> f32 {
    let w = |i: usize| {
        let x = weights.get(i).copied().unwrap_or(0.0);
        if x.is_finite() && x > 0.0 {
            x
        } else {
            0.0
        }
    };
    let mut order: Vec<usize> = (0..values.len()).collect();
    order.sort_by(|&a, &b| values[a].total_cmp(&values[b]));
    let total: f64 = (0..values.len()).map(|i| f64::from(w(i))).sum();
    if total <= 0.0 {
        return values[order[order.len() / 2]];
    }
    let mut acc = 0.0;
    for &i in &order {
        acc += f64::from(w(i));
        if acc >= 0.5 * total {
            return values[i];
        }
    }
    values[order[order.len() - 1]]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn far_points_are_dropped_and_the_cluster_kept() {
        let mut points: Vec<[f32; 3]> = (0..100)
            .map(|i| [(i % 10) as f32 * 0.01, (i / 10) as f32 * 0.01, 2.0])
            .collect();
        points.push([0.05, 0.05, 6.0]);
        points.push([3.0, 0.0, 2.0]);
        let kept = remove_outliers(&points, 3.0);
        assert_eq!(kept.len(), 100);
    }

    #[test]
    fn weighted_median_of_equal_and_skewed_weights() {
        assert_eq!(weighted_median(&[3.0, 1.0, 2.0], &[1.0, 1.0, 1.0]), 2.0);
        assert_eq!(weighted_median(&[3.0, 1.0, 2.0], &[10.0, 1.0, 1.0]), 3.0);
        assert_eq!(weighted_median(&[3.0, 1.0, 2.0], &[0.0, 0.0, 0.0]), 2.0);
    }

    /// A 1.6 m floor-level surface seen along its length from 1 m away: one pixel row per
    /// 1° of the view ray, so the near end has most of the pixels. Per-pixel statistics cut
    /// its far end; surface-weighted ones keep it and still drop a wall 1.5 m behind.
    #[test]
    fn the_far_end_of_an_object_seen_along_its_length_is_kept() {
        let camera_height = 1.0f32;
        let mut points = Vec::new();
        for row in 0..400 {
            let angle = (20.0 + 0.1 * row as f32).to_radians();
            // Ground distance of this ray's hit, keeping those on the object (1 to 2.6 m).
            let d = camera_height / angle.tan();
            if !(1.0..=2.6).contains(&d) {
                continue;
            }
            for col in 0..20 {
                points.push([(col as f32 - 10.0) * 0.02, camera_height, d]);
            }
        }
        let far_end = points.iter().filter(|p| p[2] > 2.3).count();
        assert!(far_end > 0);
        for z in [4.1f32, 4.2] {
            for col in 0..5 {
                points.push([(col as f32 - 2.0) * 0.02, 0.0, z]);
            }
        }
        let kept = remove_outliers(&points, 3.0);
        assert_eq!(kept.iter().filter(|p| p[2] > 4.0).count(), 0);
        assert_eq!(kept.iter().filter(|p| p[2] > 2.3).count(), far_end);
    }
}
