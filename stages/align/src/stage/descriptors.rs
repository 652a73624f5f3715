//! Ports and parameters of the `sm-align` kinds (docs/PIPELINE.md).

use sm_graph::{ParamDecl, ParamType, PortDecl, StageDescriptor};
use sm_stage_kit::descriptors::{concat, MATCHER_PARAMS, MATCHES};

const BINARY: &str = "sm-align";

const ALIGN_INPUTS: &[PortDecl] = &[
    PortDecl::input("frames", "Frame", "the frame store (pixels for matching)"),
    PortDecl::input("depth", "Depth", "metric depth per frame (frame store)"),
    PortDecl::input("camera", "Camera", "pinhole intrinsics"),
    PortDecl::input(
        "keyframes",
        "KeyFrames",
        "key frames (the last revision is used)",
    ),
    PortDecl::input("detections", "Detections", "detections, one per key frame"),
    PortDecl::input(
        "similarity",
        "Similarity",
        "image-embedding cosine of the key frames",
    ),
    PortDecl::optional(
        "grounding",
        "Grounding",
        "task targets and cues: matches are kept in their boxes (all boxes without it)",
    ),
    MATCHES,
];

const ALIGN_OUTPUTS: &[PortDecl] = &[
    PortDecl::output("poses", "Poses", "root_from_camera per aligned key frame"),
    PortDecl::output(
        "tree",
        "Tree",
        "edges used, with similarity and pair confidence",
    ),
];

const PAIR_PARAMS: [ParamDecl; 18] = [
    ParamDecl::new("min_label_consistency", ParamType::Float, Some("0.6"), "share of objects a pair's transform puts in the other view that must land on a same-label detection").min(0.0),
    ParamDecl::new("min_depth_consistency", ParamType::Float, Some("0.97"), "share of depth points a pair's transform must put on the other view's surface, not in front of it (0 = off)").min(0.0),
    ParamDecl::new("min_colour_consistency", ParamType::Float, Some("0.8"), "share of those surface points whose colours must match too (0 = off)").min(0.0),
    ParamDecl::new("min_matches", ParamType::Int, Some("12"), "fewer usable 3D correspondences fail the pair").min(1.0),
    ParamDecl::new("min_inliers", ParamType::Int, Some("15"), "fewer RANSAC inliers fail the pair").min(1.0),
    ParamDecl::new("min_inlier_ratio", ParamType::Float, Some("0.2"), "inliers / correspondences below this fail the pair").min(0.0),
    ParamDecl::new("inlier_sigmas", ParamType::Float, Some("2.5"), "inlier threshold in standard deviations of the depth error (isotropic model, pixel_sigma_px = 0)").min(0.0),
    ParamDecl::new("pixel_sigma_px", ParamType::Float, Some("2.0"), "keypoint noise in pixels of the anisotropic inlier model (depth error along the ray, pixel error across it); 0 = isotropic depth-error model").min(0.0),
    ParamDecl::new("max_iterations", ParamType::Int, Some("500"), "RANSAC iterations at most").min(1.0),
    ParamDecl::new("match_region", ParamType::Enum(&["boxes", "image"]), Some("\"boxes\""), "matches are taken from the task's object boxes (the paper's) or from the whole IMAGE (real sensor depth: the office walk's ATE 3.9 -> 2.4 cm, docs/RESULTS.md)"),
    ParamDecl::new("require_both_in_boxes", ParamType::Bool, Some("false"), "both ends of a match must lie in a task box (else either)"),
    ParamDecl::new("fallback_to_all_matches", ParamType::Bool, Some("true"), "retry with all matches when those in boxes do not align the pair"),
    ParamDecl::new("box_margin_px", ParamType::Float, Some("4.0"), "boxes are grown by this before filtering matches").min(0.0),
    ParamDecl::new("reprojection", ParamType::Bool, Some("true"), "refine each pair on the pixels' reprojection error"),
    ParamDecl::new("icp", ParamType::Bool, Some("false"), "then refine it by point-to-plane ICP on the two depth maps averaged over 8 px cells, kept when the matches still support it (false = matches only, the paper's alignment; measured in docs/RESULTS.md)"),
    ParamDecl::new("icp_refuse_below", ParamType::Float, Some("0"), "with icp: refuse the pair when ICP converges to a transform that keeps less than this share of the matches' inliers (depth and matches disagree; 0 = keep the matches' transform)").min(0.0),
    ParamDecl::new("depth_window", ParamType::Int, Some("3"), "each match's depth is a plane fitted over the (2r+1)^2 pixels of its surface around the keypoint, r = this (0 = the pixel under the keypoint), with the keypoint's pixel error along the plane's slope added to its error (3 cuts the bench's pose error by a third against 0: docs/RESULTS.md)").range(0.0, 16.0),
    // The stage takes (0, 1]: only the upper bound is inclusive.
    ParamDecl::new("depth_window_noise", ParamType::Float, Some("0.25"), "with depth_window: the fitted depths' error as a share of one sensor pixel's, for the inlier test and the fit's weights (sensor depth only: a depth model's error is smooth over the window)").max(1.0),
];

const SEQUENTIAL_PARAMS: [ParamDecl; 23] = concat(MATCHER_PARAMS, PAIR_PARAMS);
const MST_PARAMS: [ParamDecl; 38] = concat(
    SEQUENTIAL_PARAMS,
    [
        ParamDecl::new(
            "min_similarity",
            ParamType::Float,
            Some("-1.0"),
            "pairs less similar than this are not attempted",
        ),
        ParamDecl::new(
            "verify_triangles",
            ParamType::Int,
            Some("2"),
            "check each tree pair in this many triangles through a third key frame and refuse it when all disagree (0 = off, the paper's tree)",
        )
        .min(0.0),
        ParamDecl::new(
            "verify_links",
            ParamType::Int,
            Some("3"),
            "a pair that would join two sub-trees of two or more frames is checked against up to this many other aligned pairs between them, composed through the sub-trees, and refused when two or more disagree and they outnumber those that agree (0 = off, the paper's tree)",
        )
        .min(0.0),
        ParamDecl::new(
            "defer_rotation_sigma",
            ParamType::Float,
            Some("1.0"),
            "a pair whose inliers leave its rotation more uncertain than this (predicted standard deviation, degrees) joins the tree only after every more certain pair, so it connects what nothing else does but does not replace a better supported path (0 = off, the paper's order)",
        )
        .min(0.0),
        ParamDecl::new(
            "bridge_gap_s",
            ParamType::Float,
            Some("8.0"),
            "key frames the tree leaves out are bridged through the ordinary frames (pixels and depth from the stores) to an aligned key frame at most this many seconds away (0 = off, the paper's tree)",
        )
        .min(0.0),
        ParamDecl::new(
            "bridge_verify_hops",
            ParamType::Bool,
            Some("false"),
            "each interior frame of a bridge chain is checked: its two hops composed against the direct pair that skips it; a chain they contradict is not used (false = every measured chain is used)",
        ),
        ParamDecl::new(
            "view_check",
            ParamType::Int,
            Some("4"),
            "pairs of aligned key frames checked per tree edge, most similar first, by the depth and colour agreement of their pose through the tree; the edge that disagreeing pairs implicate (see view_check_share) is refused and the tree rebuilt, up to view_check_rounds times (0 = off, the paper's tree)",
        )
        .min(0.0),
        ParamDecl::new(
            "view_check_colour",
            ParamType::Float,
            Some("0.8"),
            "a checked pair of views disagrees when fewer of its depth-agreeing points than this share also agree in colour",
        )
        .range(0.0, 1.0),
        ParamDecl::new(
            "view_check_share",
            ParamType::Float,
            Some("0.8"),
            "an edge is refused when at least two checked pairs through it disagree and they are at least this share of the checked pairs through it (1.0 = any agreeing pair clears it); the least supported edge goes first",
        )
        .range(0.0, 1.0),
        ParamDecl::new(
            "view_check_rounds",
            ParamType::Int,
            Some("6"),
            "tree edges the view check may refuse, one per round, before the tree is kept",
        )
        .min(0.0),
        ParamDecl::new(
            "view_check_lookahead",
            ParamType::Int,
            Some("3"),
            "blamed edges the view check tries refusing per round, best ranked first: the first whose rebuilt tree no checked pair of views contradicts is refused, else the first ranked (1 = always the first ranked; a wrong edge deep in a subtree and the right edge hanging that subtree on the tree collect the same disagreements)",
        )
        .min(0.0),
        ParamDecl::new(
            "pose_graph",
            ParamType::Bool,
            Some("true"),
            "refine the tree's poses by a robust least-squares fit to every verified key-frame pair (tree edges and the pairs aligned to check them), before bridging (false = the paper's tree)",
        ),
        ParamDecl::new(
            "odometry",
            ParamType::Bool,
            Some("true"),
            "with pose_graph: also fit to each pair of key frames consecutive in time, measured through the ordinary frames between them (short hops drift slowly where a wide tree edge can be degrees off)",
        ),
        ParamDecl::new(
            "odometry_span_s",
            ParamType::Float,
            Some("8.0"),
            "with odometry: two key frames consecutive in time at most this many seconds apart are chained through the ordinary frames between them (0 = no chains)",
        )
        .min(0.0),
        ParamDecl::new(
            "chain_rotation_sigma",
            ParamType::Float,
            Some("0.0"),
            "with odometry: a chain's rotation uncertainty is at least this many times its hops' fitted rotation uncertainties in quadrature (0 = from its translation uncertainty alone; docs/RESULTS.md)",
        )
        .min(0.0),
    ],
);

pub const ALIGN_MST: StageDescriptor = StageDescriptor {
    kind: "align.mst",
    binary: BINARY,
    doc: "Pairwise RANSAC/Kabsch on XFeat matches in task boxes; maximum spanning tree over embedding similarity; poses composed to the root; left-out key frames bridged through ordinary frames",
    inputs: ALIGN_INPUTS,
    outputs: ALIGN_OUTPUTS,
    params: &MST_PARAMS,
};

pub const ALIGN_SEQUENTIAL: StageDescriptor = StageDescriptor {
    kind: "align.sequential",
    binary: BINARY,
    doc: "Baseline: chains each key frame to the previous aligned one in time",
    inputs: ALIGN_INPUTS,
    outputs: ALIGN_OUTPUTS,
    params: &SEQUENTIAL_PARAMS,
};

pub const DESCRIPTORS: &[StageDescriptor] = &[ALIGN_MST, ALIGN_SEQUENTIAL];

/// The declared defaults as the JSON object smrun hands a node.
#[cfg(test)]
pub(crate) fn defaults(d: &StageDescriptor) -> serde_json::Value {
    sm_graph::default_params(d).expect("descriptor defaults")
}
