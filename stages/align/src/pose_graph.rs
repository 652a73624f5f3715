//! Pose-graph refinement over every verified pair, not only the tree's edges.
//!
//! The spanning tree (paper Eq. 5) composes each pose along one path, so each edge's error
//! reaches every frame below it and a frame far down the tree carries the sum. The pairs the
//! tree did not use (those aligned while verifying triangles, checking views or bridging)
//! measure the same relative poses again along other paths. A least-squares fit of all poses
//! to all of them spreads each edge's error over the loops it closes, which is how SLAM
//! back-ends remove drift. The tree stays the initial guess: a pair that disagrees with it
//! beyond a gate is left out (it is a wrong pair, or the tree is wrong there and the view
//! check is the place to find that), and a robust (Cauchy) weight keeps any pair that passes
//! the gate but still disagrees from pulling the others.

use nalgebra::{DMatrix, DVector, Isometry3, Translation3, UnitQuaternion, Vector3, Vector6};

use crate::pairwise::PairAlignment;
use crate::tree::Alignment;

/// One measured relative pose between key frames at positions `a` and `b`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Constraint {
    pub a: usize,
    pub b: usize,
    pub b_from_a: Isometry3<f64>,
    pub inliers: u32,
    pub rmse_m: f64,
    /// Translation standard deviation when known otherwise (a chain of hops composed: the
    /// hops' own, in quadrature); `None`: from `inliers` and `rmse_m` ([`pair_sigma_m`]).
    pub sigma_m: Option<f64>,
    /// Rotation standard deviation (radians) when known otherwise, used where it is above
    /// `sigma / lever_m`; `None`: `sigma / lever_m` alone.
    pub rotation_sigma_rad: Option<f64>,
}

/// Tuning of [`refine_poses`].
#[derive(Debug, Clone, PartialEq)]
pub struct PoseGraphParams {
    /// Gauss-Newton iterations at most; 0 turns the refinement off (the paper's tree).
    pub iterations: usize,
    /// A pair joins the fit when the tree's poses reproduce it within this rotation...
    pub gate_rotation_deg: f64,
    /// ...and this translation.
    pub gate_translation_m: f64,
    /// Scale of the robust (Cauchy) weight `1 / (1 + (s / scale)^2)` of a pair whose
    /// whitened residual is `s`: a pair ten scales off counts one hundredth.
    pub robust_scale: f64,
    /// A pair's translation uncertainty is this many times its inliers' standard error
    /// (`rmse / sqrt(inliers)`): the tree edges of the 16-key-frame alignment bench
    /// (docs/eval/align-xfeat.json) are off by a median 4.1 times it, because the matched
    /// points of one pair share the depth's bias and do not average it away...
    pub sigma_per_standard_error: f64,
    /// ...and never below this.
    pub min_sigma_m: f64,
    /// Loop pairs aligned for the fit beyond those the tree's checks already aligned: each
    /// aligned key frame's most similar aligned partners, up to this many per frame, that
    /// no step has tried (0: only the pairs already at hand).
    pub extra_pairs_per_frame: usize,
    /// Lever arm (m) that turns a translation uncertainty into a rotation one: matched points
    /// sit about this far from the camera, so a rotation error of `sigma / lever` moves
    /// them as much as the translation error does.
    pub lever_m: f64,
    /// Also fit to each pair of key frames consecutive in time, measured through the
    /// ordinary frames between them ([`crate::bridge::odometry_constraints`]): hops between
    /// frames a few indices apart are accurate to a tenth of a degree, so a chain of them
    /// drifts slowly, while a tree edge between two distant views can be biased by degrees
    /// with a small spread. The tree's edges anchor the loop; the chains hold it locally.
    pub odometry: bool,
    /// An odometry chain is gated this many times wider than a pair: the chains are there
    /// to pull back frames a biased tree edge carried away, which puts them beyond the
    /// pairs' gate exactly where they are needed (every hop passed the pairwise checks,
    /// and a look-alike hop is tens of degrees off).
    pub odometry_gate_factor: f64,
    /// A chain's rotation uncertainty is at least this many times its hops' own (the
    /// largest rotation standard deviation of each hop's fit, in quadrature), beside the
    /// `sigma / lever_m` every pair gets: a chain through one poorly held hop should not tilt
    /// the frames it joins. 0 = off (the default: measured in docs/RESULTS.md, not yet taken).
    pub chain_rotation_sigma_factor: f64,
}

impl Default for PoseGraphParams {
    fn default() -> Self {
        Self {
            iterations: 20,
            gate_rotation_deg: 5.0,
            gate_translation_m: 0.15,
            robust_scale: 3.0,
            extra_pairs_per_frame: 0,
            sigma_per_standard_error: 4.0,
            min_sigma_m: 0.01,
            lever_m: 2.0,
            odometry: true,
            odometry_gate_factor: 3.0,
            chain_rotation_sigma_factor: 0.0,
        }
    }
}

/// What the refinement did.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct PoseGraphReport {
    /// Pairs in the fit (tree edges included).
    pub constraints: usize,
    /// Pairs the tree's poses contradicted beyond the gate, left out.
    pub gated_out: usize,
    /// Frames whose pose the fit was free to move (aligned, not the root).
    pub free_frames: usize,
    pub iterations: usize,
    /// Sum of squared whitened residuals before and after.
    pub initial_cost: f64,
    pub final_cost: f64,
    /// Largest camera-centre move the refinement made (m).
    pub max_move_m: f64,
    /// Loop pairs aligned for the fit, and how many of them succeeded.
    pub loop_pairs_tried: usize,
    pub loop_pairs_aligned: usize,
    /// Chains through the ordinary frames between consecutive key frames offered to the fit
    /// ([`PoseGraphParams::odometry`]).
    pub odometry_constraints: usize,
}

/// The constraints of an alignment: its tree edges and every other successful pair in
/// `pairs` between aligned key frames, less the pairs the tree refused (a triangle or the
/// views contradicted them). `pairs` may hold a pair in both directions; it is used once.
pub fn constraints_of<'p>(
    alignment: &Alignment,
    pairs: impl IntoIterator<Item = (usize, usize, &'p PairAlignment)>,
) -> Vec<Constraint> {
    let n = alignment.frames.len();
    let key = |a: usize, b: usize| (a.min(b), a.max(b));
    let refused: std::collections::BTreeSet<(usize, usize)> = alignment
        .attempts
        .iter()
        .filter(|t| t.failure.is_some())
        .map(|t| key(t.a, t.b))
        .collect();
    let mut seen = std::collections::BTreeSet::new();
    let mut out = Vec::new();
    for e in &alignment.edges {
        if seen.insert(key(e.a, e.b)) {
            out.push(Constraint {
                a: e.a,
                b: e.b,
                b_from_a: e.b_from_a,
                inliers: e.inliers,
                rmse_m: e.rmse_m,
                sigma_m: None,
                rotation_sigma_rad: None,
            });
        }
    }
    for (a, b, p) in pairs {
        if a >= n || b >= n || a == b || refused.contains(&key(a, b)) {
            continue;
        }
        if alignment.root_from_camera[a].is_none() || alignment.root_from_camera[b].is_none() {
            continue;
        }
        if seen.insert(key(a, b)) {
            out.push(Constraint {
                a,
                b,
                b_from_a: p.b_from_a,
                inliers: p.inliers,
                rmse_m: p.rmse_m,
                sigma_m: None,
                rotation_sigma_rad: None,
            });
        }
    }
    out
}

/// Loop pairs worth aligning for the fit: for each aligned key frame, its most similar
/// aligned partners that `tried` does not hold, up to `per_frame` each, as `(a, b)` with
/// `a < b`, most similar first. `similarity` is the row-major `n x n` matrix.
pub fn loop_candidates(
    alignment: &Alignment,
    similarity: &[f64],
    tried: &std::collections::BTreeSet<(usize, usize)>,
    per_frame: usize,
) -> Vec<(usize, usize)> {
    let n = alignment.frames.len();
    if similarity.len() != n * n || per_frame == 0 {
        return Vec::new();
    }
    let aligned: Vec<usize> = (0..n)
        .filter(|&i| alignment.root_from_camera[i].is_some())
        .collect();
    let mut out: Vec<(f64, usize, usize)> = Vec::new();
    let mut chosen = std::collections::BTreeSet::new();
    for &i in &aligned {
        let mut partners: Vec<(f64, usize)> = aligned
            .iter()
            .filter(|&&j| j != i && !tried.contains(&(i.min(j), i.max(j))))
            .map(|&j| (0.5 * (similarity[i * n + j] + similarity[j * n + i]), j))
            .collect();
        partners.sort_by(|x, y| y.0.total_cmp(&x.0).then(x.1.cmp(&y.1)));
        for &(w, j) in partners.iter().take(per_frame) {
            if chosen.insert((i.min(j), i.max(j))) {
                out.push((w, i.min(j), i.max(j)));
            }
        }
    }
    out.sort_by(|x, y| y.0.total_cmp(&x.0).then((x.1, x.2).cmp(&(y.1, y.2))));
    out.into_iter().map(|(_, a, b)| (a, b)).collect()
}

/// The whole step: aligns the loop pairs [`loop_candidates`] proposes (`align(a, b)` gives
/// `b_from_a`), then fits the poses to them and to every successful pair in `known` (the
/// pairs the tree and its checks already aligned, failures included so they are not tried
/// again). With `iterations = 0` nothing is aligned and nothing moves.
pub fn refine_with_loops<'p, F>(
    alignment: &mut Alignment,
    similarity: &[f64],
    known: impl IntoIterator<Item = (usize, usize, &'p Result<PairAlignment, crate::PairFailure>)>,
    extra: &[Constraint],
    params: &PoseGraphParams,
    mut align: F,
) -> PoseGraphReport
where
    F: FnMut(usize, usize) -> Result<PairAlignment, crate::PairFailure>,
{
    let known: Vec<(usize, usize, &Result<PairAlignment, crate::PairFailure>)> =
        known.into_iter().collect();
    if params.iterations == 0 {
        return PoseGraphReport::default();
    }
    let tried = known
        .iter()
        .map(|(a, b, _)| (*a.min(b), *a.max(b)))
        .collect();
    let candidates = loop_candidates(alignment, similarity, &tried, params.extra_pairs_per_frame);
    let fresh: Vec<(usize, usize, PairAlignment)> = candidates
        .iter()
        .filter_map(|&(a, b)| align(a, b).ok().map(|p| (a, b, p)))
        .collect();
    let pairs = known
        .iter()
        .filter_map(|(a, b, r)| r.as_ref().ok().map(|p| (*a, *b, p)))
        .chain(fresh.iter().map(|(a, b, p)| (*a, *b, p)));
    let mut constraints = constraints_of(alignment, pairs);
    let key = |c: &Constraint| (c.a.min(c.b), c.a.max(c.b));
    let measured: std::collections::BTreeSet<(usize, usize)> =
        constraints.iter().map(key).collect();
    // A chain whose ends were also aligned directly adds a second, independent measurement.
    constraints.extend(
        extra
            .iter()
            .filter(|c| c.sigma_m.is_some() || !measured.contains(&key(c))),
    );
    let mut report = refine_poses(alignment, &constraints, params);
    report.odometry_constraints = extra.len();
    report.loop_pairs_tried = candidates.len();
    report.loop_pairs_aligned = fresh.len();
    report
}

/// `[rotation (scaled axis); translation]` of `Z⁻¹ · X_b⁻¹ · X_a`: zero when the poses
/// reproduce the measured `b_from_a`.
fn residual(
    c: &Constraint,
    root_from_a: &Isometry3<f64>,
    root_from_b: &Isometry3<f64>,
) -> Vector6<f64> {
    let e = c.b_from_a.inverse() * root_from_b.inverse() * root_from_a;
    let w = e.rotation.scaled_axis();
    let t = e.translation.vector;
    Vector6::new(w.x, w.y, w.z, t.x, t.y, t.z)
}

/// Right perturbation `X · exp(δ)` with `δ = [rotation; translation]` (first order is all
/// Gauss-Newton needs).
fn perturbed(x: &Isometry3<f64>, d: &[f64]) -> Isometry3<f64> {
    let step = Isometry3::from_parts(
        Translation3::new(d[3], d[4], d[5]),
        UnitQuaternion::from_scaled_axis(Vector3::new(d[0], d[1], d[2])),
    );
    x * step
}

/// A measured pair's translation standard deviation (see
/// [`PoseGraphParams::sigma_per_standard_error`]).
pub fn pair_sigma_m(rmse_m: f64, inliers: u32, params: &PoseGraphParams) -> f64 {
    let standard_error = rmse_m / (inliers.max(1) as f64).sqrt();
    (params.sigma_per_standard_error * standard_error).max(params.min_sigma_m)
}

/// Per-axis inverse standard deviations `[rotation x3; translation x3]` of a pair.
fn whitening(c: &Constraint, params: &PoseGraphParams) -> Vector6<f64> {
    let sigma_t = c
        .sigma_m
        .unwrap_or_else(|| pair_sigma_m(c.rmse_m, c.inliers, params));
    let sigma_r = (sigma_t / params.lever_m.max(1e-3)).max(c.rotation_sigma_rad.unwrap_or(0.0));
    let (r, t) = (1.0 / sigma_r, 1.0 / sigma_t);
    Vector6::new(r, r, r, t, t, t)
}

fn robust_weight(s: f64, k: f64) -> f64 {
    1.0 / (1.0 + (s / k).powi(2))
}

/// Robust cost: Cauchy's rho `k^2 ln(1 + s^2 / k^2)` of each pair's whitened residual norm
/// (about `s^2` for small residuals).
fn cost(
    constraints: &[Constraint],
    sigmas: &[Vector6<f64>],
    poses: &[Option<Isometry3<f64>>],
    k: f64,
) -> f64 {
    constraints
        .iter()
        .zip(sigmas)
        .filter_map(|(c, w)| {
            let r = residual(c, poses[c.a].as_ref()?, poses[c.b].as_ref()?).component_mul(w);
            Some(k * k * (r.norm_squared() / (k * k)).ln_1p())
        })
        .sum()
}

/// Refines `alignment.root_from_camera` in place over `constraints` (Levenberg-Marquardt on
/// the poses, the root held fixed). Frames without a pose stay without one; a constraint
/// touching one is ignored. With `iterations = 0` nothing moves.
pub fn refine_poses(
    alignment: &mut Alignment,
    constraints: &[Constraint],
    params: &PoseGraphParams,
) -> PoseGraphReport {
    let n = alignment.root_from_camera.len();
    let poses = &mut alignment.root_from_camera;
    let gate_rot = params.gate_rotation_deg.to_radians();
    let mut kept = Vec::new();
    let mut gated = 0usize;
    for c in constraints
        .iter()
        .filter(|c| c.a < n && c.b < n && c.a != c.b)
    {
        let (Some(xa), Some(xb)) = (poses[c.a], poses[c.b]) else {
            continue;
        };
        let r = residual(c, &xa, &xb);
        // Chains (their own sigma) are odometry; see `odometry_gate_factor`.
        let widen = if c.sigma_m.is_some() {
            params.odometry_gate_factor.max(1.0)
        } else {
            1.0
        };
        if Vector3::new(r[0], r[1], r[2]).norm() <= widen * gate_rot
            && Vector3::new(r[3], r[4], r[5]).norm() <= widen * params.gate_translation_m
        {
            kept.push(*c);
        } else {
            gated += 1;
        }
    }
    // Free variables: aligned frames other than the root, 6 each.
    let mut slot = vec![None; n];
    let mut free = 0usize;
    for (i, p) in poses.iter().enumerate() {
        if p.is_some() && i != alignment.root {
            slot[i] = Some(free);
            free += 1;
        }
    }
    let sigmas: Vec<Vector6<f64>> = kept.iter().map(|c| whitening(c, params)).collect();
    let k = params.robust_scale;
    let initial_cost = cost(&kept, &sigmas, poses, k);
    let mut report = PoseGraphReport {
        constraints: kept.len(),
        gated_out: gated,
        free_frames: free,
        initial_cost,
        final_cost: initial_cost,
        ..PoseGraphReport::default()
    };
    if params.iterations == 0 || free == 0 || kept.is_empty() {
        return report;
    }
    let start: Vec<Option<Isometry3<f64>>> = poses.clone();
    // Graduated robustness: a wide kernel first, so that pairs the drifting tree puts many
    // sigmas off still pull it towards them, then the final one, which shuts out the pairs
    // that still disagree once the rest agree.
    for scale in ANNEALING.iter().map(|f| f * k) {
        report.iterations += minimise(poses, &kept, &sigmas, &slot, free, scale, params.iterations);
    }
    report.final_cost = cost(&kept, &sigmas, poses, k);
    report.max_move_m = poses
        .iter()
        .zip(&start)
        .filter_map(|(p, s)| {
            Some((p.as_ref()?.translation.vector - s.as_ref()?.translation.vector).norm())
        })
        .fold(0.0, f64::max);
    report
}

/// Kernel scales of the successive rounds, as multiples of [`PoseGraphParams::robust_scale`].
const ANNEALING: [f64; 4] = [8.0, 4.0, 2.0, 1.0];

/// Levenberg-Marquardt on the free poses at robust scale `k`; returns the iterations run.
fn minimise(
    poses: &mut Vec<Option<Isometry3<f64>>>,
    kept: &[Constraint],
    sigmas: &[Vector6<f64>],
    slot: &[Option<usize>],
    free: usize,
    k: f64,
    iterations: usize,
) -> usize {
    let mut done = 0;
    let mut current_cost = cost(kept, sigmas, poses, k);
    let mut lambda = 1e-4;
    const EPS: f64 = 1e-7;
    for _ in 0..iterations {
        let dim = 6 * free;
        let mut h = DMatrix::<f64>::zeros(dim, dim);
        let mut g = DVector::<f64>::zeros(dim);
        for (c, w) in kept.iter().zip(sigmas) {
            let (Some(xa), Some(xb)) = (poses[c.a], poses[c.b]) else {
                continue;
            };
            let r0 = residual(c, &xa, &xb).component_mul(w);
            let robust = robust_weight(r0.norm(), k);
            // Numerical Jacobian columns for each free end.
            let mut blocks: Vec<(usize, nalgebra::Matrix6<f64>)> = Vec::with_capacity(2);
            for (end, s) in [(c.a, slot[c.a]), (c.b, slot[c.b])] {
                let Some(s) = s else { continue };
                let mut jac = nalgebra::Matrix6::<f64>::zeros();
                for col in 0..6 {
                    let mut d = [0.0; 6];
                    d[col] = EPS;
                    let (pa, pb) = if end == c.a {
                        (perturbed(&xa, &d), xb)
                    } else {
                        (xa, perturbed(&xb, &d))
                    };
                    let r = residual(c, &pa, &pb).component_mul(w);
                    jac.set_column(col, &((r - r0) / EPS));
                }
                blocks.push((s, jac));
            }
            for &(si, ji) in &blocks {
                let gi = ji.transpose() * r0 * robust;
                for row in 0..6 {
                    g[6 * si + row] += gi[row];
                }
                for &(sj, jj) in &blocks {
                    let hij = ji.transpose() * jj * robust;
                    for row in 0..6 {
                        for col in 0..6 {
                            h[(6 * si + row, 6 * sj + col)] += hij[(row, col)];
                        }
                    }
                }
            }
        }
        // Levenberg-Marquardt: damp until a step lowers the cost (or give up this round).
        let mut improved = false;
        for _ in 0..8 {
            let mut damped = h.clone();
            for d in 0..dim {
                damped[(d, d)] += lambda * h[(d, d)].max(1e-9);
            }
            let Some(chol) = damped.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let step = chol.solve(&(-&g));
            let trial: Vec<Option<Isometry3<f64>>> = poses
                .iter()
                .enumerate()
                .map(|(i, p)| match (p, slot[i]) {
                    (Some(x), Some(s)) => Some(perturbed(x, &step.as_slice()[6 * s..6 * s + 6])),
                    (p, _) => *p,
                })
                .collect();
            let trial_cost = cost(kept, sigmas, &trial, k);
            if trial_cost.is_finite() && trial_cost < current_cost {
                *poses = trial;
                let gain = current_cost - trial_cost;
                current_cost = trial_cost;
                lambda = (lambda * 0.3).max(1e-9);
                improved = gain > 1e-9 * current_cost.max(1.0);
                break;
            }
            lambda *= 10.0;
        }
        done += 1;
        if !improved {
            break;
        }
    }
    done
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tree::{compose_from_root, AlignedEdge};

    fn pose(x: f64, z: f64, yaw_deg: f64) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(x, 0.0, z),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), yaw_deg.to_radians()),
        )
    }

    /// Ground truth: six cameras round a room, each turned a little.
    fn truth() -> Vec<Isometry3<f64>> {
        (0..6)
            .map(|k| {
                let a = k as f64 * std::f64::consts::PI / 3.0;
                pose(1.5 * a.cos(), 1.5 * a.sin(), -(k as f64) * 60.0 + 5.0)
            })
            .collect()
    }

    fn measured(gt: &[Isometry3<f64>], a: usize, b: usize, err: Isometry3<f64>) -> Constraint {
        Constraint {
            a,
            b,
            b_from_a: err * (gt[b].inverse() * gt[a]),
            inliers: 100,
            rmse_m: 0.02,
            sigma_m: None,
            rotation_sigma_rad: None,
        }
    }

    /// A pair alignment that measured `c`.
    fn loop_pair_alignment(c: &Constraint) -> PairAlignment {
        PairAlignment {
            b_from_a: c.b_from_a,
            inliers: c.inliers,
            candidates: 200,
            rmse_m: c.rmse_m,
            box_filtered: false,
            icp: Default::default(),
            fit: Default::default(),
        }
    }

    /// The chain 0-1-...-`links`, each link measured without error.
    fn exact_chain(gt: &[Isometry3<f64>], links: usize) -> Vec<Constraint> {
        (0..links)
            .map(|k| measured(gt, k, k + 1, Isometry3::identity()))
            .collect()
    }

    fn chain_alignment(edges: &[Constraint], n: usize) -> Alignment {
        let edges: Vec<AlignedEdge> = edges
            .iter()
            .map(|c| AlignedEdge {
                a: c.a,
                b: c.b,
                weight: 0.9,
                b_from_a: c.b_from_a,
                inliers: c.inliers,
                rmse_m: c.rmse_m,
            })
            .collect();
        Alignment {
            method: "align.mst".into(),
            frames: (0..n as u64).map(|i| 10 * i).collect(),
            root: 0,
            root_from_camera: compose_from_root(n, 0, &edges),
            edges,
            detached: Vec::new(),
            attempts: Vec::new(),
            unaligned: Vec::new(),
            unverified_joins: Vec::new(),
            uncertain_joins: Vec::new(),
        }
    }

    fn centre_error(a: &Alignment, gt: &[Isometry3<f64>], i: usize) -> f64 {
        let want = gt[0].inverse() * gt[i];
        let got = a.root_from_camera[i].unwrap();
        (want.translation.vector - got.translation.vector).norm()
    }

    /// Every link of the chain 0-1-...-5 is off by the same small turn, so the error grows
    /// along the chain; loop pairs measured without error pull the far end back.
    #[test]
    fn loop_pairs_remove_the_drift_of_a_chain() {
        let gt = truth();
        let drift = pose(0.01, 0.0, 1.5);
        let chain: Vec<Constraint> = (0..5).map(|k| measured(&gt, k, k + 1, drift)).collect();
        let mut a = chain_alignment(&chain, 6);
        let before = centre_error(&a, &gt, 5);
        assert!(before > 0.1, "chain drift {before}");
        let mut all = chain.clone();
        for (x, y) in [(0, 2), (1, 3), (2, 4), (3, 5), (5, 0), (0, 3)] {
            all.push(measured(&gt, x, y, Isometry3::identity()));
        }
        let params = PoseGraphParams {
            gate_rotation_deg: 20.0,
            gate_translation_m: 1.0,
            ..PoseGraphParams::default()
        };
        let report = refine_poses(&mut a, &all, &params);
        let after = centre_error(&a, &gt, 5);
        assert_eq!(report.constraints, 11);
        assert_eq!(report.gated_out, 0);
        assert!(report.final_cost < report.initial_cost);
        assert!(after < 0.35 * before, "after {after} before {before}");
        // The root does not move.
        assert_eq!(a.root_from_camera[0], Some(Isometry3::identity()));
    }

    /// A loop pair that contradicts the tree by more than the gate is left out and moves
    /// nothing; exact constraints leave exact poses where they are.
    #[test]
    fn a_wrong_loop_pair_is_gated_out_and_exact_poses_stay() {
        let gt = truth();
        let chain = exact_chain(&gt, 5);
        let mut a = chain_alignment(&chain, 6);
        let mut all = chain.clone();
        all.push(measured(&gt, 0, 4, Isometry3::identity()));
        // A look-alike wall: 90 degrees off.
        all.push(measured(&gt, 1, 5, pose(0.0, 0.0, 90.0)));
        let report = refine_poses(&mut a, &all, &PoseGraphParams::default());
        assert_eq!((report.constraints, report.gated_out), (6, 1));
        for i in 0..6 {
            assert!(centre_error(&a, &gt, i) < 1e-6, "frame {i}");
        }
        assert!(report.max_move_m < 1e-6);
    }

    /// A pair inside the gate that still disagrees with the others (15 cm off against four
    /// consistent paths) is outweighed: it moves the poses less than its own error.
    #[test]
    fn one_biased_pair_is_outvoted() {
        let gt = truth();
        let chain = exact_chain(&gt, 5);
        let mut a = chain_alignment(&chain, 6);
        let mut all = chain.clone();
        for (x, y) in [(0, 2), (1, 3), (2, 4), (3, 5)] {
            all.push(measured(&gt, x, y, Isometry3::identity()));
        }
        all.push(measured(&gt, 0, 5, pose(0.15, 0.0, 0.0)));
        refine_poses(&mut a, &all, &PoseGraphParams::default());
        for i in 0..6 {
            assert!(
                centre_error(&a, &gt, i) < 0.02,
                "frame {i}: {}",
                centre_error(&a, &gt, i)
            );
        }
    }

    /// The tree hangs frames 3-5 on one wide edge 0-5 that is 3 degrees and 8 cm off but
    /// rests on many inliers, as the bench's worst tree edges do (a loop pair the tree's
    /// checks aligned, 2-4, is past the pairs' gate and left out). Chains between the frames
    /// consecutive in time, exact and as certain as the bench's median hop error (3.7 mm),
    /// pull the three back. A chain that is the direct pair (`sigma_m` `None`) duplicating a
    /// tree edge is not counted twice; the chain 2-3, which closes the loop through the
    /// biased edge, is past the pairs' gate and inside the chains' wider one.
    #[test]
    fn odometry_chains_pull_back_frames_a_biased_wide_edge_carried() {
        let gt = truth();
        let biased = Constraint {
            inliers: 400,
            rmse_m: 0.01,
            ..measured(&gt, 0, 5, pose(0.08, 0.0, 3.0))
        };
        let tree = vec![
            measured(&gt, 0, 1, Isometry3::identity()),
            measured(&gt, 1, 2, Isometry3::identity()),
            biased,
            measured(&gt, 5, 4, Isometry3::identity()),
            measured(&gt, 4, 3, Isometry3::identity()),
        ];
        let loop_pair = measured(&gt, 2, 4, Isometry3::identity());
        let fit = loop_pair_alignment(&loop_pair);
        let known = [(2usize, 4usize, Ok(fit))];
        let params = PoseGraphParams::default();
        let mut odometry: Vec<Constraint> = (0..5)
            .map(|k| Constraint {
                sigma_m: Some(0.004),
                ..measured(&gt, k, k + 1, Isometry3::identity())
            })
            .collect();
        odometry[0].sigma_m = None;
        let refine = |extra: &[Constraint], params: &PoseGraphParams| {
            let mut a = chain_alignment(&tree, 6);
            let report = refine_with_loops(
                &mut a,
                &[],
                known.iter().map(|(x, y, r)| (*x, *y, r)),
                extra,
                params,
                |_, _| Err(crate::PairFailure::Degenerate("no loop pairs here".into())),
            );
            let errors: Vec<f64> = (3..6).map(|i| centre_error(&a, &gt, i)).collect();
            (report, errors)
        };
        let before: Vec<f64> = (3..6)
            .map(|i| centre_error(&chain_alignment(&tree, 6), &gt, i))
            .collect();
        let (_, without) = refine(&[], &params);
        let (report, with) = refine(&odometry, &params);
        eprintln!("before {before:?} without {without:?} with {with:?}");
        assert_eq!(report.odometry_constraints, 5);
        assert_eq!((report.constraints, report.gated_out), (9, 1));
        for k in 0..3 {
            assert!(
                with[k] < 0.5 * without[k].min(before[k]),
                "{with:?} {without:?}"
            );
        }
        let narrow = PoseGraphParams {
            odometry_gate_factor: 1.0,
            ..params.clone()
        };
        let (report, _) = refine(&odometry, &narrow);
        assert_eq!(report.gated_out, 2);
    }

    /// A chain's own rotation uncertainty loosens its rotation rows where it is above the
    /// lever rule, and never tightens them; the translation rows keep the chain's sigma.
    #[test]
    fn a_chain_rotation_uncertainty_only_loosens_its_rotation() {
        let gt = truth();
        let p = PoseGraphParams::default();
        let c = Constraint {
            sigma_m: Some(0.02),
            ..measured(&gt, 0, 1, Isometry3::identity())
        };
        let w = whitening(&c, &p);
        assert!((w[0] - p.lever_m / 0.02).abs() < 1e-9, "{w:?}");
        assert!((w[3] - 50.0).abs() < 1e-9, "{w:?}");
        let loose = whitening(
            &Constraint {
                rotation_sigma_rad: Some(0.05),
                ..c
            },
            &p,
        );
        assert!((loose[0] - 20.0).abs() < 1e-9, "{loose:?}");
        assert_eq!(loose[3], w[3]);
        let tight = Constraint {
            rotation_sigma_rad: Some(0.001),
            ..c
        };
        assert_eq!(whitening(&tight, &p), w);
    }

    #[test]
    fn off_moves_nothing_and_unaligned_frames_stay_unaligned() {
        let gt = truth();
        let drift = pose(0.01, 0.0, 1.5);
        let chain: Vec<Constraint> = (0..4).map(|k| measured(&gt, k, k + 1, drift)).collect();
        let mut a = chain_alignment(&chain, 6);
        assert!(a.root_from_camera[5].is_none());
        let before = a.root_from_camera.clone();
        let mut all = chain.clone();
        all.push(measured(&gt, 0, 4, Isometry3::identity()));
        all.push(measured(&gt, 4, 5, Isometry3::identity()));
        let off = PoseGraphParams {
            iterations: 0,
            ..PoseGraphParams::default()
        };
        refine_poses(&mut a, &all, &off);
        assert_eq!(a.root_from_camera, before);
        // The drift of four links (6 degrees) is past the default gate; widen it.
        let wide = PoseGraphParams {
            gate_rotation_deg: 20.0,
            gate_translation_m: 1.0,
            ..PoseGraphParams::default()
        };
        let report = refine_poses(&mut a, &all, &wide);
        assert!(a.root_from_camera[5].is_none());
        assert_eq!(report.constraints, 5);
        assert!(centre_error(&a, &gt, 4) < centre_error(&chain_alignment(&chain, 6), &gt, 4));
    }

    #[test]
    fn loop_candidates_are_the_most_similar_untried_aligned_pairs() {
        let gt = truth();
        let chain = exact_chain(&gt, 4);
        // Frame 5 is not aligned; similarity falls with the distance in the list.
        let a = chain_alignment(&chain, 6);
        let sim: Vec<f64> = (0..36)
            .map(|k| 1.0 - 0.1 * ((k / 6) as f64 - (k % 6) as f64).abs())
            .collect();
        let tried: std::collections::BTreeSet<(usize, usize)> =
            (0..4).map(|k| (k, k + 1)).collect();
        let got = loop_candidates(&a, &sim, &tried, 1);
        // Each frame's best untried partner is two along; (2, 4) is 2's and 4's both.
        assert_eq!(got, vec![(0, 2), (1, 3), (2, 4)]);
        assert!(loop_candidates(&a, &sim, &tried, 0).is_empty());
        assert!(got.iter().all(|&(x, y)| x != 5 && y != 5));
    }

    #[test]
    fn constraints_skip_refused_pairs_and_duplicates() {
        let gt = truth();
        let chain = exact_chain(&gt, 5);
        let mut a = chain_alignment(&chain, 6);
        a.attempts.push(crate::tree::PairAttempt {
            a: 2,
            b: 0,
            weight: 0.5,
            failure: Some(crate::error::PairFailure::Degenerate("test".into())),
        });
        let p = loop_pair_alignment;
        let extra = [
            measured(&gt, 0, 2, Isometry3::identity()),
            measured(&gt, 1, 3, Isometry3::identity()),
            measured(&gt, 3, 1, Isometry3::identity()),
            measured(&gt, 0, 1, Isometry3::identity()),
            Constraint {
                b: 9,
                ..measured(&gt, 0, 5, Isometry3::identity())
            },
        ];
        let pairs: Vec<(usize, usize, PairAlignment)> =
            extra.iter().map(|c| (c.a, c.b, p(c))).collect();
        let got = constraints_of(&a, pairs.iter().map(|(x, y, q)| (*x, *y, q)));
        // 5 tree edges + (1, 3) once; (0, 2) was refused, (0, 1) is a tree edge, 9 is no frame.
        assert_eq!(got.len(), 6);
        assert_eq!((got[5].a, got[5].b), (1, 3));
    }
}
