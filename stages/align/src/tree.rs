//! Multi-frame alignment (paper §5.2): root selection (Eq. 3), a maximum spanning tree by
//! Kruskal (Eq. 4) over the pairs whose alignment succeeds, and each frame's
//! `root_from_camera` composed along its unique path to the root (Eq. 5). The chronological
//! chain (`align.sequential`) is here too, so both share one output type.

use std::collections::VecDeque;

use nalgebra::Isometry3;
use sm_messages::{Poses, Tree, TreeEdge};

use crate::error::{AlignError, PairFailure};
use crate::kabsch::to_mat4;
use crate::pairwise::PairAlignment;
pub use sm_geometry::DisjointSets;

/// An undirected weighted edge between frame positions `a` and `b`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WeightedEdge {
    pub a: usize,
    pub b: usize,
    pub weight: f64,
}

/// A tree edge with its measured transform.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AlignedEdge {
    pub a: usize,
    pub b: usize,
    pub weight: f64,
    /// Maps frame `a`'s camera to frame `b`'s camera.
    pub b_from_a: Isometry3<f64>,
    pub inliers: u32,
    pub rmse_m: f64,
}

/// A pair whose alignment was attempted, and why it failed when it did.
#[derive(Debug, Clone, PartialEq)]
pub struct PairAttempt {
    pub a: usize,
    pub b: usize,
    pub weight: f64,
    pub failure: Option<PairFailure>,
}

/// Poses of a set of key frames in the root camera's frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Alignment {
    /// Stage kind that produced it (`align.mst`, `align.sequential`).
    pub method: String,
    /// Input-video frame index of each position.
    pub frames: Vec<u64>,
    /// Position of the root frame.
    pub root: usize,
    /// `root_from_camera` per position; `None` when the frame could not be aligned.
    pub root_from_camera: Vec<Option<Isometry3<f64>>>,
    /// The edges used (the tree, or the chain).
    pub edges: Vec<AlignedEdge>,
    /// Tree edges between frames outside the root's component (groups that aligned with
    /// each other but not with the rest), kept for [`crate::bridge::bridge_unaligned`].
    pub detached: Vec<AlignedEdge>,
    /// Every pairwise alignment attempted, in order.
    pub attempts: Vec<PairAttempt>,
    /// Positions left out because no usable edge connects them to the root.
    pub unaligned: Vec<usize>,
    /// Tree edges `(a, b)` that joined two sub-trees of two or more frames with no other
    /// aligned pair between them to confirm them ([`MstParams::verify_links`]); the bridge
    /// step checks them through the ordinary frames ([`crate::bridge::BridgeParams::check_joins`]).
    pub unverified_joins: Vec<(usize, usize)>,
    /// Tree edges `(a, b)` that joined only after every more certain pair, because their
    /// rotation is uncertain ([`MstParams::defer_rotation_sigma_deg`]).
    pub uncertain_joins: Vec<(usize, usize)>,
}

impl Alignment {
    /// The `Poses` message (frame indices, row-major `root_from_camera`).
    pub fn poses(&self) -> Poses {
        Poses {
            root: self.frames[self.root],
            poses: self
                .root_from_camera
                .iter()
                .enumerate()
                .filter_map(|(i, t)| t.as_ref().map(|t| (self.frames[i], to_mat4(t))))
                .collect(),
            unaligned: self.unaligned.iter().map(|&i| self.frames[i]).collect(),
        }
    }

    /// The `Tree` message (frame indices, similarity weight and pair confidence per edge).
    pub fn tree(&self) -> Tree {
        Tree {
            root: self.frames[self.root],
            edges: self
                .edges
                .iter()
                .map(|e| TreeEdge {
                    a: self.frames[e.a],
                    b: self.frames[e.b],
                    weight: e.weight,
                    inliers: e.inliers,
                    rmse_m: e.rmse_m,
                })
                .collect(),
        }
    }

    /// Aligned `(frame index, root_from_camera)` pairs.
    pub fn aligned(&self) -> Vec<(u64, Isometry3<f64>)> {
        self.root_from_camera
            .iter()
            .enumerate()
            .filter_map(|(i, t)| t.map(|t| (self.frames[i], t)))
            .collect()
    }
}

/// Checks an `n x n` row-major similarity matrix.
pub fn check_similarity(similarity: &[f64], n: usize) -> Result<(), AlignError> {
    if n == 0 {
        return Err(AlignError::Empty("no key frames".into()));
    }
    if similarity.len() != n * n {
        return Err(AlignError::InvalidInput(format!(
            "similarity has {} values for {n} frames",
            similarity.len()
        )));
    }
    if similarity.iter().any(|w| !w.is_finite()) {
        return Err(AlignError::InvalidInput("non-finite similarity".into()));
    }
    Ok(())
}

/// Symmetrised weight of a pair (embedding cosines are symmetric up to rounding).
fn weight(similarity: &[f64], n: usize, i: usize, j: usize) -> f64 {
    0.5 * (similarity[i * n + j] + similarity[j * n + i])
}

/// Eq. 3: the frame with the largest summed similarity to all others (lowest position wins
/// ties, so the choice is deterministic).
pub fn select_root(similarity: &[f64], n: usize) -> Result<usize, AlignError> {
    check_similarity(similarity, n)?;
    Ok(select_root_among(similarity, n, &(0..n).collect::<Vec<_>>()).unwrap_or(0))
}

fn select_root_among(similarity: &[f64], n: usize, members: &[usize]) -> Option<usize> {
    let score = |i: usize| -> f64 {
        (0..n)
            .filter(|&j| j != i)
            .map(|j| weight(similarity, n, i, j))
            .sum()
    };
    let mut best: Option<(usize, f64)> = None;
    for &i in members {
        let s = score(i);
        if best.is_none_or(|(_, bs)| s > bs) {
            best = Some((i, s));
        }
    }
    best.map(|(i, _)| i)
}

/// Edges by decreasing weight, ties by position, so Kruskal is deterministic.
fn sort_desc(edges: &mut [WeightedEdge]) {
    edges.sort_by(|x, y| {
        y.weight
            .total_cmp(&x.weight)
            .then_with(|| (x.a.min(x.b), x.a.max(x.b)).cmp(&(y.a.min(y.b), y.a.max(y.b))))
    });
}

/// Kruskal's maximum spanning forest (Eq. 4) of a graph on `n` nodes.
pub fn maximum_spanning_forest(n: usize, edges: &[WeightedEdge]) -> Vec<WeightedEdge> {
    let mut sorted: Vec<_> = edges
        .iter()
        .filter(|e| e.a < n && e.b < n && e.a != e.b && e.weight.is_finite())
        .copied()
        .collect();
    sort_desc(&mut sorted);
    let mut sets = DisjointSets::new(n);
    sorted
        .into_iter()
        .filter(|e| sets.union(e.a, e.b))
        .collect()
}

/// Eq. 5: `root_from_camera` of every node reachable from `root` through `edges`, composed
/// along the unique tree path `v0 = i, ..., vm = root` as
/// `root_from_i = vm_from_v(m-1) * ... * v1_from_v0`.
pub fn compose_from_root(
    n: usize,
    root: usize,
    edges: &[AlignedEdge],
) -> Vec<Option<Isometry3<f64>>> {
    let mut adj: Vec<Vec<(usize, Isometry3<f64>)>> = vec![Vec::new(); n];
    for e in edges {
        if e.a < n && e.b < n {
            // neighbour, parent_from_neighbour when walking from the other end.
            adj[e.b].push((e.a, e.b_from_a));
            adj[e.a].push((e.b, e.b_from_a.inverse()));
        }
    }
    let mut out = vec![None; n];
    if root >= n {
        return out;
    }
    out[root] = Some(Isometry3::identity());
    let mut queue = VecDeque::from([root]);
    while let Some(p) = queue.pop_front() {
        let Some(root_from_p) = out[p] else { continue };
        for &(c, p_from_c) in &adj[p] {
            if out[c].is_none() {
                out[c] = Some(root_from_p * p_from_c);
                queue.push_back(c);
            }
        }
    }
    out
}

/// Tuning of [`align_mst`].
#[derive(Debug, Clone, PartialEq)]
pub struct MstParams {
    /// Pairs less similar than this are not attempted (their overlap is too small for
    /// matching to be reliable, paper Fig. 10).
    pub min_similarity: f64,
    /// Before a pair joins the tree it is checked in up to this many triangles through the
    /// third key frames most similar to both ends; a pair that every available triangle
    /// contradicts is refused ([`PairFailure::CycleInconsistent`]). 0 disables the check
    /// (the paper's tree).
    pub verify_triangles: usize,
    /// A triangle agrees when going round it rotates by at most this much...
    pub max_cycle_rotation_deg: f64,
    /// ...and moves by at most this much.
    pub max_cycle_translation_m: f64,
    /// A pair whose inliers leave its rotation this uncertain (predicted standard deviation,
    /// [`crate::pairwise::FitQuality`]) joins the tree only after every more certain pair:
    /// it still connects what nothing else does, but cannot take the place of a better
    /// supported path. On the alignment bench the tree edges more than 3 degrees or 15 cm
    /// off had a median of 1.1 degrees, the others 0.2 (`f64::INFINITY`: the paper's order).
    pub defer_rotation_sigma_deg: f64,
    /// A pair that would join two sub-trees of at least two frames each is checked against
    /// up to this many other aligned pairs between them (most similar first), each composed
    /// through the sub-trees; a pair that two or more of them contradict, and more of them
    /// contradict than confirm, is refused ([`PairFailure::LinksInconsistent`]). One wrong
    /// pair there moves a whole sub-tree, and the triangle check cannot see it when the
    /// triangles' third pairs fail. 0 disables the check (the paper's tree).
    pub verify_links: usize,
}

/// [`MstParams::defer_rotation_sigma_deg`] from a user's degrees, where 0 means off (the
/// paper's order); `None` for a negative or NaN value, which each caller reports in its own
/// words.
pub fn defer_rotation_sigma_from_deg(deg: f64) -> Option<f64> {
    if deg.is_nan() || deg < 0.0 {
        None
    } else if deg == 0.0 {
        Some(f64::INFINITY)
    } else {
        Some(deg)
    }
}

impl Default for MstParams {
    fn default() -> Self {
        Self {
            min_similarity: f64::NEG_INFINITY,
            verify_triangles: 2,
            max_cycle_rotation_deg: 5.0,
            max_cycle_translation_m: 0.15,
            defer_rotation_sigma_deg: 1.0,
            verify_links: 3,
        }
    }
}

/// Pairwise results by unordered pair, so that verification does not align a pair twice.
struct PairResults<F> {
    align: F,
    done: std::collections::HashMap<(usize, usize), Result<PairAlignment, PairFailure>>,
}

impl<F> PairResults<F>
where
    F: FnMut(usize, usize) -> Result<PairAlignment, PairFailure>,
{
    /// `j_from_i` of the pair, aligned once in whichever direction came first.
    fn get(&mut self, i: usize, j: usize) -> Result<PairAlignment, PairFailure> {
        if let Some(r) = self.done.get(&(i, j)) {
            return r.clone();
        }
        if let Some(r) = self.done.get(&(j, i)) {
            return r.clone().map(|p| PairAlignment {
                b_from_a: p.b_from_a.inverse(),
                ..p
            });
        }
        let r = (self.align)(i, j);
        self.done.insert((i, j), r.clone());
        r
    }
}

/// Checks `b_from_a` in triangles `a -> k -> b` through the most similar third frames:
/// `Err` when no triangle agrees and either two or more disagree (two independent paths
/// outvote the pair), or one disagrees while both of its other pairs have more inliers than
/// this one (the third pairs are less similar, so a single disagreement is only blamed on
/// this pair when it is the least supported of the three).
fn verify_in_triangles<F>(
    pairs: &mut PairResults<F>,
    similarity: &[f64],
    n: usize,
    (a, b): (usize, usize),
    candidate: &PairAlignment,
    params: &MstParams,
) -> Result<(), PairFailure>
where
    F: FnMut(usize, usize) -> Result<PairAlignment, PairFailure>,
{
    let mut thirds: Vec<(f64, usize)> = (0..n)
        .filter(|&k| k != a && k != b)
        .map(|k| {
            (
                weight(similarity, n, a, k).min(weight(similarity, n, b, k)),
                k,
            )
        })
        .filter(|(w, _)| *w >= params.min_similarity)
        .collect();
    thirds.sort_by(|x, y| y.0.total_cmp(&x.0).then(x.1.cmp(&y.1)));
    let (mut disagree, mut blamed, mut worst_rot, mut worst_t) = (0usize, 0usize, 0.0f64, 0.0f64);
    for &(_, k) in thirds.iter().take(params.verify_triangles) {
        let (Ok(k_from_a), Ok(b_from_k)) = (pairs.get(a, k), pairs.get(k, b)) else {
            continue;
        };
        let round = candidate.b_from_a.inverse() * (b_from_k.b_from_a * k_from_a.b_from_a);
        let rot = round.rotation.angle().to_degrees();
        let t = round.translation.vector.norm();
        if rot <= params.max_cycle_rotation_deg && t <= params.max_cycle_translation_m {
            return Ok(());
        }
        disagree += 1;
        if candidate.inliers < k_from_a.inliers.min(b_from_k.inliers) {
            blamed += 1;
        }
        worst_rot = worst_rot.max(rot);
        worst_t = worst_t.max(t);
    }
    // Two independent paths that both disagree outvote the pair whatever its support.
    let inconsistent = if blamed > 0 || disagree >= 2 {
        disagree
    } else {
        0
    };
    if inconsistent == 0 {
        Ok(())
    } else {
        Err(PairFailure::CycleInconsistent {
            inconsistent,
            rotation_deg: worst_rot,
            translation_m: worst_t,
        })
    }
}

/// The sub-trees Kruskal has grown so far, with each frame's pose in its sub-tree's anchor
/// frame, so that a pair between two sub-trees can be compared with the others between them.
struct SubTrees {
    /// Sub-tree id per position (the id is the position of the sub-tree's anchor).
    id: Vec<usize>,
    /// Members by sub-tree id.
    members: Vec<Vec<usize>>,
    /// `anchor_from_frame` per position, for its current sub-tree's anchor.
    anchor_from_frame: Vec<Isometry3<f64>>,
}

impl SubTrees {
    fn new(n: usize) -> Self {
        Self {
            id: (0..n).collect(),
            members: (0..n).map(|i| vec![i]).collect(),
            anchor_from_frame: vec![Isometry3::identity(); n],
        }
    }

    /// Moves `b`'s sub-tree into `a`'s through the edge `b_from_a`.
    fn join(&mut self, a: usize, b: usize, b_from_a: &Isometry3<f64>) {
        let (ia, ib) = (self.id[a], self.id[b]);
        if ia == ib {
            return;
        }
        // anchorA_from_anchorB = anchorA_from_a * a_from_b * b_from_anchorB.
        let a_anchor_from_b_anchor =
            self.anchor_from_frame[a] * b_from_a.inverse() * self.anchor_from_frame[b].inverse();
        let moved = std::mem::take(&mut self.members[ib]);
        for &m in &moved {
            self.anchor_from_frame[m] = a_anchor_from_b_anchor * self.anchor_from_frame[m];
            self.id[m] = ia;
        }
        self.members[ia].extend(moved);
    }

    /// `b_from_a` implied by the pair `j_from_i` (`i` in `a`'s sub-tree, `j` in `b`'s),
    /// composed through both sub-trees.
    fn implied_b_from_a(
        &self,
        (a, b): (usize, usize),
        (i, j): (usize, usize),
        j_from_i: &Isometry3<f64>,
    ) -> Isometry3<f64> {
        let f = &self.anchor_from_frame;
        f[b].inverse() * f[j] * j_from_i * f[i].inverse() * f[a]
    }
}

/// A link composes its pair with two paths through the sub-trees, each with its own error,
/// so it agrees within this multiple of the triangle check's bounds. At 1x, right pairs
/// were refused on the alignment bench (41159555: 0.6 degrees off, links 4.7 / 0.27 m away).
const LINK_TOLERANCE: f64 = 2.0;

/// Checks `b_from_a` against the other aligned pairs between `a`'s and `b`'s sub-trees
/// ([`MstParams::verify_links`]). Sub-trees of one frame are left to the triangle check.
/// `Ok(false)`: a join of two multi-frame sub-trees that no other pair confirmed.
fn verify_between_subtrees<F>(
    pairs: &mut PairResults<F>,
    similarity: &[f64],
    n: usize,
    subtrees: &SubTrees,
    (a, b): (usize, usize),
    candidate: &PairAlignment,
    params: &MstParams,
) -> Result<bool, PairFailure>
where
    F: FnMut(usize, usize) -> Result<PairAlignment, PairFailure>,
{
    let (side_a, side_b) = (
        &subtrees.members[subtrees.id[a]],
        &subtrees.members[subtrees.id[b]],
    );
    if params.verify_links == 0 || side_a.len() < 2 || side_b.len() < 2 {
        return Ok(true);
    }
    let mut links: Vec<(f64, usize, usize)> = side_a
        .iter()
        .flat_map(|&i| side_b.iter().map(move |&j| (i, j)))
        .filter(|&(i, j)| (i, j) != (a, b))
        .map(|(i, j)| (weight(similarity, n, i, j), i, j))
        .filter(|(w, _, _)| *w >= params.min_similarity)
        .collect();
    links.sort_by(|x, y| y.0.total_cmp(&x.0).then((x.1, x.2).cmp(&(y.1, y.2))));
    // Most links between distant sub-trees fail to align; trying a bounded number keeps
    // the check's cost near that of the triangle check.
    let max_tries = 3 * params.verify_links;
    let (mut agreed, mut disagreed, mut worst_rot, mut worst_t) = (0usize, 0usize, 0.0f64, 0.0f64);
    for &(_, i, j) in links.iter().take(max_tries) {
        if agreed + disagreed >= params.verify_links {
            break;
        }
        let Ok(link) = pairs.get(i, j) else {
            continue;
        };
        let implied = subtrees.implied_b_from_a((a, b), (i, j), &link.b_from_a);
        let diff = candidate.b_from_a.inverse() * implied;
        let rot = diff.rotation.angle().to_degrees();
        let t = diff.translation.vector.norm();
        if rot <= LINK_TOLERANCE * params.max_cycle_rotation_deg
            && t <= LINK_TOLERANCE * params.max_cycle_translation_m
        {
            agreed += 1;
        } else {
            disagreed += 1;
            worst_rot = worst_rot.max(rot);
            worst_t = worst_t.max(t);
        }
    }
    if disagreed >= 2 && disagreed > agreed {
        Err(PairFailure::LinksInconsistent {
            disagreed,
            agreed,
            rotation_deg: worst_rot,
            translation_m: worst_t,
        })
    } else {
        Ok(agreed > 0)
    }
}

/// `align.mst`: the maximum spanning tree over the pairs whose alignment succeeds.
///
/// `align(i, j)` aligns position `i` to position `j` (`j_from_i`). It is called lazily, in
/// Kruskal's order, only for pairs that would join two components, so a scene of N frames
/// costs about N-1 alignments plus failures rather than N²/2. Skipping a failed pair is the
/// same as Kruskal on the graph without it, so the result is the maximum spanning forest of
/// the successful pairs. The root is Eq. 3's argmax, restricted to the largest component so
/// that a root whose own pairs all fail cannot orphan every other frame.
pub fn align_mst<F>(
    frames: &[u64],
    similarity: &[f64],
    params: &MstParams,
    align: F,
) -> Result<Alignment, AlignError>
where
    F: FnMut(usize, usize) -> Result<PairAlignment, PairFailure>,
{
    let n = frames.len();
    check_similarity(similarity, n)?;
    let mut pairs = PairResults {
        align,
        done: std::collections::HashMap::new(),
    };
    let mut candidates = Vec::with_capacity(n * (n - 1) / 2);
    for i in 0..n {
        for j in i + 1..n {
            let w = weight(similarity, n, i, j);
            if w >= params.min_similarity {
                candidates.push(WeightedEdge {
                    a: i,
                    b: j,
                    weight: w,
                });
            }
        }
    }
    sort_desc(&mut candidates);
    let mut sets = DisjointSets::new(n);
    let mut edges = Vec::new();
    let mut attempts = Vec::new();
    // Verified pairs too uncertain to go first, in Kruskal's order.
    let mut deferred: Vec<(WeightedEdge, PairAlignment)> = Vec::new();
    let mut subtrees = SubTrees::new(n);
    let mut unverified_joins = Vec::new();
    let mut uncertain_joins = Vec::new();
    let join = |sets: &mut DisjointSets,
                subtrees: &mut SubTrees,
                edges: &mut Vec<AlignedEdge>,
                attempts: &mut Vec<PairAttempt>,
                e: &WeightedEdge,
                p: &PairAlignment| {
        sets.union(e.a, e.b);
        subtrees.join(e.a, e.b, &p.b_from_a);
        edges.push(AlignedEdge {
            a: e.a,
            b: e.b,
            weight: e.weight,
            b_from_a: p.b_from_a,
            inliers: p.inliers,
            rmse_m: p.rmse_m,
        });
        attempts.push(PairAttempt {
            a: e.a,
            b: e.b,
            weight: e.weight,
            failure: None,
        });
    };
    let refuse = |attempts: &mut Vec<PairAttempt>, e: &WeightedEdge, f: PairFailure| {
        attempts.push(PairAttempt {
            a: e.a,
            b: e.b,
            weight: e.weight,
            failure: Some(f),
        })
    };
    // A verified pair joins unless the other pairs between its two sub-trees refuse it.
    macro_rules! settle {
        ($e:expr, $p:expr) => {{
            let (e, p) = (&$e, &$p);
            match verify_between_subtrees(
                &mut pairs,
                similarity,
                n,
                &subtrees,
                (e.a, e.b),
                p,
                params,
            ) {
                Ok(confirmed) => {
                    if !confirmed {
                        unverified_joins.push((e.a, e.b));
                    }
                    join(&mut sets, &mut subtrees, &mut edges, &mut attempts, e, p)
                }
                Err(f) => refuse(&mut attempts, e, f),
            }
        }};
    }
    for e in candidates {
        if edges.len() + 1 >= n {
            break;
        }
        if sets.find(e.a) == sets.find(e.b) {
            continue;
        }
        let result = pairs.get(e.a, e.b).and_then(|p| {
            if params.verify_triangles == 0 {
                return Ok(p);
            }
            verify_in_triangles(&mut pairs, similarity, n, (e.a, e.b), &p, params).map(|()| p)
        });
        match result {
            Ok(p) if p.fit.rotation_sigma_deg > params.defer_rotation_sigma_deg => {
                deferred.push((e, p));
            }
            Ok(p) => settle!(e, p),
            Err(f) => refuse(&mut attempts, &e, f),
        }
    }
    for (e, p) in deferred {
        if sets.find(e.a) != sets.find(e.b) {
            let before = edges.len();
            settle!(e, p);
            if edges.len() > before {
                uncertain_joins.push((e.a, e.b));
            }
        }
    }
    let eq3_root = select_root_among(similarity, n, &(0..n).collect::<Vec<_>>()).unwrap_or(0);
    let mut comp_size = vec![0usize; n];
    for i in 0..n {
        let r = sets.find(i);
        comp_size[r] += 1;
    }
    let root_set = sets.find(eq3_root);
    let largest = (0..n).map(|i| comp_size[sets.find(i)]).max().unwrap_or(1);
    let root = if comp_size[root_set] >= largest {
        eq3_root
    } else {
        // Lowest-position largest component, then Eq. 3 inside it.
        let target = (0..n)
            .map(|i| sets.find(i))
            .find(|&r| comp_size[r] == largest)
            .unwrap_or(root_set);
        let members: Vec<_> = (0..n).filter(|&i| sets.find(i) == target).collect();
        select_root_among(similarity, n, &members).unwrap_or(eq3_root)
    };
    let root_from_camera = compose_from_root(n, root, &edges);
    let unaligned = (0..n).filter(|&i| root_from_camera[i].is_none()).collect();
    let root_set = sets.find(root);
    let (tree_edges, detached) = edges.into_iter().partition(|e| sets.find(e.a) == root_set);
    Ok(Alignment {
        method: "align.mst".into(),
        frames: frames.to_vec(),
        root,
        root_from_camera,
        edges: tree_edges,
        detached,
        attempts,
        unaligned,
        unverified_joins,
        uncertain_joins,
    })
}

/// `align.sequential`: the chronological baseline. Frames are taken in increasing frame
/// index; each is aligned to the last frame that was aligned, so one failed pair leaves that
/// frame out but the chain goes on. The first frame is the root.
pub fn align_sequential<F>(
    frames: &[u64],
    similarity: &[f64],
    mut align: F,
) -> Result<Alignment, AlignError>
where
    F: FnMut(usize, usize) -> Result<PairAlignment, PairFailure>,
{
    let n = frames.len();
    check_similarity(similarity, n)?;
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&x, &y| frames[x].cmp(&frames[y]).then(x.cmp(&y)));
    let root = order[0];
    let mut root_from_camera = vec![None; n];
    root_from_camera[root] = Some(Isometry3::identity());
    let mut edges = Vec::new();
    let mut attempts = Vec::new();
    let mut last = root;
    for &k in &order[1..] {
        let w = weight(similarity, n, k, last);
        match align(k, last) {
            Ok(p) => {
                let root_from_last = root_from_camera[last].unwrap_or_else(Isometry3::identity);
                root_from_camera[k] = Some(root_from_last * p.b_from_a);
                edges.push(AlignedEdge {
                    a: k,
                    b: last,
                    weight: w,
                    b_from_a: p.b_from_a,
                    inliers: p.inliers,
                    rmse_m: p.rmse_m,
                });
                attempts.push(PairAttempt {
                    a: k,
                    b: last,
                    weight: w,
                    failure: None,
                });
                last = k;
            }
            Err(f) => attempts.push(PairAttempt {
                a: k,
                b: last,
                weight: w,
                failure: Some(f),
            }),
        }
    }
    let unaligned = (0..n).filter(|&i| root_from_camera[i].is_none()).collect();
    Ok(Alignment {
        method: "align.sequential".into(),
        frames: frames.to_vec(),
        root,
        root_from_camera,
        edges,
        detached: Vec::new(),
        attempts,
        unaligned,
        unverified_joins: Vec::new(),
        uncertain_joins: Vec::new(),
    })
}

/// Orders `(a, b)` for comparisons in tests and reports.
pub fn edge_key(e: &WeightedEdge) -> (usize, usize) {
    (e.a.min(e.b), e.a.max(e.b))
}
