//! Bridge frames: key frames the tree could not reach are connected through the ordinary
//! frames between them and an aligned key frame.
//!
//! Key frames are chosen for what they show, not for their overlap, so two of them may be
//! seconds apart with no common view, and every pair from a group of them to the rest can
//! fail (too few inliers). The video between them is still continuous: frames a few
//! indices apart overlap almost entirely. A bridge aligns that short chain hop by hop with
//! the same gated pairwise alignment as the tree, so every transform it adds is measured,
//! never guessed; a chain that cannot be closed leaves the group unaligned, as before.
//!
//! Only `align.mst` bridges; `align.sequential` stays the paper's baseline.

use std::collections::BTreeSet;

use nalgebra::Isometry3;

use crate::error::PairFailure;
use crate::pairwise::PairAlignment;
use crate::pose_graph::{pair_sigma_m, Constraint, PoseGraphParams};
use crate::tree::{compose_from_root, AlignedEdge, Alignment, DisjointSets, PairAttempt};

/// Tuning of [`bridge_unaligned`].
#[derive(Debug, Clone, PartialEq)]
pub struct BridgeParams {
    /// Farthest apart (in video frames) an unaligned key frame and the aligned key frame it
    /// is bridged to may be; 0 disables bridging.
    pub max_gap_frames: u64,
    /// Farthest apart (in video frames) two key frames consecutive in time may be for an
    /// odometry chain through the ordinary frames between them
    /// ([`odometry_constraints`]); 0 disables the chains.
    pub max_odometry_frames: u64,
    /// Pairwise alignments one bridge may spend (direct try, then halving failed hops).
    pub max_pairs_per_bridge: usize,
    /// Aligned key frames tried per unaligned group and pass, nearest in time first.
    pub max_tries_per_group: usize,
    /// Look for a second chain to another aligned key frame and place the group only when
    /// the two agree (within the two bounds below); a lone chain is accepted.
    pub cross_check: bool,
    pub max_disagreement_deg: f64,
    pub max_disagreement_m: f64,
    /// Tree edges that alone joined two sub-trees ([`Alignment::unverified_joins`]) are
    /// checked by cutting them and bridging the cut-off side: when the bridge places it
    /// beyond the two bounds above from where the edge did, and none of its hops rests on
    /// fewer inliers than the edge, the bridge replaces the edge.
    pub check_joins: bool,
    /// Each interior frame of a chain is checked: the two hops through it, composed, against
    /// the direct pair that skips it. When the direct pair aligns on at least as many
    /// inliers as the weaker hop and the two disagree beyond the bounds above, the chain is
    /// refused (the group tries its next candidate). A hop between two near frames can still
    /// rest on look-alike texture; one such hop carries its error to the whole group.
    /// Off by default: in the evaluation it refused the wrong one of two disagreeing chains,
    /// and the other, alone, then placed its group through an error no skip pair could see
    /// (README).
    pub verify_hops: bool,
}

impl Default for BridgeParams {
    fn default() -> Self {
        Self {
            max_gap_frames: 40,
            max_odometry_frames: 40,
            max_pairs_per_bridge: 12,
            max_tries_per_group: 4,
            cross_check: true,
            max_disagreement_deg: 5.0,
            max_disagreement_m: 0.15,
            check_joins: true,
            verify_hops: false,
        }
    }
}

impl BridgeParams {
    /// How far apart two placements of the same frame are, `(rotation_deg, translation_m)`
    /// of `a_from_b`, when beyond the disagreement bounds; `None` within them.
    fn beyond_bounds(&self, a_from_b: &Isometry3<f64>) -> Option<(f64, f64)> {
        let rotation_deg = a_from_b.rotation.angle().to_degrees();
        let translation_m = a_from_b.translation.vector.norm();
        (rotation_deg > self.max_disagreement_deg || translation_m > self.max_disagreement_m)
            .then_some((rotation_deg, translation_m))
    }

    /// No bridging (the paper's tree).
    pub fn off() -> Self {
        Self {
            max_gap_frames: 0,
            max_odometry_frames: 0,
            ..Self::default()
        }
    }
}

/// One measured hop of a bridge.
#[derive(Debug, Clone, PartialEq)]
pub struct BridgeHop {
    /// Video frame indices.
    pub from: u64,
    pub to: u64,
    pub to_from_from: Isometry3<f64>,
    pub inliers: u32,
    pub rmse_m: f64,
}

/// One bridge that joined a group of key frames to the aligned set.
#[derive(Debug, Clone, PartialEq)]
pub struct Bridge {
    /// Position of the unaligned key frame the chain starts at...
    pub from: usize,
    /// ...and of the aligned key frame it ends at.
    pub to: usize,
    /// Video frame indices of the chain, `from`'s first, `to`'s last.
    pub chain: Vec<u64>,
    /// `to_from_from`: the hops composed.
    pub to_from_from: Isometry3<f64>,
    /// Fewest inliers of any hop, and the largest hop RMSE.
    pub min_inliers: u32,
    pub max_rmse_m: f64,
    /// Positions this bridge aligned (the whole group).
    pub aligned: Vec<usize>,
    /// The group's key frame (position) a second chain started at, when that chain, to
    /// another aligned key frame, placed the group within the disagreement bounds of this
    /// one (`None`: a lone chain, accepted but not confirmed).
    pub confirmed_from: Option<usize>,
    pub hops: Vec<BridgeHop>,
}

/// Aligns the span `a -> b` of video frames, halving a failed hop at the nearest available
/// frame (`available` sorted ascending) to its middle. Returns the hops `(from, to, to_from_from)` in chain order.
fn align_span<F>(
    a: u64,
    b: u64,
    available: &[u64],
    budget: &mut usize,
    align: &mut F,
    failed: &mut Vec<(u64, u64, PairFailure)>,
) -> Option<Vec<(u64, u64, PairAlignment)>>
where
    F: FnMut(u64, u64) -> Result<PairAlignment, PairFailure> + ?Sized,
{
    if *budget == 0 {
        return None;
    }
    *budget -= 1;
    match align(a, b) {
        Ok(p) => return Some(vec![(a, b, p)]),
        Err(f) => failed.push((a, b, f)),
    }
    // `available` is sorted: the frames strictly between the ends are one slice of it.
    let (lo, hi) = (a.min(b), a.max(b));
    let middle = lo + (hi - lo) / 2;
    let inside =
        &available[available.partition_point(|&f| f <= lo)..available.partition_point(|&f| f < hi)];
    let m = inside.iter().copied().min_by_key(|&f| f.abs_diff(middle))?;
    let mut first = align_span(a, m, available, budget, align, failed)?;
    let second = align_span(m, b, available, budget, align, failed)?;
    first.extend(second);
    Some(first)
}

/// Joins unaligned groups of key frames to the aligned set through bridge chains (see the
/// module doc). A group whose frames aligned with each other (`alignment.detached`) but not
/// with the root's component is bridged once and moves whole; `available` are the video frame indices that can be aligned; `align(x, y)` aligns
/// video frame `x` to `y` (`y_from_x`). Updates `alignment` (poses, tree edges, unaligned)
/// and returns the bridges made. With `cross_check`, a group that a second chain (to another
/// aligned key frame) also reaches is only placed when both chains agree.
pub fn bridge_unaligned<F>(
    alignment: &mut Alignment,
    available: &[u64],
    params: &BridgeParams,
    similarity: impl Fn(usize, usize) -> f64,
    mut align: F,
) -> Bridging
where
    F: FnMut(u64, u64) -> Result<PairAlignment, PairFailure>,
{
    let n = alignment.frames.len();
    let mut bridges = Vec::new();
    if params.max_gap_frames == 0 || n < 2 {
        return Bridging::default();
    }
    let mut available: Vec<u64> = available.to_vec();
    available.sort_unstable();
    available.dedup();
    let mut failed_hops = Vec::new();
    let mut joins_replaced = Vec::new();
    if params.check_joins {
        for (a, b) in alignment.unverified_joins.clone() {
            if let Some(made) = check_join(
                alignment,
                (a, b),
                &available,
                params,
                &similarity,
                &mut align,
            ) {
                failed_hops.extend(made.failed_hops);
                if made.replaced {
                    bridges.extend(made.bridges);
                    joins_replaced.push((a, b));
                }
            }
        }
    }
    let mut rest = bridge_groups(alignment, &available, params, &similarity, &mut align);
    bridges.append(&mut rest.bridges);
    failed_hops.append(&mut rest.failed_hops);
    Bridging {
        bridges,
        refused: rest.refused,
        failed_hops,
        joins_replaced,
    }
}

/// [`bridge_unaligned`] after the join check: bridges every unaligned group (`available`
/// sorted and deduplicated).
fn bridge_groups(
    alignment: &mut Alignment,
    available: &[u64],
    params: &BridgeParams,
    similarity: &dyn Fn(usize, usize) -> f64,
    align: &mut dyn FnMut(u64, u64) -> Result<PairAlignment, PairFailure>,
) -> Bridging {
    let n = alignment.frames.len();
    let mut bridges = Vec::new();
    let mut failed_hops = Vec::new();
    let detached = alignment.detached.clone();
    let mut tried: BTreeSet<(usize, usize)> = BTreeSet::new();
    let mut refused = 0usize;
    loop {
        let unaligned: Vec<usize> = (0..n)
            .filter(|&i| alignment.root_from_camera[i].is_none())
            .collect();
        if unaligned.is_empty() {
            break;
        }
        // Groups of unaligned key frames joined by their own tree edges.
        let mut sets = DisjointSets::new(n);
        for e in &detached {
            if e.a < n && e.b < n {
                sets.union(e.a, e.b);
            }
        }
        let mut groups: Vec<Vec<usize>> = Vec::new();
        for &i in &unaligned {
            match groups.iter_mut().find(|g| sets.find(g[0]) == sets.find(i)) {
                Some(g) => g.push(i),
                None => groups.push(vec![i]),
            }
        }
        groups.sort_by(|x, y| y.len().cmp(&x.len()).then(x[0].cmp(&y[0])));
        let mut progress = false;
        for group in groups {
            let mut candidates: Vec<(u64, usize, usize)> = Vec::new();
            for &u in &group {
                for v in 0..n {
                    if alignment.root_from_camera[v].is_none() || tried.contains(&(u, v)) {
                        continue;
                    }
                    let gap = alignment.frames[u].abs_diff(alignment.frames[v]);
                    if gap <= params.max_gap_frames {
                        candidates.push((gap, u, v));
                    }
                }
            }
            candidates.sort_unstable();
            // The group's own edges place its members relative to whichever member a
            // bridge reaches.
            let inner: Vec<AlignedEdge> = detached
                .iter()
                .filter(|e| group.contains(&e.a) && group.contains(&e.b))
                .copied()
                .collect();
            let anchor = group[0];
            let mut found: Vec<(usize, usize, Hops, Isometry3<f64>)> = Vec::new();
            let wanted = if params.cross_check { 2 } else { 1 };
            let mut tries = 0;
            for &(_, u, v) in &candidates {
                if found.len() >= wanted || tries >= params.max_tries_per_group {
                    break;
                }
                if found.iter().any(|f| f.1 == v) {
                    continue;
                }
                tries += 1;
                tried.insert((u, v));
                let mut budget = params.max_pairs_per_bridge;
                let (fu, fv) = (alignment.frames[u], alignment.frames[v]);
                let Some(hops) =
                    align_span(fu, fv, available, &mut budget, align, &mut failed_hops)
                else {
                    continue;
                };
                if params.verify_hops {
                    if let Some(refused) = inconsistent_hop(&hops, params, &failed_hops, align) {
                        failed_hops.push(refused);
                        continue;
                    }
                }
                let (Some(root_from_v), Some(u_from_anchor)) = (
                    alignment.root_from_camera[v],
                    compose_from_root(n, u, &inner)[anchor],
                ) else {
                    continue;
                };
                let root_from_anchor = root_from_v * compose(&hops) * u_from_anchor;
                found.push((u, v, hops, root_from_anchor));
            }
            if let [first, second] = found.as_slice() {
                if params
                    .beyond_bounds(&(first.3.inverse() * second.3))
                    .is_some()
                {
                    // Two measured chains that place the group differently: neither is
                    // trusted, and the group stays unaligned.
                    refused += 1;
                    continue;
                }
            }
            let confirmed_from = found.get(1).map(|f| f.0);
            let Some((u, v, hops, _)) = found.into_iter().next() else {
                continue;
            };
            let v_from_u = compose(&hops);
            let Some(root_from_v) = alignment.root_from_camera[v] else {
                continue;
            };
            let root_from_u = root_from_v * v_from_u;
            let u_from = compose_from_root(n, u, &inner);
            let mut moved = Vec::new();
            for &w in &group {
                if let Some(u_from_w) = u_from[w] {
                    alignment.root_from_camera[w] = Some(root_from_u * u_from_w);
                    moved.push(w);
                }
            }
            let min_inliers = hops.iter().map(|h| h.2.inliers).min().unwrap_or(0);
            let max_rmse_m = hops.iter().map(|h| h.2.rmse_m).fold(0.0, f64::max);
            alignment
                .detached
                .retain(|e| !(group.contains(&e.a) && group.contains(&e.b)));
            alignment.edges.extend(inner);
            alignment.edges.push(AlignedEdge {
                a: u,
                b: v,
                weight: similarity(u, v),
                b_from_a: v_from_u,
                inliers: min_inliers,
                rmse_m: max_rmse_m,
            });
            let mut chain: Vec<u64> = hops.iter().map(|h| h.0).collect();
            chain.push(alignment.frames[v]);
            bridges.push(Bridge {
                from: u,
                to: v,
                chain,
                to_from_from: v_from_u,
                min_inliers,
                max_rmse_m,
                aligned: moved,
                confirmed_from,
                hops: hops
                    .iter()
                    .map(|(from, to, p)| BridgeHop {
                        from: *from,
                        to: *to,
                        to_from_from: p.b_from_a,
                        inliers: p.inliers,
                        rmse_m: p.rmse_m,
                    })
                    .collect(),
            });
            progress = true;
        }
        if !progress {
            break;
        }
    }
    alignment.unaligned = (0..n)
        .filter(|&i| alignment.root_from_camera[i].is_none())
        .collect();
    Bridging {
        bridges,
        refused,
        failed_hops,
        joins_replaced: Vec::new(),
    }
}

/// What [`check_join`] found.
struct JoinCheck {
    replaced: bool,
    bridges: Vec<Bridge>,
    failed_hops: Vec<(u64, u64, PairFailure)>,
}

/// Cuts the tree edge `(a, b)`, bridges the side it cut off from the root, and keeps the
/// bridge instead of the edge when the two place that side apart
/// ([`BridgeParams::check_joins`]). `None` when the edge is not in the tree or cutting it
/// leaves fewer than two frames on the far side.
fn check_join(
    alignment: &mut Alignment,
    (a, b): (usize, usize),
    available: &[u64],
    params: &BridgeParams,
    similarity: &dyn Fn(usize, usize) -> f64,
    align: &mut dyn FnMut(u64, u64) -> Result<PairAlignment, PairFailure>,
) -> Option<JoinCheck> {
    let n = alignment.frames.len();
    let k = alignment
        .edges
        .iter()
        .position(|e| (e.a, e.b) == (a, b) || (e.a, e.b) == (b, a))?;
    let mut trial = alignment.clone();
    let edge = trial.edges.remove(k);
    let reached = compose_from_root(n, trial.root, &trial.edges);
    let side: Vec<usize> = (0..n)
        .filter(|&i| alignment.root_from_camera[i].is_some() && reached[i].is_none())
        .collect();
    if side.len() < 2 {
        return None;
    }
    let (inner, kept): (Vec<AlignedEdge>, Vec<AlignedEdge>) = trial
        .edges
        .iter()
        .partition(|e| side.contains(&e.a) && side.contains(&e.b));
    trial.edges = kept;
    trial.detached.extend(inner);
    trial.root_from_camera = reached;
    trial.unverified_joins.clear();
    let made = bridge_groups(&mut trial, available, params, similarity, align);
    let mut check = JoinCheck {
        replaced: false,
        bridges: Vec::new(),
        failed_hops: made.failed_hops,
    };
    let end = if side.contains(&a) { a } else { b };
    let (Some(by_edge), Some(by_bridge)) =
        (alignment.root_from_camera[end], trial.root_from_camera[end])
    else {
        return Some(check);
    };
    // A chain is as strong as its weakest hop: one that rests on fewer inliers than the
    // edge does is no better evidence than the edge. And a chain that disagrees may be
    // blaming the edge for an error inside the side it placed (it reaches that side at
    // another frame than the edge does), so a second chain, reaching the side at another
    // of its frames, must confirm it.
    let placing: Vec<&Bridge> = made
        .bridges
        .iter()
        .filter(|b| b.aligned.iter().any(|i| side.contains(i)))
        .collect();
    let weakest = placing.iter().map(|b| b.min_inliers).min().unwrap_or(0);
    if side.iter().any(|&i| trial.root_from_camera[i].is_none())
        || weakest < edge.inliers
        || !placing
            .iter()
            .all(|b| b.confirmed_from.is_some_and(|u| u != b.from))
    {
        return Some(check);
    }
    let Some((rotation_deg, translation_m)) =
        params.beyond_bounds(&(by_edge.inverse() * by_bridge))
    else {
        return Some(check);
    };
    trial.attempts.push(PairAttempt {
        a: edge.a,
        b: edge.b,
        weight: edge.weight,
        failure: Some(PairFailure::BridgeInconsistent {
            rotation_deg,
            translation_m,
        }),
    });
    *alignment = trial;
    check.replaced = true;
    check.bridges = made.bridges;
    Some(check)
}

/// Relative poses between key frames consecutive in time that both have a pose, each
/// measured through the ordinary frames between them (a direct pair first, halved where it
/// fails, as a bridge's span; `available` sorted ascending), for the pose graph
/// ([`crate::pose_graph::PoseGraphParams::odometry`]). Spans longer than
/// `params.max_odometry_frames`, or that cannot be closed within `params.max_pairs_per_bridge`
/// pairs, give none. A chain's translation uncertainty is its hops' in quadrature, and so is
/// its rotation's with [`PoseGraphParams::chain_rotation_sigma_factor`].
pub fn odometry_constraints<F>(
    alignment: &Alignment,
    available: &[u64],
    params: &BridgeParams,
    pose_graph: &PoseGraphParams,
    mut align: F,
) -> Vec<Constraint>
where
    F: FnMut(u64, u64) -> Result<PairAlignment, PairFailure>,
{
    let mut order: Vec<usize> = (0..alignment.frames.len())
        .filter(|&i| alignment.root_from_camera[i].is_some())
        .collect();
    order.sort_by_key(|&i| alignment.frames[i]);
    let mut out = Vec::new();
    for w in order.windows(2) {
        let (a, b) = (w[0], w[1]);
        let (fa, fb) = (alignment.frames[a], alignment.frames[b]);
        if fb - fa > params.max_odometry_frames {
            continue;
        }
        let mut budget = params.max_pairs_per_bridge;
        let mut failed = Vec::new();
        let Some(hops) = align_span(fa, fb, available, &mut budget, &mut align, &mut failed) else {
            continue;
        };
        let variance: f64 = hops
            .iter()
            .map(|(_, _, p)| pair_sigma_m(p.rmse_m, p.inliers, pose_graph).powi(2))
            .sum();
        out.push(Constraint {
            a,
            b,
            b_from_a: compose(&hops),
            inliers: hops.iter().map(|(_, _, p)| p.inliers).min().unwrap_or(0),
            rmse_m: hops.iter().map(|(_, _, p)| p.rmse_m).fold(0.0, f64::max),
            // One hop is the direct pair: its own uncertainty, and a duplicate of the
            // caller's pair when that was aligned too.
            sigma_m: (hops.len() > 1).then(|| variance.sqrt()),
            rotation_sigma_rad: (pose_graph.chain_rotation_sigma_factor > 0.0).then(|| {
                pose_graph.chain_rotation_sigma_factor
                    * hops
                        .iter()
                        .map(|(_, _, p)| p.fit.rotation_sigma_deg.to_radians().powi(2))
                        .sum::<f64>()
                        .sqrt()
            }),
        });
    }
    out
}

/// A chain's hops `(from, to, to_from_from)`, in order.
type Hops = Vec<(u64, u64, PairAlignment)>;

/// `last_from_first` of a chain.
fn compose(hops: &Hops) -> Isometry3<f64> {
    hops.iter()
        .fold(Isometry3::identity(), |acc, (_, _, p)| p.b_from_a * acc)
}

/// The first interior frame of `hops` whose two hops, composed, disagree with the direct
/// pair that skips it ([`BridgeParams::verify_hops`]), as a failed pair `(from, to, why)`
/// over the skipped span. A direct pair that fails (already in `failed`: the span the chain
/// halved), or that rests on fewer inliers than the weaker of the two hops, is no evidence
/// either way.
fn inconsistent_hop(
    hops: &Hops,
    params: &BridgeParams,
    failed: &[(u64, u64, PairFailure)],
    align: &mut dyn FnMut(u64, u64) -> Result<PairAlignment, PairFailure>,
) -> Option<(u64, u64, PairFailure)> {
    for w in hops.windows(2) {
        let [(from, via, first), (_, to, second)] = w else {
            continue;
        };
        if failed.iter().any(|(a, b, _)| (a, b) == (from, to)) {
            continue;
        }
        let Ok(direct) = align(*from, *to) else {
            continue;
        };
        if direct.inliers < first.inliers.min(second.inliers) {
            continue;
        }
        let to_from_from = second.b_from_a * first.b_from_a;
        if let Some((rotation_deg, translation_m)) =
            params.beyond_bounds(&(direct.b_from_a.inverse() * to_from_from))
        {
            return Some((
                *from,
                *to,
                PairFailure::HopsInconsistent {
                    via: *via,
                    rotation_deg,
                    translation_m,
                },
            ));
        }
    }
    None
}

/// What [`bridge_unaligned`] did.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Bridging {
    pub bridges: Vec<Bridge>,
    /// Groups left unaligned because two bridges placed them differently.
    pub refused: usize,
    /// Every hop that failed `(from, to, why)`, video frame indices.
    pub failed_hops: Vec<(u64, u64, PairFailure)>,
    /// Tree edges `(a, b)` (positions) that a bridge replaced ([`BridgeParams::check_joins`]).
    pub joins_replaced: Vec<(usize, usize)>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    /// A camera walking along x, turning slowly: `world_from_camera` of video frame `f`.
    fn walk(f: u64) -> Isometry3<f64> {
        let t = f as f64;
        Isometry3::from_parts(
            Translation3::new(0.1 * t, 0.0, 0.02 * t),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 0.03 * t),
        )
    }

    /// Exact pair alignment between frames at most `reach` apart, failure beyond.
    fn aligner(
        reach: u64,
        calls: &mut Vec<(u64, u64)>,
    ) -> impl FnMut(u64, u64) -> Result<PairAlignment, PairFailure> + '_ {
        move |a, b| {
            calls.push((a, b));
            if a.abs_diff(b) > reach {
                return Err(PairFailure::Degenerate("too far apart".into()));
            }
            Ok(PairAlignment {
                b_from_a: walk(b).inverse() * walk(a),
                inliers: 100 - a.abs_diff(b) as u32,
                candidates: 200,
                rmse_m: 0.01,
                box_filtered: false,
                icp: Default::default(),
                fit: Default::default(),
            })
        }
    }

    /// Key frames 0, 10, 30, 34 (positions 0..4) with 0 and 10 aligned (root 0), and the
    /// group {30, 34} aligned to each other only.
    fn alignment() -> Alignment {
        let frames = vec![0, 10, 30, 34];
        let root_from = |f: u64| walk(0).inverse() * walk(f);
        Alignment {
            method: "align.mst".into(),
            frames,
            root: 0,
            root_from_camera: vec![Some(root_from(0)), Some(root_from(10)), None, None],
            edges: Vec::new(),
            detached: vec![AlignedEdge {
                a: 3,
                b: 2,
                weight: 0.9,
                b_from_a: walk(30).inverse() * walk(34),
                inliers: 80,
                rmse_m: 0.01,
            }],
            attempts: Vec::new(),
            unaligned: vec![2, 3],
            unverified_joins: Vec::new(),
            uncertain_joins: Vec::new(),
        }
    }

    /// Key frames 10, 44 (aligned, root 10) and the group {30, 34}, joined to 44 by one wide
    /// pair 8 degrees off that rests on `inliers`, marked as a join nothing else confirmed.
    /// The group's frames are nearest to different aligned ones (34 to 44, 30 to 10), so
    /// two chains from two of its frames can check the pair.
    fn joined_by_a_wrong_pair(inliers: u32) -> Alignment {
        let exact = |a: usize, b: usize, fa: u64, fb: u64| AlignedEdge {
            a,
            b,
            weight: 0.9,
            b_from_a: walk(fb).inverse() * walk(fa),
            inliers: 90,
            rmse_m: 0.01,
        };
        let wrong = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 8f64.to_radians());
        let edges = vec![
            exact(0, 1, 10, 44),
            exact(3, 2, 34, 30),
            AlignedEdge {
                a: 2,
                b: 1,
                weight: 0.7,
                b_from_a: wrong * (walk(44).inverse() * walk(30)),
                inliers,
                rmse_m: 0.02,
            },
        ];
        Alignment {
            method: "align.mst".into(),
            frames: vec![10, 44, 30, 34],
            root: 0,
            root_from_camera: compose_from_root(4, 0, &edges),
            edges,
            detached: Vec::new(),
            attempts: Vec::new(),
            unaligned: Vec::new(),
            unverified_joins: vec![(2, 1)],
            uncertain_joins: Vec::new(),
        }
    }

    /// Largest rotation error of any key frame against the walk, in the frame of `root`.
    fn worst_rotation_deg_from(a: &Alignment, root: u64) -> f64 {
        a.frames
            .iter()
            .enumerate()
            .map(|(p, &f)| {
                let want = walk(root).inverse() * walk(f);
                let got = a.root_from_camera[p].expect("aligned");
                (want.inverse() * got).rotation.angle().to_degrees()
            })
            .fold(0.0, f64::max)
    }

    /// [`worst_rotation_deg_from`] the root of [`joined_by_a_wrong_pair`] (frame 10).
    fn worst_rotation_deg(a: &Alignment) -> f64 {
        worst_rotation_deg_from(a, 10)
    }

    #[test]
    fn a_lone_wrong_join_is_replaced_by_a_stronger_bridge_and_a_stronger_join_is_kept() {
        let available: Vec<u64> = (0..50).collect();
        let mut calls = Vec::new();
        let mut weak = joined_by_a_wrong_pair(20);
        assert!(worst_rotation_deg(&weak) > 7.9);
        let made = bridge_unaligned(
            &mut weak,
            &available,
            &BridgeParams::default(),
            |_, _| 0.5,
            aligner(6, &mut calls),
        );
        assert_eq!(made.joins_replaced, vec![(2, 1)]);
        assert!(
            worst_rotation_deg(&weak) < 1e-6,
            "{}",
            worst_rotation_deg(&weak)
        );
        assert!(!weak
            .edges
            .iter()
            .any(|e| (e.a, e.b) == (2, 1) && e.inliers == 20));
        let refusal = weak.attempts.last().and_then(|t| t.failure.clone());
        assert_eq!(
            refusal.map(|f| f.to_string()).as_deref(),
            Some("bridge inconsistent: a chain through the ordinary frames places the other side 8.0 deg / 0.20 m from this pair")
        );
        // Every hop of the chain has 94 or more inliers: an edge resting on more stays.
        let mut calls = Vec::new();
        let mut strong = joined_by_a_wrong_pair(120);
        let made = bridge_unaligned(
            &mut strong,
            &available,
            &BridgeParams::default(),
            |_, _| 0.5,
            aligner(6, &mut calls),
        );
        assert!(made.joins_replaced.is_empty());
        assert!(worst_rotation_deg(&strong) > 7.9);
        // A lone chain (no second chain asked for) may be blaming the edge for an error
        // inside the side, so it does not replace the edge.
        let mut calls = Vec::new();
        let mut lone = joined_by_a_wrong_pair(20);
        let single = BridgeParams {
            cross_check: false,
            ..BridgeParams::default()
        };
        let made = bridge_unaligned(
            &mut lone,
            &available,
            &single,
            |_, _| 0.5,
            aligner(6, &mut calls),
        );
        assert!(made.joins_replaced.is_empty());
        assert!(worst_rotation_deg(&lone) > 7.9);
        // Switched off, the weak join stays too.
        let mut calls = Vec::new();
        let mut off = joined_by_a_wrong_pair(20);
        let unchecked = BridgeParams {
            check_joins: false,
            ..BridgeParams::default()
        };
        let made = bridge_unaligned(
            &mut off,
            &available,
            &unchecked,
            |_, _| 0.5,
            aligner(6, &mut calls),
        );
        assert!(made.joins_replaced.is_empty());
        assert!(worst_rotation_deg(&off) > 7.9);
    }

    #[test]
    fn a_group_is_bridged_through_the_frames_between_and_moves_whole() {
        let mut a = alignment();
        let available: Vec<u64> = (0..40).collect();
        let mut calls = Vec::new();
        let single = BridgeParams {
            cross_check: false,
            ..BridgeParams::default()
        };
        let bridges = bridge_unaligned(
            &mut a,
            &available,
            &single,
            |_, _| 0.5,
            aligner(6, &mut calls),
        )
        .bridges;
        assert_eq!(bridges.len(), 1);
        let b = &bridges[0];
        // Nearest in time: 30 -> 10 (gap 20), halved until every hop is <= 6 frames.
        assert_eq!((b.from, b.to), (2, 1));
        assert_eq!(b.chain, vec![30, 25, 20, 15, 10]);
        assert_eq!(b.aligned, vec![2, 3]);
        assert!(a.unaligned.is_empty());
        for (p, &f) in a.frames.iter().enumerate() {
            let want = walk(0).inverse() * walk(f);
            let got = a.root_from_camera[p].unwrap();
            let d = want.inverse() * got;
            assert!(d.translation.vector.norm() < 1e-9, "frame {f}");
            assert!(d.rotation.angle() < 1e-9, "frame {f}");
        }
        // The tree message gains the group's own edge and the bridge edge.
        assert_eq!(a.edges.len(), 2);
        assert!(a.detached.is_empty());
        assert_eq!((a.edges[1].a, a.edges[1].b), (2, 1));
        // Direct 30->10 failed, then 30->20 failed, then 30->25, 25->20, 20->15, 15->10.
        assert_eq!(calls.len(), 7, "{calls:?}");
        // With the hop check, one more: the skip pair 25->15 (30->20 and 20->10 had failed).
        let mut a = alignment();
        let mut calls = Vec::new();
        let checked = BridgeParams {
            verify_hops: true,
            ..single.clone()
        };
        bridge_unaligned(
            &mut a,
            &available,
            &checked,
            |_, _| 0.5,
            aligner(6, &mut calls),
        );
        assert_eq!(calls.len(), 8, "{calls:?}");
        assert!(a.unaligned.is_empty());
    }

    /// Exact pairs between frames at most 6 apart (inliers 100 - gap), and the skip pair
    /// 25 -> 15 on `skip_inliers`, except that the hop 25 -> 20 rests on look-alike texture:
    /// 8 degrees off.
    fn aligner_with_a_wrong_hop(
        skip_inliers: u32,
        calls: &mut Vec<(u64, u64)>,
    ) -> impl FnMut(u64, u64) -> Result<PairAlignment, PairFailure> + '_ {
        let mut exact = aligner(6, calls);
        move |a, b| {
            let wrong = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 8f64.to_radians());
            match (a, b) {
                (25, 20) => exact(a, b).map(|p| PairAlignment {
                    b_from_a: wrong * p.b_from_a,
                    ..p
                }),
                (25, 15) => Ok(PairAlignment {
                    b_from_a: walk(15).inverse() * walk(25),
                    inliers: skip_inliers,
                    ..exact(24, 20).expect("4 apart")
                }),
                _ => exact(a, b),
            }
        }
    }

    #[test]
    fn a_chain_whose_hops_a_stronger_skip_pair_contradicts_is_not_used() {
        let available: Vec<u64> = (0..40).collect();
        // The first chain, 30 -> 25 -> 20 -> 15 -> 10, carries the wrong hop; the skip pair
        // 25 -> 15 (100 inliers, more than either hop through 20) refuses it, and the next
        // candidate, 34 -> 28 -> 22 -> 16 -> 10, places the group exactly.
        let checked = BridgeParams {
            verify_hops: true,
            ..BridgeParams::default()
        };
        let mut a = alignment();
        let mut calls = Vec::new();
        let made = bridge_unaligned(
            &mut a,
            &available,
            &checked,
            |_, _| 0.5,
            aligner_with_a_wrong_hop(100, &mut calls),
        );
        let refused: Vec<String> = made
            .failed_hops
            .iter()
            .filter(|(_, _, f)| f.kind() == "hops_inconsistent")
            .map(|(x, y, f)| format!("{x}->{y}: {f}"))
            .collect();
        assert_eq!(
            refused,
            vec!["25->15: hops inconsistent: the two hops through frame 20 and this pair disagree by 8.0 deg / 0.07 m"]
        );
        assert_eq!(made.bridges.len(), 1);
        assert_eq!(made.bridges[0].chain, vec![34, 28, 22, 16, 10]);
        let worst = worst_rotation_deg_from(&a, 0);
        assert!(worst < 1e-9f64.to_degrees(), "{worst}");
        // Off, or with a skip pair weaker than the hops (90 inliers), the wrong chain is
        // used: no second chain reaches another aligned key frame (frame 0) within the
        // budget, so nothing contradicts it, and the group lands 8 degrees off.
        for (params, skip) in [(BridgeParams::default(), 100), (checked, 90)] {
            let mut a = alignment();
            let mut calls = Vec::new();
            let made = bridge_unaligned(
                &mut a,
                &available,
                &params,
                |_, _| 0.5,
                aligner_with_a_wrong_hop(skip, &mut calls),
            );
            assert_eq!(made.bridges.len(), 1);
            assert_eq!(made.bridges[0].chain, vec![30, 25, 20, 15, 10]);
            let worst = worst_rotation_deg_from(&a, 0);
            assert!(worst > 7.9, "{worst}");
        }
    }

    #[test]
    fn a_chain_that_cannot_close_leaves_the_group_unaligned() {
        let mut a = alignment();
        // Frames 12..=28 are missing (no pixels or depth): nothing to bridge through.
        let available: Vec<u64> = (0..12).chain(29..40).collect();
        let before = a.root_from_camera.clone();
        let mut calls = Vec::new();
        let bridges = bridge_unaligned(
            &mut a,
            &available,
            &BridgeParams::default(),
            |_, _| 0.5,
            aligner(6, &mut calls),
        )
        .bridges;
        assert!(bridges.is_empty());
        assert_eq!(a.unaligned, vec![2, 3]);
        assert_eq!(a.root_from_camera, before);
        // Bounded work: at most max_pairs_per_bridge per try, max_tries_per_group tries.
        let p = BridgeParams::default();
        assert!(calls.len() <= p.max_pairs_per_bridge * p.max_tries_per_group);
    }

    #[test]
    fn off_and_out_of_reach_do_nothing() {
        let mut a = alignment();
        let available: Vec<u64> = (0..40).collect();
        let mut calls = Vec::new();
        let made = bridge_unaligned(
            &mut a,
            &available,
            &BridgeParams::off(),
            |_, _| 0.5,
            aligner(6, &mut calls),
        );
        assert!(made.bridges.is_empty() && calls.is_empty());
        let short = BridgeParams {
            max_gap_frames: 15,
            max_odometry_frames: 15,
            ..BridgeParams::default()
        };
        let made = bridge_unaligned(
            &mut a,
            &available,
            &short,
            |_, _| 0.5,
            aligner(6, &mut calls),
        );
        assert!(made.bridges.is_empty() && calls.is_empty(), "{calls:?}");
    }

    #[test]
    fn two_chains_that_agree_place_the_group_and_two_that_disagree_do_not() {
        let available: Vec<u64> = (0..40).collect();
        // Room for the 30-frame chain to frame 0 (15 pairs with halving).
        let roomy = BridgeParams {
            max_pairs_per_bridge: 20,
            ..BridgeParams::default()
        };
        // Both chains (30 -> 10 and 30 -> 0) are exact: placed, by the nearer one.
        let mut a = alignment();
        let mut calls = Vec::new();
        let made = bridge_unaligned(
            &mut a,
            &available,
            &roomy,
            |_, _| 0.5,
            aligner(6, &mut calls),
        );
        assert!(
            calls.iter().any(|&(_, y)| y == 0),
            "no second chain: {calls:?}"
        );
        assert_eq!(made.refused, 0);
        assert_eq!(made.bridges.len(), 1);
        assert_eq!(made.bridges[0].to, 1);
        assert!(a.unaligned.is_empty());
        // The hop into frame 0 is 10 cm off: the chains disagree and neither is trusted.
        let mut a = alignment();
        let mut exact = aligner(6, &mut calls);
        let biased = |x: u64, y: u64| {
            let mut p = exact(x, y)?;
            if y == 0 {
                p.b_from_a = Translation3::new(0.1, 0.0, 0.0) * p.b_from_a;
            }
            Ok(p)
        };
        let made = bridge_unaligned(
            &mut a,
            &available,
            &BridgeParams {
                max_disagreement_m: 0.05,
                ..roomy
            },
            |_, _| 0.5,
            biased,
        );
        assert_eq!(made.refused, 1);
        assert!(made.bridges.is_empty());
        assert_eq!(a.unaligned, vec![2, 3]);
        assert!(a.root_from_camera[2].is_none() && a.root_from_camera[3].is_none());
    }

    /// Key frames 0, 10, 30 and 80 with poses (frame 20 has none, so 10 and 30 are
    /// consecutive): each consecutive pair within the gap gets its chain through the
    /// ordinary frames, exact here, with the hops' uncertainty in quadrature.
    #[test]
    fn odometry_measures_consecutive_key_frames_through_the_ordinary_frames() {
        let frames = vec![0, 10, 20, 30, 80];
        let root_from = |f: u64| Some(walk(0).inverse() * walk(f));
        let a = Alignment {
            method: "align.mst".into(),
            frames,
            root: 0,
            root_from_camera: vec![
                root_from(0),
                root_from(10),
                None,
                root_from(30),
                root_from(80),
            ],
            edges: Vec::new(),
            detached: Vec::new(),
            attempts: Vec::new(),
            unaligned: vec![2],
            unverified_joins: Vec::new(),
            uncertain_joins: Vec::new(),
        };
        let available: Vec<u64> = (0..=80).collect();
        let mut calls = Vec::new();
        let pg = PoseGraphParams::default();
        let got = odometry_constraints(
            &a,
            &available,
            &BridgeParams::default(),
            &pg,
            aligner(6, &mut calls),
        );
        // 30 -> 80 is 50 frames apart, past the 40-frame gap.
        let ends: Vec<(usize, usize)> = got.iter().map(|c| (c.a, c.b)).collect();
        assert_eq!(ends, [(0, 1), (1, 3)]);
        for c in &got {
            let want = walk(a.frames[c.b]).inverse() * walk(a.frames[c.a]);
            let off = (c.b_from_a.inverse() * want).translation.vector.norm();
            assert!(off < 1e-9, "{off}");
        }
        // 0 -> 10 halves once (5-frame hops, two of them); 10 -> 30 twice (four).
        let hop = pair_sigma_m(0.01, 95, &pg);
        assert!((got[0].sigma_m.expect("chain") - hop * 2f64.sqrt()).abs() < 1e-12);
        assert!((got[1].sigma_m.expect("chain") - hop * 2.0).abs() < 1e-12);
        assert!(!calls.iter().any(|&(x, y)| x == 80 || y == 80));
    }
}
