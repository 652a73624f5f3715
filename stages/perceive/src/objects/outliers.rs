//! Robust outlier removal for one object's points: distances to the median point beyond
//! `k` median absolute deviations are dropped (mask bleed onto the background, flying pixels
//! at depth edges). O(n log n), no neighbour search.

/// Keeps the points within `median + k * 1.4826 * MAD` of the median distance to the
/// coordinate-wise median point.
pub fn remove_outliers(points: &[[f32; 3]], k: f32) -> Vec<[f32; 3]> {
    if points.len() < 8 {
        return points.to_vec();
    }
    let median_of = |mut v: Vec<f32>| -> f32 {
        v.sort_by(f32::total_cmp);
        v[v.len() / 2]
    };
    let centre: [f32; 3] =
        std::array::from_fn(|a| median_of(points.iter().map(|p| p[a]).collect()));
    let dist = |p: &[f32; 3]| {
        ((p[0] - centre[0]).powi(2) + (p[1] - centre[1]).powi(2) + (p[2] - centre[2]).powi(2))
            .sqrt()
    };
    let distances: Vec<f32> = points.iter().map(dist).collect();
    let med = median_of(distances.clone());
    let mad = median_of(distances.iter().map(|d| (d - med).abs()).collect());
    let limit = med + k * 1.4826 * mad.max(1e-4);
    points
        .iter()
        .zip(&distances)
        .filter(|(_, d)| **d <= limit)
        .map(|(p, _)| *p)
        .collect()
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
}
