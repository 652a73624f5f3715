//! Declarations both matcher users (alignment, refinement) put in their descriptors.

use sm_graph::{ParamDecl, ParamType, PortDecl};

/// The matcher service: wired, pairs are matched by that stage (`match.xfeat`), and this
/// stage's own matcher parameters are not used.
pub const MATCHES: PortDecl = PortDecl::client(
    "matches",
    "MatchService",
    false,
    "pixel matches on request (match.xfeat); unwired, the stage matches itself",
);

/// Matcher parameters shared by alignment and refinement.
pub const MATCHER_PARAMS: [ParamDecl; 5] = [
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

/// Two declaration lists as one, at compile time.
pub const fn concat<const A: usize, const B: usize, const N: usize>(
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
