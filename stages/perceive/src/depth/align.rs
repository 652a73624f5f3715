//! Per-frame alignment of relative depth to metres against whatever metric cue the graph
//! provides. Relative depth is fitted as `z = s*p + t`, relative disparity as
//! `1/z = s*p + t` (the affine-invariant form monocular models are trained in). A single
//! cue (known object size) fixes the scale only.

use super::{DepthMap, OutputKind};
use crate::error::{input, Result};

/// Farther than this is treated as invalid after alignment.
const MAX_DEPTH_M: f64 = 100.0;
/// Fewer samples than this: fit the scale only.
const MIN_AFFINE_SAMPLES: usize = 16;

/// A metric reference for one frame.
#[derive(Debug, Clone, Copy)]
pub enum MetricCue<'a> {
    /// Metric depth at some pixels: `(x, y, metres)`.
    Sparse(&'a [(u32, u32, f32)]),
    /// A metric map of the same size (0 = invalid), e.g. a sensor frame with holes.
    Dense(&'a DepthMap),
    /// An object of known real height in a box: `z ~= fy * height_m / box height`.
    KnownHeight {
        bbox: [f32; 4],
        height_m: f32,
        fy: f32,
    },
}

/// The fitted transform and how well it explains the cue.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Alignment {
    pub scale: f64,
    pub shift: f64,
    pub samples: usize,
    /// Median |aligned - cue| over the samples used, metres.
    pub median_abs_error_m: f64,
}

/// Metric depth from `prediction` and the cue. Metric predictions pass through unchanged.
pub fn align_depth(prediction: &DepthMap, cue: &MetricCue<'_>) -> Result<(DepthMap, Alignment)> {
    if prediction.kind == OutputKind::Metric {
        let samples = prediction.values.iter().filter(|v| **v > 0.0).count();
        let alignment = Alignment {
            scale: 1.0,
            shift: 0.0,
            samples,
            median_abs_error_m: 0.0,
        };
        return Ok((prediction.clone(), alignment));
    }
    let pairs = cue_pairs(prediction, cue)?;
    let to_target = |z: f64| match prediction.kind {
        OutputKind::RelativeDisparity => 1.0 / z,
        _ => z,
    };
    let targets: Vec<(f64, f64)> = pairs.iter().map(|&(p, z)| (p, to_target(z))).collect();
    let scale_only =
        matches!(cue, MetricCue::KnownHeight { .. }) || targets.len() < MIN_AFFINE_SAMPLES;
    let (mut s, mut t) = fit(&targets, scale_only)
        .ok_or_else(|| input("metric cue gives no usable sample for alignment"))?;
    // One trimming round: refit on the 80% best-explained samples (holes, edges, reflections).
    if targets.len() >= MIN_AFFINE_SAMPLES {
        let mut residuals: Vec<(f64, usize)> = targets
            .iter()
            .enumerate()
            .map(|(i, &(p, y))| ((s * p + t - y).abs(), i))
            .collect();
        residuals.sort_by(|a, b| a.0.total_cmp(&b.0));
        let keep: Vec<(f64, f64)> = residuals[..(residuals.len() * 4 / 5).max(2)]
            .iter()
            .map(|&(_, i)| targets[i])
            .collect();
        if let Some(refit) = fit(&keep, scale_only) {
            (s, t) = refit;
        }
    }
    let metric = |p: f64| -> f32 {
        let y = s * p + t;
        let z = match prediction.kind {
            OutputKind::RelativeDisparity => {
                if y > 0.0 {
                    1.0 / y
                } else {
                    0.0
                }
            }
            _ => y,
        };
        if z > 0.0 && z < MAX_DEPTH_M && z.is_finite() {
            z as f32
        } else {
            0.0
        }
    };
    let values: Vec<f32> = prediction
        .values
        .iter()
        .map(|&p| metric(f64::from(p)))
        .collect();
    let mut errors: Vec<f64> = pairs
        .iter()
        .map(|&(p, z)| (f64::from(metric(p)) - z).abs())
        .collect();
    errors.sort_by(f64::total_cmp);
    let alignment = Alignment {
        scale: s,
        shift: t,
        samples: pairs.len(),
        median_abs_error_m: errors[errors.len() / 2],
    };
    let map = DepthMap {
        width: prediction.width,
        height: prediction.height,
        values,
        kind: OutputKind::Metric,
    };
    Ok((map, alignment))
}

/// `(prediction, metric z)` pairs.
fn cue_pairs(prediction: &DepthMap, cue: &MetricCue<'_>) -> Result<Vec<(f64, f64)>> {
    let valid = |p: f32, z: f32| p.is_finite() && z.is_finite() && z > 0.0;
    let mut pairs = Vec::new();
    match cue {
        MetricCue::Sparse(points) => {
            for &(x, y, z) in points.iter() {
                if let Some(p) = prediction.at(x, y) {
                    if valid(p, z) {
                        pairs.push((f64::from(p), f64::from(z)));
                    }
                }
            }
        }
        MetricCue::Dense(map) => {
            if map.width != prediction.width || map.height != prediction.height {
                return Err(input(format!(
                    "metric map is {}x{}, prediction {}x{}",
                    map.width, map.height, prediction.width, prediction.height
                )));
            }
            // Every 4th pixel each way is plenty for two parameters.
            for y in (0..map.height).step_by(4) {
                for x in (0..map.width).step_by(4) {
                    if let (Some(p), Some(z)) = (prediction.at(x, y), map.at(x, y)) {
                        if valid(p, z) {
                            pairs.push((f64::from(p), f64::from(z)));
                        }
                    }
                }
            }
        }
        MetricCue::KnownHeight { bbox, height_m, fy } => {
            let box_h = bbox[3] - bbox[1];
            if !(box_h > 1.0 && *height_m > 0.0 && *fy > 0.0) {
                return Err(input(format!(
                    "known-height cue needs a box taller than 1 px, got {bbox:?}"
                )));
            }
            let z = fy * height_m / box_h;
            // The central half of the box: the object, not its surroundings.
            let (w4, h4) = ((bbox[2] - bbox[0]) / 4.0, box_h / 4.0);
            let mut inside: Vec<f64> = Vec::new();
            for y in (bbox[1] + h4).max(0.0) as u32..(bbox[3] - h4).max(0.0) as u32 {
                for x in (bbox[0] + w4).max(0.0) as u32..(bbox[2] - w4).max(0.0) as u32 {
                    if let Some(p) = prediction.at(x, y).filter(|p| p.is_finite()) {
                        inside.push(f64::from(p));
                    }
                }
            }
            if !inside.is_empty() {
                inside.sort_by(f64::total_cmp);
                pairs.push((inside[inside.len() / 2], f64::from(z)));
            }
        }
    }
    if pairs.is_empty() {
        return Err(input("metric cue gives no usable sample for alignment"));
    }
    Ok(pairs)
}

/// Least squares `y = s*p + t` (or `y = s*p`).
fn fit(samples: &[(f64, f64)], scale_only: bool) -> Option<(f64, f64)> {
    let n = samples.len() as f64;
    if samples.is_empty() {
        return None;
    }
    if scale_only || samples.len() < 2 {
        let pp: f64 = samples.iter().map(|(p, _)| p * p).sum();
        let py: f64 = samples.iter().map(|(p, y)| p * y).sum();
        return (pp > 0.0).then(|| (py / pp, 0.0));
    }
    let (mp, my) = (
        samples.iter().map(|s| s.0).sum::<f64>() / n,
        samples.iter().map(|s| s.1).sum::<f64>() / n,
    );
    let var: f64 = samples.iter().map(|(p, _)| (p - mp).powi(2)).sum();
    if var <= f64::EPSILON * n {
        return fit(samples, true);
    }
    let cov: f64 = samples.iter().map(|(p, y)| (p - mp) * (y - my)).sum();
    let s = cov / var;
    Some((s, my - s * mp))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn disparity_map(truth: &[f32]) -> DepthMap {
        // A model output 3 * (1/z) + 0.5, as an affine-invariant disparity model gives.
        DepthMap {
            width: truth.len() as u32,
            height: 1,
            values: truth.iter().map(|z| 3.0 / z + 0.5).collect(),
            kind: OutputKind::RelativeDisparity,
        }
    }

    #[test]
    fn disparity_with_scale_and_shift_is_recovered_from_sparse_depth() {
        let truth: Vec<f32> = (0..40).map(|i| 1.0 + i as f32 * 0.1).collect();
        let pred = disparity_map(&truth);
        let mut sparse: Vec<(u32, u32, f32)> = (0..40)
            .step_by(2)
            .map(|i| (i, 0, truth[i as usize]))
            .collect();
        sparse[3].2 = 50.0; // one wild sensor reading
        let (map, a) = align_depth(&pred, &MetricCue::Sparse(&sparse)).expect("aligned");
        for (z, t) in map.values.iter().zip(&truth) {
            assert!((z - t).abs() < 1e-3, "{z} vs {t}");
        }
        assert!(a.median_abs_error_m < 1e-3);
    }

    #[test]
    fn known_height_fixes_scale_of_relative_depth() {
        // Relative depth = z / 4 everywhere; a 1 m tall object 100 px tall at fy 500 => z = 5.
        let pred = DepthMap {
            width: 20,
            height: 200,
            values: vec![1.25; 4000],
            kind: OutputKind::RelativeDepth,
        };
        let cue = MetricCue::KnownHeight {
            bbox: [0.0, 50.0, 20.0, 150.0],
            height_m: 1.0,
            fy: 500.0,
        };
        let (map, a) = align_depth(&pred, &cue).expect("aligned");
        assert!((a.scale - 4.0).abs() < 1e-9);
        assert!((map.values[0] - 5.0).abs() < 1e-5);
    }

    #[test]
    fn no_usable_cue_is_an_error() {
        let pred = disparity_map(&[1.0, 2.0]);
        assert!(align_depth(&pred, &MetricCue::Sparse(&[(9, 9, 1.0)])).is_err());
    }
}
