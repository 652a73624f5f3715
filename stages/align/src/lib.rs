//! Pose estimation for SpatialMind (paper §3.3, §5.1–5.2): pairwise rigid alignment from
//! pixel matches and depth, the maximum-spanning-tree multi-frame alignment with its
//! sequential baseline, the tree's check against the views it connects ([`view_check`]),
//! bridge chains through ordinary frames for key frames the tree cannot reach ([`bridge`]),
//! the pose graph, and the alignment metrics. Memory building (refinement, fusion, footprint,
//! levelling) is `sm-refine`; what both stand on is `sm-geometry`.
//!
//! Conventions: camera frames are x right, y down, z forward (metres); transforms are named
//! `a_from_b` (`root_from_camera * point_in_camera`); frames are addressed by their position
//! in the key frame list, and messages carry input-video frame indices.

pub mod bridge;
pub mod consistency;
pub mod error;
pub mod icp;
pub mod keyframes;
pub mod metrics;
pub mod pairwise;
pub mod pose_graph;
pub mod reprojection;
pub mod stage;
pub mod tree;
pub mod view;
pub mod view_check;

// The shared ground floor, under the paths this crate has always used.
pub use sm_geometry::{camera, kabsch, matching, objects, oracle};

pub use bridge::{bridge_unaligned, Bridge, BridgeHop, BridgeParams, Bridging};
pub use camera::DepthView;
pub use error::{AlignError, PairFailure};
pub use keyframes::{
    align_keyframes, AlignOutcome, AlignSettings, KeyFrameSet, Method, PairOutcome,
};
pub use metrics::{camera_centre_ate, count_accuracy, match_objects, Ate};
pub use objects::{FrameObjects, ObservedObject};
pub use pairwise::{align_pair, DepthNoise, FrameView, PairAlignment, PairParams, PixelMatch};
pub use pose_graph::{
    constraints_of, loop_candidates, refine_poses, refine_with_loops, Constraint, PoseGraphParams,
    PoseGraphReport,
};
pub use tree::{align_mst, align_sequential, Alignment, MstParams};
pub use view_check::{align_mst_view_checked, inconsistent_edges, EdgeVerdict, ViewCheckParams};
