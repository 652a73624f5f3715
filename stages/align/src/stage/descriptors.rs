//! Ports and parameters of the `sm-align` kinds (docs/PIPELINE.md).

use sm_graph::{ParamDecl, ParamType, PortDecl, StageDescriptor};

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

/// The matcher service: wired, pairs are matched by that stage (`match.xfeat`), and this
/// stage's own matcher parameters are not used.
const MATCHES: PortDecl = PortDecl::client(
    "matches",
    "MatchService",
    false,
    "pixel matches on request (match.xfeat); unwired, the stage matches itself",
);

const ALIGN_OUTPUTS: &[PortDecl] = &[
    PortDecl::output("poses", "Poses", "root_from_camera per aligned key frame"),
    PortDecl::output(
        "tree",
        "Tree",
        "edges used, with similarity and pair confidence",
    ),
];

/// Matcher parameters shared by alignment and refinement.
const MATCHER_PARAMS: [ParamDecl; 5] = [
            ParamDecl::new(
                "matcher",
                ParamType::Enum(&["xfeat", "oracle"]),
                Some("\"xfeat\""),
                "pixel matches: XFeat, or ORACLE correspondences from a rendered scene's ground truth (needs `scene`)",
            ),
            ParamDecl::new(
                "scene",
                ParamType::Path,
                Some("\"\""),
                "rendered scene directory, for matcher = oracle only",
            ),
            ParamDecl::new("top_k", ParamType::Int, Some("4096"), "XFeat keypoints per frame"),
            ParamDecl::new(
                "min_cosine",
                ParamType::Float,
                Some("0.82"),
                "XFeat mutual nearest neighbours below this cosine are dropped",
            ),
            ParamDecl::new(
                "detection_threshold",
                ParamType::Float,
                Some("0.05"),
                "XFeat keypoint heatmap threshold",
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

const fn concat<const A: usize, const B: usize, const N: usize>(
    a: [ParamDecl; A],
    b: [ParamDecl; B],
) -> [ParamDecl; N] {
    // Evaluated at compile time: a wrong N would silently drop or repeat declarations.
    assert!(A + B == N, "concat: N must be A + B");
    let mut out = [a[0]; N];
    let mut i = 0;
    while i < A {
        out[i] = a[i];
        i += 1;
    }
    while i < N {
        out[i] = b[i - A];
        i += 1;
    }
    out
}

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

const REFINE_ONLY: [ParamDecl; 20] = [
    ParamDecl::new(
        "refine",
        ParamType::Bool,
        Some("true"),
        "recover objects a frame's detector missed (false: fusion only)",
    ),
    ParamDecl::new(
        "min_inside_fraction",
        ParamType::Float,
        Some("0.6"),
        "share of an object's projection inside the image to expect it there",
    )
    .min(0.0),
    ParamDecl::new(
        "min_visible_fraction",
        ParamType::Float,
        Some("0.25"),
        "share of the projection not occluded by the depth map",
    )
    .min(0.0),
    ParamDecl::new(
        "min_refine_matches",
        ParamType::Int,
        Some("4"),
        "consistent matches needed to place the candidate box by matches",
    )
    .min(1.0),
    ParamDecl::new(
        "min_surface_agreement",
        ParamType::Float,
        Some("0.5"),
        "a recovered mask is kept only when this share of its points lies within a 5 cm cell of the guiding view's points (0 = off)",
    )
    .range(0.0, 1.0),
    ParamDecl::new(
        "guide_border_px",
        ParamType::Float,
        Some("-1.0"),
        "objects whose box comes within this many pixels of the image border guide no recovery (the border cuts them); negative = off",
    ),
    ParamDecl::new(
        "guide_miss_margin",
        ParamType::Int,
        Some("1"),
        "an object guides no recovery when the key frames that should see it but detected no such object outnumber those that did by more than this; negative = off",
    ),
    ParamDecl::new(
        "min_overlap",
        ParamType::Float,
        Some("0.2"),
        "same-label extents overlapping this much (of the smaller) fuse",
    )
    .min(0.0),
    ParamDecl::new(
        "merge_margin_m",
        ParamType::Float,
        Some("0.3"),
        "extents are grown by this per side before the overlap test",
    )
    .min(0.0),
    ParamDecl::new(
        "up",
        ParamType::Enum(&["auto", "camera_mean"]),
        Some("\"auto\""),
        "up axis: floor plane when found (auto), or the cameras' mean up",
    ),
    ParamDecl::new(
        "min_views",
        ParamType::Int,
        Some("2"),
        "an object the detector saw in fewer key frames (recovered views not counted) is dropped when objects of its label it saw in this many exist (1 = keep all)",
    )
    .min(1.0),
    ParamDecl::new(
        "copy_fraction",
        ParamType::Float,
        Some("0.75"),
        "drop an object with this share of its points on another label's object that shares 0.8 of it back, when its label has another object (0 = off)",
    )
    .range(0.0, 1.0),
    ParamDecl::new(
        "drop_mostly_recovered",
        ParamType::Bool,
        Some("true"),
        "drop an object with more recovered than detected views, when its label has another object",
    ),
    ParamDecl::new(
        "recoveries_share_frames",
        ParamType::Bool,
        Some("false"),
        "a frame keeps two same-label objects apart only when the detector saw both in it (a recovered view does not)",
    ),
    ParamDecl::new(
        "carve_share",
        ParamType::Float,
        Some("0"),
        "keep an object's point only when this share of its views that see it have it inside their detection box (0 = off)",
    )
    .range(0.0, 1.0),
    ParamDecl::new(
        "box_yaw",
        ParamType::Enum(&["edges", "area", "hull"]),
        Some("\"edges\""),
        "an object box's yaw: the rectangle whose edges its points lie on (edges), the smallest rectangle holding them (area), both between the box_yaw_trim quantiles, or the hull's minimum-area rectangle",
    ),
    ParamDecl::new(
        "box_yaw_trim",
        ParamType::Float,
        Some("0.05"),
        "box_yaw edges and area consider an object's points between this quantile and its complement on both axes",
    )
    .min(0.0),
    ParamDecl::new(
        "box_trim",
        ParamType::Float,
        Some("0.02"),
        "an object box's sides lie at this quantile of its points (and its complement) along each box axis",
    )
    .min(0.0),
    ParamDecl::new(
        "box_body_voxel",
        ParamType::Float,
        Some("0.06"),
        "points beyond an object box's distance cut come back when they connect to its body through voxels of this size in metres (a long object's far end seen by few views; 0 = distance cut only)",
    )
    .range(0.0, 0.5),
    ParamDecl::new(
        "footprint_merge",
        ParamType::Float,
        Some("0.5"),
        "two same-label objects whose boxes overlap by this share of the smaller footprint (and half the smaller height) become one, even when a key frame saw both (0 = off)",
    )
    .range(0.0, 1.0),
];

const REFINE_PARAMS: [ParamDecl; 25] = concat(MATCHER_PARAMS, REFINE_ONLY);

pub const REFINE_GEOMETRY: StageDescriptor = StageDescriptor {
    kind: "refine.geometry",
    binary: BINARY,
    doc: "Recovers missed objects with matches from a view that segmented them, fuses objects across views into the levelled memory",
    inputs: &[
        PortDecl::input("frames", "Frame", "the frame store (pixels for matching)"),
        PortDecl::input("depth", "Depth", "metric depth per frame (frame store)"),
        PortDecl::input("camera", "Camera", "pinhole intrinsics"),
        PortDecl::input("poses", "Poses", "root_from_camera per key frame"),
        PortDecl::input("detections", "Detections", "detections per key frame (their sources go into the provenance)"),
        PortDecl::input("points", "ObjectPoints", "per key frame, each object's points_in_camera"),
        MATCHES,
    ],
    outputs: &[
        PortDecl::output("memory", "Memory", "the fused, levelled spatial memory"),
        PortDecl::output(
            "objects",
            "ObjectPoints",
            "fused objects' points in the memory frame (entry.detection = memory object id)",
        ),
    ],
    params: &REFINE_PARAMS,
};

pub const DESCRIPTORS: &[StageDescriptor] = &[ALIGN_MST, ALIGN_SEQUENTIAL, REFINE_GEOMETRY];

/// The declared defaults as the JSON object smrun hands a node.
#[cfg(test)]
pub(crate) fn defaults(d: &StageDescriptor) -> serde_json::Value {
    sm_graph::default_params(d).expect("descriptor defaults")
}
