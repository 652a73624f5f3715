//! Checking each tree edge against the other views it connects.
//!
//! A tree edge joins two subtrees, and so decides where every frame of one side sits
//! relative to every frame of the other. A wrong edge (look-alike walls, a symmetric room)
//! passes its own gates, but the frames around it then overlap wrongly: points of one side
//! land in front of the other side's surfaces or on different colours. The check uses only
//! depth and pixels already held, so it costs no matching; pairs of views that do not
//! overlap say nothing and are skipped.

use std::collections::{BTreeMap, HashMap};

use crate::consistency::depth_consistency;
use crate::error::{AlignError, PairFailure};
use crate::pairwise::{DepthNoise, FrameView, PairAlignment};
use crate::tree::{align_mst, Alignment, MstParams};

/// Tree edges [`align_mst_view_checked`] may refuse (one per round) in the stage and the
/// bench.
pub const VIEW_CHECK_ROUNDS: usize = 6;

/// Tuning of [`inconsistent_edges`].
#[derive(Debug, Clone, PartialEq)]
pub struct ViewCheckParams {
    /// Pairs of views checked, per tree edge (most similar first); 0 = off.
    pub pairs_per_edge: usize,
    /// A pair counts once this many of its points were comparable.
    pub min_comparable: usize,
    /// A pair disagrees when fewer of its comparable points agree in depth...
    pub min_depth_ratio: f64,
    /// ...or fewer of the agreeing ones in colour.
    pub min_colour_ratio: f64,
    /// Pixel stride of the consistency check.
    pub stride_px: usize,
    /// An edge is blamed when at least two checked pairs through it disagree and they are
    /// at least this share of the checked pairs through it (1.0: one agreeing pair clears it).
    pub min_disagreeing_share: f64,
    /// Blamed edges [`align_mst_view_checked`] tries refusing per round, best ranked first:
    /// the first whose rebuilt tree no checked view contradicts is refused, else the first
    /// ranked (1: the first ranked, unseen). A pair of views that disagrees blames every
    /// edge on its path alike, so a wrong edge deep in a subtree and the right edge that
    /// hangs the subtree on the tree collect the same evidence; only the tree each refusal
    /// leaves tells them apart.
    pub lookahead: usize,
}

impl Default for ViewCheckParams {
    fn default() -> Self {
        Self {
            pairs_per_edge: 4,
            min_comparable: 300,
            min_depth_ratio: 0.9,
            min_colour_ratio: 0.8,
            stride_px: 8,
            min_disagreeing_share: 0.8,
            lookahead: 3,
        }
    }
}

/// A tree edge its surrounding views contradict.
#[derive(Debug, Clone, PartialEq)]
pub struct EdgeVerdict {
    /// Positions of the edge's frames.
    pub a: usize,
    pub b: usize,
    /// Checked pairs of views whose tree path runs through the edge and disagree, and
    /// those that agree (too few to clear it).
    pub disagreed: usize,
    pub agreed: usize,
    /// Lowest depth ratio among them.
    pub worst_depth_ratio: f64,
    /// The edge's own inliers.
    pub inliers: u32,
}

/// Each aligned position's parent edge (index into `alignment.edges`) and depth in the tree.
fn tree_parents(alignment: &Alignment) -> (Vec<Option<(usize, usize)>>, Vec<usize>) {
    let n = alignment.frames.len();
    let mut adj: Vec<Vec<(usize, usize)>> = vec![Vec::new(); n];
    for (k, e) in alignment.edges.iter().enumerate() {
        if e.a < n && e.b < n {
            adj[e.a].push((e.b, k));
            adj[e.b].push((e.a, k));
        }
    }
    let mut parent: Vec<Option<(usize, usize)>> = vec![None; n];
    let mut depth = vec![usize::MAX; n];
    if alignment.root < n {
        depth[alignment.root] = 0;
        let mut queue = std::collections::VecDeque::from([alignment.root]);
        while let Some(p) = queue.pop_front() {
            for &(q, k) in &adj[p] {
                if depth[q] == usize::MAX {
                    depth[q] = depth[p] + 1;
                    parent[q] = Some((p, k));
                    queue.push_back(q);
                }
            }
        }
    }
    (parent, depth)
}

/// Edge indices on the tree path between `i` and `j` (`None` when not connected).
fn path_edges(
    parent: &[Option<(usize, usize)>],
    depth: &[usize],
    mut i: usize,
    mut j: usize,
) -> Option<Vec<usize>> {
    if depth[i] == usize::MAX || depth[j] == usize::MAX {
        return None;
    }
    let mut out = Vec::new();
    while i != j {
        let up = if depth[i] >= depth[j] { &mut i } else { &mut j };
        let (p, k) = parent[*up]?;
        out.push(k);
        *up = p;
    }
    Some(out)
}

/// Whether an edge that `bad` checked pairs contradict and `good` pairs support is blamed.
///
/// In a symmetric room a look-alike pose can make a few overlapping views agree by chance
/// (walls at right angles match walls), so a share below 1 lets a clear majority against an
/// edge outvote them; two disagreeing pairs are always needed.
fn blamed(bad: usize, good: usize, min_share: f64) -> bool {
    bad >= 2 && bad as f64 >= min_share * (bad + good) as f64
}

/// Orders blamed edges least supported first: an edge no pair agrees with is refused
/// before one that a few look-alike views agree with, however many pairs run through the
/// latter (right edges next to a wrong one collect its disagreements too); then by count,
/// then by the worst depth agreement, then by the edge's inliers: a leaf frame whose only
/// comparable views run through two edges blames both alike, and the one resting on fewer
/// inliers is the likelier culprit (a wrong pair's pose can leave its own frame comparable
/// with nothing, so its views never testify against it alone).
fn rank(verdicts: &mut [EdgeVerdict]) {
    let share = |v: &EdgeVerdict| v.disagreed as f64 / (v.disagreed + v.agreed).max(1) as f64;
    verdicts.sort_by(|x, y| {
        share(y)
            .total_cmp(&share(x))
            .then(y.disagreed.cmp(&x.disagreed))
            .then(x.worst_depth_ratio.total_cmp(&y.worst_depth_ratio))
            .then(x.inliers.cmp(&y.inliers))
    });
}

/// Tree edges that the views they put side by side contradict, least supported first ([`rank`]).
///
/// Pairs of aligned key frames that are not tree edges are checked in order of similarity
/// (up to `pairs_per_edge` per edge in all): their relative pose composed through the tree
/// must make their depth maps agree. A pair that disagrees implicates every edge on its tree
/// path, one that agrees supports them, so an edge is blamed when at least two pairs
/// through it disagree and they make `min_disagreeing_share` of its checked pairs; on a chain with one wrong link that is the link every
/// disagreeing pair runs through. `views` are the key frames' views by position.
pub fn inconsistent_edges(
    alignment: &Alignment,
    views: &[FrameView],
    similarity: &[f64],
    noise: &DepthNoise,
    params: &ViewCheckParams,
) -> Vec<EdgeVerdict> {
    check_tree(alignment, views, similarity, noise, params)
}

/// [`inconsistent_edges`].
fn check_tree(
    alignment: &Alignment,
    views: &[FrameView],
    similarity: &[f64],
    noise: &DepthNoise,
    params: &ViewCheckParams,
) -> Vec<EdgeVerdict> {
    let n = alignment.frames.len();
    if params.pairs_per_edge == 0
        || views.len() < n
        || similarity.len() != n * n
        || alignment.edges.is_empty()
    {
        return Vec::new();
    }
    let (parent, depth) = tree_parents(alignment);
    let tree_pairs: std::collections::BTreeSet<(usize, usize)> = alignment
        .edges
        .iter()
        .map(|e| (e.a.min(e.b), e.a.max(e.b)))
        .collect();
    let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            let aligned =
                alignment.root_from_camera[i].is_some() && alignment.root_from_camera[j].is_some();
            if aligned && !tree_pairs.contains(&(i, j)) {
                pairs.push((0.5 * (similarity[i * n + j] + similarity[j * n + i]), i, j));
            }
        }
    }
    pairs.sort_by(|x, y| y.0.total_cmp(&x.0).then((x.1, x.2).cmp(&(y.1, y.2))));
    let budget = params.pairs_per_edge * alignment.edges.len();
    let m = alignment.edges.len();
    let (mut bad, mut good, mut worst) = (vec![0usize; m], vec![0usize; m], vec![1.0f64; m]);
    // Which checked pairs disagree through each edge, to tell when one edge's evidence is
    // wholly another's.
    let mut bad_pairs: Vec<Vec<usize>> = vec![Vec::new(); m];
    let mut compared = 0usize;
    for &(_, i, j) in &pairs {
        if compared >= budget {
            break;
        }
        let (Some(root_from_i), Some(root_from_j)) =
            (alignment.root_from_camera[i], alignment.root_from_camera[j])
        else {
            continue;
        };
        let j_from_i = root_from_j.inverse() * root_from_i;
        let c = depth_consistency(&views[i], &views[j], &j_from_i, noise, params.stride_px);
        if c.agree + c.violate < params.min_comparable {
            continue;
        }
        let Some(path) = path_edges(&parent, &depth, i, j) else {
            continue;
        };
        compared += 1;
        let disagrees =
            c.ratio() < params.min_depth_ratio || c.colour_ratio() < params.min_colour_ratio;
        for k in path {
            if disagrees {
                bad[k] += 1;
                bad_pairs[k].push(compared);
                worst[k] = worst[k].min(c.ratio());
            } else {
                good[k] += 1;
            }
        }
    }
    let blamed_edges: Vec<usize> = (0..m)
        .filter(|&k| blamed(bad[k], good[k], params.min_disagreeing_share))
        .collect();
    let mut out: Vec<EdgeVerdict> = blamed_edges
        .iter()
        .map(|&k| EdgeVerdict {
            a: alignment.edges[k].a,
            b: alignment.edges[k].b,
            disagreed: bad[k],
            agreed: good[k],
            worst_depth_ratio: worst[k],
            inliers: alignment.edges[k].inliers,
        })
        .collect();
    rank(&mut out);
    explain_away(
        &mut out,
        |v| {
            let k = blamed_edges
                .iter()
                .copied()
                .find(|&k| alignment.edges[k].a == v.a && alignment.edges[k].b == v.b);
            k.map_or(&[][..], |k| &bad_pairs[k][..])
        },
        |v| {
            alignment
                .uncertain_joins
                .iter()
                .any(|&(a, b)| (a, b) == (v.a, v.b) || (b, a) == (v.a, v.b))
        },
    );
    out
}

/// Moves to the front, in place of the first-ranked edge, a blamed edge that joined the
/// tree as uncertain (its rotation's predicted spread above
/// [`crate::tree::MstParams::defer_rotation_sigma_deg`]) through which every pair that
/// disagrees through the first also runs, when the first is not uncertain itself.
///
/// The views cannot tell such two edges apart: each disagreement the first collects, the
/// other collects too, and the other may collect a few agreements from look-alike views
/// that its own wrong pose makes (a near-symmetric room), which [`rank`] reads as support.
/// Its own fit then says which is the likelier wrong one. (Preferring the edge on fewer
/// inliers instead made one layout of the bench worse: README.)
fn explain_away<'a>(
    verdicts: &mut [EdgeVerdict],
    bad_pairs: impl Fn(&EdgeVerdict) -> &'a [usize],
    uncertain: impl Fn(&EdgeVerdict) -> bool,
) {
    let Some(first) = verdicts.first() else {
        return;
    };
    if uncertain(first) {
        return;
    }
    let covered = bad_pairs(first);
    let other = verdicts
        .iter()
        .enumerate()
        .skip(1)
        .filter(|(_, v)| uncertain(v))
        .find(|(_, v)| {
            let theirs = bad_pairs(v);
            covered.iter().all(|p| theirs.contains(p))
        })
        .map(|(i, _)| i);
    if let Some(i) = other {
        verdicts[..=i].rotate_right(1);
    }
}

/// `align.mst` with its tree edges checked against the views they connect: an edge the
/// views contradict is refused ([`PairFailure::ViewsInconsistent`]) and the tree is rebuilt
/// without it (Kruskal then takes the next best pair), for up to `max_rounds` rounds. The
/// first ranked blamed edge is refused, unless refusing one of the next
/// ([`ViewCheckParams::lookahead`] in all) leaves a tree no checked view contradicts while
/// refusing the first does not. Pairs are aligned once across rounds and trials.
#[allow(clippy::too_many_arguments)]
pub fn align_mst_view_checked<F>(
    frames: &[u64],
    similarity: &[f64],
    params: &MstParams,
    views: &[FrameView],
    noise: &DepthNoise,
    check: &ViewCheckParams,
    max_rounds: usize,
    mut align: F,
) -> Result<Alignment, AlignError>
where
    F: FnMut(usize, usize) -> Result<PairAlignment, PairFailure>,
{
    let mut done: HashMap<(usize, usize), Result<PairAlignment, PairFailure>> = HashMap::new();
    let build = |refused: &BTreeMap<(usize, usize), PairFailure>| {
        align_mst(frames, similarity, params, |i, j| {
            let key = (i.min(j), i.max(j));
            if let Some(f) = refused.get(&key) {
                return Err(f.clone());
            }
            let r = done
                .entry(key)
                .or_insert_with(|| align(key.0, key.1))
                .clone();
            if (i, j) == key {
                r
            } else {
                r.map(|p| PairAlignment {
                    b_from_a: p.b_from_a.inverse(),
                    ..p
                })
            }
        })
    };
    refuse_by_views(frames, max_rounds, check.lookahead, build, |t| {
        check_tree(t, views, similarity, noise, check)
    })
}

/// The rounds of [`align_mst_view_checked`] over any tree builder (`refused` pairs fail) and
/// any check of a tree.
fn refuse_by_views<B, C>(
    frames: &[u64],
    max_rounds: usize,
    lookahead: usize,
    mut build: B,
    mut check: C,
) -> Result<Alignment, AlignError>
where
    B: FnMut(&BTreeMap<(usize, usize), PairFailure>) -> Result<Alignment, AlignError>,
    C: FnMut(&Alignment) -> Vec<EdgeVerdict>,
{
    let refusal = |v: &EdgeVerdict| {
        (
            (v.a.min(v.b), v.a.max(v.b)),
            PairFailure::ViewsInconsistent {
                disagreed: v.disagreed,
                agreed: v.agreed,
                worst_depth_ratio: v.worst_depth_ratio,
            },
        )
    };
    let mut refused: BTreeMap<(usize, usize), PairFailure> = BTreeMap::new();
    let mut alignment = build(&refused)?;
    // The chosen trial's verdicts, when its look-ahead already checked it.
    let mut checked: Option<Vec<EdgeVerdict>> = None;
    for round in 0..max_rounds {
        let bad = checked.take().unwrap_or_else(|| check(&alignment));
        for v in &bad {
            tracing::debug!(
                "view check round {round}: edge {}-{} blamed by {} pairs, {} agree (worst depth {:.2}, {} inliers)",
                frames[v.a], frames[v.b], v.disagreed, v.agreed, v.worst_depth_ratio, v.inliers
            );
        }
        // The first ranked refusal, kept unless a later candidate's tree is clean. A
        // clean tree, not a better tally of agreements: in a symmetric room a wrong
        // placement wins look-alike agreements, and a tally then refused right edges
        // round after round around the wrong one (README).
        let mut chosen = None;
        for (k, v) in bad.iter().take(lookahead.max(1)).enumerate() {
            let (key, failure) = refusal(v);
            let mut trial = refused.clone();
            trial.insert(key, failure.clone());
            let rebuilt = build(&trial)?;
            let verdicts = (lookahead > 1).then(|| check(&rebuilt));
            let clean = verdicts.as_ref().is_some_and(Vec::is_empty);
            tracing::debug!(
                "view check round {round}: refusing {}-{} leaves a {} tree",
                frames[v.a],
                frames[v.b],
                if clean { "clean" } else { "contradicted" }
            );
            if k == 0 || clean {
                chosen = Some((key, failure, rebuilt, verdicts));
            }
            if clean {
                break;
            }
        }
        let Some((key, failure, rebuilt, verdicts)) = chosen else {
            return Ok(alignment);
        };
        refused.insert(key, failure);
        alignment = rebuilt;
        checked = verdicts;
    }
    Ok(alignment)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::DepthView;
    use crate::tree::{compose_from_root, AlignedEdge};
    use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
    use sm_messages::CameraIntrinsics;

    const K: CameraIntrinsics = CameraIntrinsics {
        fx: 60.0,
        fy: 60.0,
        cx: 39.5,
        cy: 29.5,
        width: 80,
        height: 60,
    };

    /// Depth seen from `world_from_camera` inside the room [-3, 3] x [-1.5, 1.5] x [-2, 4].
    fn room_depth(world_from_camera: &Isometry3<f64>) -> Vec<f32> {
        let (lo, hi) = ([-3.0, -1.5, -2.0], [3.0, 1.5, 4.0]);
        let c = world_from_camera.translation.vector;
        let mut out = Vec::with_capacity(80 * 60);
        for v in 0..60 {
            for u in 0..80 {
                let d_cam = Vector3::new((u as f64 - K.cx) / K.fx, (v as f64 - K.cy) / K.fy, 1.0);
                let d = world_from_camera.rotation * d_cam;
                let t = (0..3)
                    .filter(|&a| d[a].abs() > 1e-12)
                    .map(|a| ((if d[a] > 0.0 { hi[a] } else { lo[a] }) - c[a]) / d[a])
                    .fold(f64::INFINITY, f64::min);
                out.push(t as f32);
            }
        }
        out
    }

    fn camera(x: f64, yaw_deg: f64) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(x, 0.0, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), yaw_deg.to_radians()),
        )
    }

    /// Four views of the room, chained 0-1-2-3; edge 1-2 `wrong_by` off (rotation, degrees).
    fn chain(wrong_by_deg: f64) -> (Alignment, Vec<Vec<f32>>) {
        let world_from: Vec<Isometry3<f64>> = (0..4)
            .map(|k| camera(0.3 * k as f64, -20.0 + 12.0 * k as f64))
            .collect();
        let depths: Vec<Vec<f32>> = world_from.iter().map(room_depth).collect();
        let edge = |a: usize, b: usize, err_deg: f64| AlignedEdge {
            a,
            b,
            weight: 0.9,
            b_from_a: UnitQuaternion::from_axis_angle(&Vector3::y_axis(), err_deg.to_radians())
                * (world_from[b].inverse() * world_from[a]),
            inliers: 100,
            rmse_m: 0.01,
        };
        let edges = vec![edge(0, 1, 0.0), edge(1, 2, wrong_by_deg), edge(2, 3, 0.0)];
        let root_from_camera = compose_from_root(4, 0, &edges);
        let a = Alignment {
            method: "align.mst".into(),
            frames: vec![0, 10, 20, 30],
            root: 0,
            root_from_camera,
            edges,
            detached: Vec::new(),
            attempts: Vec::new(),
            unaligned: Vec::new(),
            unverified_joins: Vec::new(),
            uncertain_joins: Vec::new(),
        };
        (a, depths)
    }

    fn views(depths: &[Vec<f32>]) -> Vec<FrameView<'_>> {
        depths
            .iter()
            .map(|d| FrameView {
                intrinsics: K,
                depth: DepthView::new(80, 60, d).unwrap(),
                boxes: &[],
                rgb: None,
                labelled: &[],
            })
            .collect()
    }

    /// A pair alignment on 100 of 200 matches.
    fn pair(b_from_a: Isometry3<f64>) -> PairAlignment {
        PairAlignment {
            b_from_a,
            inliers: 100,
            candidates: 200,
            rmse_m: 0.01,
            box_filtered: false,
            icp: Default::default(),
            fit: Default::default(),
        }
    }

    fn similarity() -> Vec<f64> {
        (0..16)
            .map(|k| {
                let (i, j) = (k / 4, k % 4);
                1.0 - 0.1 * (i as f64 - j as f64).abs()
            })
            .collect()
    }

    #[test]
    fn an_edge_is_blamed_by_two_disagreeing_pairs_making_the_share() {
        // A share of 1: any agreeing pair clears the edge.
        assert!(blamed(2, 0, 1.0));
        assert!(!blamed(9, 1, 1.0));
        // A share of 0.75: nine against one is blamed, three against one is, two against one is not.
        assert!(blamed(9, 1, 0.75));
        assert!(blamed(3, 1, 0.75));
        assert!(!blamed(2, 1, 0.75));
        // One disagreeing pair is never enough, whatever the share.
        assert!(!blamed(1, 0, 0.5));
        assert!(!blamed(0, 0, 0.0));
    }

    #[test]
    fn the_edge_no_view_supports_ranks_before_a_busier_supported_one() {
        let v = |a, disagreed, agreed, worst, inliers| EdgeVerdict {
            a,
            b: a + 1,
            disagreed,
            agreed,
            worst_depth_ratio: worst,
            inliers,
        };
        let mut out = vec![
            v(0, 9, 1, 0.2, 50),
            v(2, 3, 0, 0.5, 50),
            v(4, 3, 0, 0.1, 50),
            v(6, 4, 0, 0.9, 50),
            // The same evidence against two edges: the one on fewer inliers goes first.
            v(8, 4, 0, 0.9, 70),
            v(10, 4, 0, 0.9, 300),
        ];
        rank(&mut out);
        let order: Vec<usize> = out.iter().map(|e| e.a).collect();
        assert_eq!(order, vec![6, 8, 10, 4, 2, 0]);
    }

    #[test]
    fn an_edge_whose_every_disagreement_an_uncertain_edge_shares_is_not_blamed_first() {
        let v = |a, disagreed, agreed, inliers| EdgeVerdict {
            a,
            b: a + 1,
            disagreed,
            agreed,
            worst_depth_ratio: 0.96,
            inliers,
        };
        // A right leaf edge behind a wrong, uncertain one: the leaf's 6 views disagree
        // through both; the wrong pose's own views agree twice by look-alike.
        let pairs = |e: &EdgeVerdict| -> &'static [usize] {
            match e.a {
                0 => &[1, 2, 3, 4, 5, 6],
                10 | 30 => &[0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10],
                _ => &[20, 21],
            }
        };
        let uncertain = |e: &EdgeVerdict| e.a == 10 || e.a == 20;
        let order = |out: &[EdgeVerdict]| out.iter().map(|e| e.a).collect::<Vec<_>>();
        let mut out = vec![v(0, 6, 0, 302), v(10, 11, 2, 70), v(20, 2, 0, 40)];
        rank(&mut out);
        assert_eq!(order(&out), vec![0, 20, 10]);
        explain_away(&mut out, pairs, uncertain);
        assert_eq!(order(&out), vec![10, 0, 20]);
        // A certain edge sharing every disagreement leaves rank's order (fewer inliers
        // alone is no evidence), and so does an uncertain one that misses one of them.
        let mut out = vec![v(0, 6, 0, 302), v(30, 11, 2, 70), v(20, 2, 0, 40)];
        rank(&mut out);
        explain_away(&mut out, pairs, uncertain);
        assert_eq!(order(&out), vec![0, 20, 30]);
        // Nor when the first is uncertain itself.
        let mut out = vec![v(20, 6, 0, 40), v(10, 11, 2, 70)];
        explain_away(&mut out, pairs, uncertain);
        assert_eq!(order(&out), vec![20, 10]);
    }

    #[test]
    fn a_right_chain_passes_and_a_wrong_edge_is_found_by_the_views_around_it() {
        let params = ViewCheckParams {
            min_comparable: 100,
            stride_px: 2,
            ..ViewCheckParams::default()
        };
        let (right, depths) = chain(0.0);
        let v = views(&depths);
        let noise = DepthNoise::EXACT;
        assert!(inconsistent_edges(&right, &v, &similarity(), &noise, &params).is_empty());
        let (wrong, depths) = chain(15.0);
        let v = views(&depths);
        let bad = inconsistent_edges(&wrong, &v, &similarity(), &noise, &params);
        // Every pair that is not an edge runs through the wrong link and disagrees; the
        // right links each carry only some of them, so the wrong one ranks first.
        assert_eq!((bad[0].a, bad[0].b), (1, 2), "{bad:?}");
        assert_eq!(bad[0].disagreed, 3);
        assert!(bad[1..].iter().all(|v| v.disagreed < 3), "{bad:?}");
        // Off: nothing checked.
        let off = ViewCheckParams {
            pairs_per_edge: 0,
            ..params
        };
        assert!(inconsistent_edges(&wrong, &v, &similarity(), &noise, &off).is_empty());
    }

    #[test]
    fn the_driver_refuses_the_contradicted_pair_and_rebuilds_the_tree() {
        let world_from: Vec<Isometry3<f64>> = (0..4)
            .map(|k| camera(0.3 * k as f64, -20.0 + 12.0 * k as f64))
            .collect();
        let depths: Vec<Vec<f32>> = world_from.iter().map(room_depth).collect();
        let v = views(&depths);
        // The wrong pair (1, 2) is the most similar one, so Kruskal takes it first.
        let mut sim = similarity();
        sim[4 + 2] = 0.99;
        sim[2 * 4 + 1] = 0.99;
        let align = |a: usize, b: usize| -> Result<PairAlignment, PairFailure> {
            let err = if (a.min(b), a.max(b)) == (1, 2) {
                15.0f64
            } else {
                0.0
            };
            Ok(pair(
                UnitQuaternion::from_axis_angle(&Vector3::y_axis(), err.to_radians())
                    * (world_from[b].inverse() * world_from[a]),
            ))
        };
        let check = ViewCheckParams {
            min_comparable: 100,
            stride_px: 2,
            ..ViewCheckParams::default()
        };
        let frames = [0, 10, 20, 30];
        let params = MstParams {
            verify_triangles: 0,
            ..MstParams::default()
        };
        let noise = DepthNoise::EXACT;
        let plain =
            align_mst_view_checked(&frames, &sim, &params, &v, &noise, &check, 0, align).unwrap();
        assert!(plain
            .edges
            .iter()
            .any(|e| (e.a.min(e.b), e.a.max(e.b)) == (1, 2)));
        let checked =
            align_mst_view_checked(&frames, &sim, &params, &v, &noise, &check, 3, align).unwrap();
        assert!(checked
            .edges
            .iter()
            .all(|e| (e.a.min(e.b), e.a.max(e.b)) != (1, 2)));
        assert!(checked
            .attempts
            .iter()
            .any(|t| matches!(t.failure, Some(PairFailure::ViewsInconsistent { .. }))));
        let root = checked.root;
        for p in 0..4 {
            let want = world_from[root].inverse() * world_from[p];
            let got = checked.root_from_camera[p].unwrap();
            let d = want.inverse() * got;
            assert!(d.rotation.angle() < 1e-9 && d.translation.vector.norm() < 1e-9);
        }
    }

    #[test]
    fn looking_ahead_refuses_the_edge_whose_refusal_leaves_a_clean_tree() {
        // A right edge (0, 1) hangs frame 1, through which a wrong edge (1, 2) hangs the
        // rest; the wrong edge's pose makes one look-alike view agree, so the right edge,
        // blamed by fewer pairs that all disagree, ranks first. Only refusing the wrong
        // one leaves a tree no view contradicts.
        let frames = [0, 10, 20, 30];
        let mut sim = vec![0.3; 16];
        for (i, j, w) in [
            (0, 1, 0.99),
            (1, 2, 0.98),
            (2, 3, 0.97),
            (0, 2, 0.6),
            (1, 3, 0.4),
        ] {
            sim[i * 4 + j] = w;
            sim[j * 4 + i] = w;
        }
        let params = MstParams {
            verify_triangles: 0,
            ..MstParams::default()
        };
        let build = |refused: &BTreeMap<(usize, usize), PairFailure>| {
            align_mst(&frames, &sim, &params, |i, j| {
                if let Some(f) = refused.get(&(i.min(j), i.max(j))) {
                    return Err(f.clone());
                }
                Ok(pair(Isometry3::identity()))
            })
        };
        let has = |t: &Alignment, a: usize, b: usize| {
            t.edges
                .iter()
                .any(|e| (e.a.min(e.b), e.a.max(e.b)) == (a, b))
        };
        let verdict = |a, b, disagreed, agreed| EdgeVerdict {
            a,
            b,
            disagreed,
            agreed,
            worst_depth_ratio: 0.5,
            inliers: 100,
        };
        let check = |t: &Alignment| {
            if !has(t, 1, 2) {
                return Vec::new();
            }
            let mut out = Vec::new();
            if has(t, 0, 1) {
                out.push(verdict(0, 1, 3, 0));
            }
            out.push(verdict(1, 2, 5, 1));
            rank(&mut out);
            out
        };
        let refused_pairs = |t: &Alignment| -> Vec<(usize, usize)> {
            t.attempts
                .iter()
                .filter(|a| matches!(a.failure, Some(PairFailure::ViewsInconsistent { .. })))
                .map(|a| (a.a.min(a.b), a.a.max(a.b)))
                .collect()
        };
        let greedy = refuse_by_views(&frames, 6, 1, build, check).unwrap();
        assert_eq!(refused_pairs(&greedy), vec![(0, 1), (1, 2)]);
        let ahead = refuse_by_views(&frames, 6, 3, build, check).unwrap();
        assert_eq!(refused_pairs(&ahead), vec![(1, 2)]);
        assert!(has(&ahead, 0, 1) && !has(&ahead, 1, 2), "{:?}", ahead.edges);
        assert!(ahead.root_from_camera.iter().all(Option::is_some));
    }
}
