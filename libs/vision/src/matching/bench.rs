//! `smrun bench match`: XFeat on a rectified stereo pair, scored against ground-truth
//! disparity (left image, `x_right = x_left - d`, non-finite = unknown).

use std::path::Path;
use std::time::Instant;

use serde::Serialize;

use super::npz::read_npz_f32;
use super::xfeat::{XFeat, XFeatConfig};
use crate::error::{input, Result};
use crate::image_io::load_rgb;

/// The benchmark's JSON line.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BenchMatch {
    pub matches: usize,
    /// Median |(x_left - x_right) - d_gt| over matches with ground truth; `null` without it.
    pub median_disparity_error_px: Option<f64>,
    /// Fraction of scored matches within 3 px.
    pub within_3px: Option<f64>,
    /// Median wall time of one pair (features of both frames + matching), warm, ms.
    pub ms: f64,
}

/// Runs XFeat on the pair `repeats` times after one warm-up run (at least once).
pub fn bench_match(
    left: &Path,
    right: &Path,
    disparity: Option<&Path>,
    config: XFeatConfig,
    repeats: usize,
) -> Result<BenchMatch> {
    let (left, right) = (load_rgb(left)?, load_rgb(right)?);
    let truth = disparity.map(|p| read_npz_f32(p, "arr_0")).transpose()?;
    if let Some(t) = &truth {
        if t.shape != [left.height as usize, left.width as usize] {
            return Err(input(format!(
                "disparity shape {:?} does not match the {}x{} left image",
                t.shape, left.width, left.height
            )));
        }
    }
    let mut xfeat = XFeat::load(config)?;
    let (mut a, mut b, mut matches) = xfeat.match_frames(&left, &right, None)?;
    let mut times = Vec::new();
    for _ in 0..repeats.max(1) {
        let start = Instant::now();
        (a, b, matches) = xfeat.match_frames(&left, &right, None)?;
        times.push(start.elapsed().as_secs_f64() * 1000.0);
    }
    times.sort_by(f64::total_cmp);
    let (mut median, mut within) = (None, None);
    if let Some(t) = &truth {
        let mut errors: Vec<f64> = matches
            .iter()
            .filter_map(|m| {
                let (pl, pr) = (a.keypoints[m.a], b.keypoints[m.b]);
                let (x, y) = (pl[0].round() as usize, pl[1].round() as usize);
                let d = *t.data.get(y * left.width as usize + x)?;
                d.is_finite()
                    .then(|| (f64::from(pl[0] - pr[0]) - f64::from(d)).abs())
            })
            .collect();
        errors.sort_by(f64::total_cmp);
        if !errors.is_empty() {
            median = Some(errors[errors.len() / 2]);
            within =
                Some(errors.iter().filter(|e| **e <= 3.0).count() as f64 / errors.len() as f64);
        }
    }
    Ok(BenchMatch {
        matches: matches.len(),
        median_disparity_error_px: median,
        within_3px: within,
        ms: times[times.len() / 2],
    })
}
