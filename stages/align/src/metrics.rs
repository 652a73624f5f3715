//! Alignment and fusion metrics against ground truth.

use std::collections::{BTreeMap, HashMap};

use nalgebra::{Isometry3, Point3};
use serde::Serialize;
use sm_memory::MemoryObject;

use crate::error::AlignError;
use crate::kabsch::fit_rigid;

/// Camera-centre absolute trajectory error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ate {
    /// RMSE of camera centres after the best rigid alignment, metres.
    pub rmse_m: f64,
    /// The alignment: ground-truth world from the estimate's frame.
    pub gt_from_est: Isometry3<f64>,
    /// Frames present in both trajectories.
    pub matched: usize,
}

/// ATE of camera centres: the estimate (`(frame, root_from_camera)`) is rigidly aligned to
/// ground truth (`(frame, world_from_camera)`) by Umeyama without scale (metric depth fixes
/// the scale, so a scale fit would hide scale errors), over the frames both contain.
pub fn camera_centre_ate(
    est: &[(u64, Isometry3<f64>)],
    gt: &[(u64, Isometry3<f64>)],
) -> Result<Ate, AlignError> {
    let gt_by: HashMap<u64, &Isometry3<f64>> = gt.iter().map(|(i, t)| (*i, t)).collect();
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for (i, t) in est {
        if let Some(g) = gt_by.get(i) {
            a.push(Point3::from(t.translation.vector));
            b.push(Point3::from(g.translation.vector));
        }
    }
    match a.len() {
        0 => Err(AlignError::Empty("no frame in both trajectories".into())),
        1 => Ok(Ate {
            rmse_m: 0.0,
            gt_from_est: Isometry3::translation(b[0].x - a[0].x, b[0].y - a[0].y, b[0].z - a[0].z),
            matched: 1,
        }),
        n => {
            let fit = fit_rigid(&a, &b)?;
            let sq: f64 = a
                .iter()
                .zip(&b)
                .map(|(p, q)| (fit.b_from_a * p - q).norm_squared())
                .sum();
            Ok(Ate {
                rmse_m: (sq / n as f64).sqrt(),
                gt_from_est: fit.b_from_a,
                matched: n,
            })
        }
    }
}

/// Rigid `gt_from_est` from whole poses: each camera contributes its centre and the points
/// 1 m along its forward and up axes, so that the rotation is fixed even when the camera
/// centres are (nearly) collinear, as on a straight walk. Used to compare maps; the ATE
/// itself aligns centres only, as is standard.
pub fn align_poses(
    est: &[(u64, Isometry3<f64>)],
    gt: &[(u64, Isometry3<f64>)],
) -> Result<Isometry3<f64>, AlignError> {
    let gt_by: HashMap<u64, &Isometry3<f64>> = gt.iter().map(|(i, t)| (*i, t)).collect();
    let probes = [
        Point3::origin(),
        Point3::new(0.0, 0.0, 1.0),
        Point3::new(0.0, -1.0, 0.0),
    ];
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for (i, t) in est {
        if let Some(g) = gt_by.get(i) {
            for p in &probes {
                a.push(t * p);
                b.push(*g * p);
            }
        }
    }
    if a.is_empty() {
        return Err(AlignError::Empty("no frame in both trajectories".into()));
    }
    Ok(fit_rigid(&a, &b)?.b_from_a)
}

/// One estimated object paired with a ground-truth object.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ObjectMatch {
    pub label: String,
    pub est_id: u32,
    pub gt_id: u32,
    pub error_m: f64,
    /// The estimate's centre in ground-truth coordinates, and the ground truth's.
    pub est_centre: [f64; 3],
    pub gt_centre: [f64; 3],
    /// Box sizes (m) of the estimate and of the ground truth.
    pub est_size: [f64; 3],
    pub gt_size: [f64; 3],
}

/// Pairs estimated and ground-truth objects of the same label, nearest centres first,
/// one-to-one. `gt_from_est` maps estimate (memory) coordinates into ground truth.
pub fn match_objects(
    est: &[MemoryObject],
    gt: &[MemoryObject],
    gt_from_est: &Isometry3<f64>,
) -> Vec<ObjectMatch> {
    let mut pairs = Vec::new();
    let centres: Vec<Point3<f64>> = est
        .iter()
        .map(|e| gt_from_est * Point3::from(e.bbox.centre))
        .collect();
    for (i, e) in est.iter().enumerate() {
        let c = centres[i];
        for (j, g) in gt.iter().enumerate() {
            if g.label == e.label {
                pairs.push(((c - Point3::from(g.bbox.centre)).norm(), i, j));
            }
        }
    }
    pairs.sort_by(|x, y| x.0.total_cmp(&y.0).then((x.1, x.2).cmp(&(y.1, y.2))));
    let mut used_e = vec![false; est.len()];
    let mut used_g = vec![false; gt.len()];
    let mut out = Vec::new();
    for (d, i, j) in pairs {
        if !used_e[i] && !used_g[j] {
            used_e[i] = true;
            used_g[j] = true;
            out.push(ObjectMatch {
                label: est[i].label.clone(),
                est_id: est[i].id,
                gt_id: gt[j].id,
                error_m: d,
                est_centre: centres[i].coords.into(),
                gt_centre: gt[j].bbox.centre,
                est_size: est[i].bbox.size,
                gt_size: gt[j].bbox.size,
            });
        }
    }
    out
}

/// Median (mean of the middle two for even counts); `None` when empty.
pub fn median(values: &[f64]) -> Option<f64> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    })
}

/// Per-category object counts.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CountAccuracy {
    /// label -> (estimated count, ground-truth count).
    pub per_label: BTreeMap<String, (usize, usize)>,
    /// Categories whose count is exact.
    pub exact: usize,
    /// Categories in either set (a hallucinated category counts as wrong).
    pub categories: usize,
    pub accuracy: f64,
}

/// Fraction of categories (union of both label sets) whose object count is exact.
pub fn count_accuracy(est: &[MemoryObject], gt: &[MemoryObject]) -> CountAccuracy {
    let mut per_label: BTreeMap<String, (usize, usize)> = BTreeMap::new();
    for e in est {
        per_label.entry(e.label.clone()).or_default().0 += 1;
    }
    for g in gt {
        per_label.entry(g.label.clone()).or_default().1 += 1;
    }
    let exact = per_label.values().filter(|(e, g)| e == g).count();
    let categories = per_label.len();
    CountAccuracy {
        per_label,
        exact,
        categories,
        accuracy: if categories == 0 {
            1.0
        } else {
            exact as f64 / categories as f64
        },
    }
}
