//! The alignment of one key-frame selection, assembled in one place for the `align.*` stages
//! and the alignment bench alike: the tree (the maximum spanning tree with its view check, or
//! the sequential chain), odometry chains through the ordinary frames, the pose graph, and
//! bridges for the key frames the tree left out.
//!
//! Pairs are measured by the caller (the stage matches frames from its stores, the bench
//! from a scene in memory), through one function that tells a pair that does not align
//! (`Ok(Err(PairFailure))`: the algorithms route around it) from a fatal error
//! (`Err(AlignError)`: a frame that cannot be read; the alignment stops with it).

use std::cell::RefCell;

use crate::bridge::{bridge_unaligned, odometry_constraints, BridgeParams, Bridging};
use crate::error::{AlignError, PairFailure};
use crate::pairwise::{DepthNoise, FrameView, PairAlignment};
use crate::pose_graph::{refine_with_loops, PoseGraphParams, PoseGraphReport};
use crate::tree::{align_sequential, Alignment, MstParams};
use crate::view_check::{align_mst_view_checked, ViewCheckParams};

/// A pair's result: its transform, or why it does not align.
pub type PairOutcome = Result<PairAlignment, PairFailure>;

/// Which multi-frame method.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// The paper's maximum spanning tree over image similarity (plus the checks, the pose
    /// graph and the bridges its parameters turn on).
    Mst,
    /// Each key frame to the next in time: the baseline.
    Sequential,
}

/// Every setting of a key-frame alignment, resolved (frame counts, not seconds).
#[derive(Debug, Clone)]
pub struct AlignSettings {
    pub method: Method,
    pub mst: MstParams,
    pub view_check: ViewCheckParams,
    /// Tree edges the view check may refuse before the tree is kept as it is.
    pub view_check_rounds: usize,
    /// `iterations = 0` leaves the tree's poses as they are.
    pub pose_graph: PoseGraphParams,
    /// Bridges and odometry chains through the ordinary frames.
    pub bridge: BridgeParams,
}

/// The key frames to align.
pub struct KeyFrameSet<'a> {
    /// Video frame indices of the key frames, in selection order.
    pub frames: &'a [u64],
    /// One view per key frame, in the same order.
    pub views: &'a [FrameView<'a>],
    /// Row-major `n x n` image similarity of the key frames.
    pub similarity: &'a [f64],
    /// The depth error model of the views (for the view check).
    pub depth_noise: &'a DepthNoise,
    /// Video frames (ordinary and key, ascending) that a bridge or an odometry chain may
    /// pass through.
    pub through: &'a [u64],
}

/// What the alignment produced.
#[derive(Debug, Clone)]
pub struct AlignOutcome {
    /// The tree (or chain) as built, before the pose graph and the bridges.
    pub tree: Alignment,
    /// The poses to publish: the tree refined by the pose graph and extended by bridges.
    pub alignment: Alignment,
    /// `None` when the pose graph did not run.
    pub pose_graph: Option<PoseGraphReport>,
    pub bridging: Bridging,
}

/// Aligns the key frames. `measure(x, y)` gives `y_from_x` of video frames `x` and `y`.
pub fn align_keyframes<F>(
    keys: &KeyFrameSet<'_>,
    settings: &AlignSettings,
    mut measure: F,
) -> Result<AlignOutcome, AlignError>
where
    F: FnMut(u64, u64) -> Result<PairOutcome, AlignError>,
{
    let frames = keys.frames;
    let fatal: RefCell<Option<AlignError>> = RefCell::new(None);
    // The algorithms see a fatal error as one more failed pair; it is returned at the end.
    let mut pair = |x: u64, y: u64| -> PairOutcome {
        if fatal.borrow().is_some() {
            return Err(PairFailure::InvalidInput(String::from(
                "not measured: the alignment already failed",
            )));
        }
        measure(x, y).unwrap_or_else(|e| {
            let failure = PairFailure::InvalidInput(format!("matcher: {e}"));
            *fatal.borrow_mut() = Some(e);
            Err(failure)
        })
    };
    // Every key-frame pair the tree measured, in order, for the pose graph (failures too:
    // they are not tried again).
    let mut known: Vec<(usize, usize, PairOutcome)> = Vec::new();
    let tree = {
        let mut align_one = |x: usize, y: usize| {
            let r = pair(frames[x], frames[y]);
            known.push((x, y, r.clone()));
            r
        };
        match settings.method {
            Method::Mst => align_mst_view_checked(
                frames,
                keys.similarity,
                &settings.mst,
                keys.views,
                keys.depth_noise,
                &settings.view_check,
                settings.view_check_rounds,
                &mut align_one,
            ),
            Method::Sequential => align_sequential(frames, keys.similarity, &mut align_one),
        }
    };
    let tree = match (tree, fatal.borrow_mut().take()) {
        (_, Some(e)) | (Err(e), None) => return Err(e),
        (Ok(tree), None) => tree,
    };
    let mut alignment = tree.clone();
    let pose_graph =
        (settings.method == Method::Mst && settings.pose_graph.iterations > 0).then(|| {
            let odometry = if settings.pose_graph.odometry {
                odometry_constraints(
                    &alignment,
                    keys.through,
                    &settings.bridge,
                    &settings.pose_graph,
                    &mut pair,
                )
            } else {
                Vec::new()
            };
            refine_with_loops(
                &mut alignment,
                keys.similarity,
                known.iter().map(|(x, y, r)| (*x, *y, r)),
                &odometry,
                &settings.pose_graph,
                |x, y| pair(frames[x], frames[y]),
            )
        });
    let bridging = match settings.method {
        Method::Mst => bridge_unaligned(
            &mut alignment,
            keys.through,
            &settings.bridge,
            |x, y| symmetric(keys.similarity, frames.len(), x, y),
            &mut pair,
        ),
        Method::Sequential => Bridging::default(),
    };
    if let Some(e) = fatal.into_inner() {
        return Err(e);
    }
    Ok(AlignOutcome {
        tree,
        alignment,
        pose_graph,
        bridging,
    })
}

/// The similarity of key frames `x` and `y` (positions), averaged both ways.
pub fn symmetric(similarity: &[f64], n: usize, x: usize, y: usize) -> f64 {
    0.5 * (similarity[x * n + y] + similarity[y * n + x])
}
