//! Viewpoint integration for SpatialMind (paper §3.3, §5.1–5.3): pairwise rigid alignment
//! from pixel matches and depth, the maximum-spanning-tree multi-frame alignment with its
//! sequential baseline, the tree's check against the views it connects ([`view_check`]),
//! bridge chains through ordinary frames for key frames the tree cannot reach ([`bridge`]),
//! geometry-guided refinement of missed objects, fusion of per-frame objects into a levelled
//! [`sm_memory::Memory`] with the room's footprint ([`room`]), and the alignment metrics.
//!
//! Conventions: camera frames are x right, y down, z forward (metres); transforms are named
//! `a_from_b` (`root_from_camera * point_in_camera`); frames are addressed by their position
//! in the key frame list, and messages carry input-video frame indices.

pub mod bridge;
pub mod camera;
pub mod carve;
pub mod consistency;
pub mod error;
pub mod footprint;
pub mod fusion;
pub mod icp;
pub mod kabsch;
pub mod keyframes;
pub mod level;
pub mod matching;
pub mod metrics;
pub mod objects;
pub mod oracle;
pub mod pairwise;
pub mod pose_graph;
pub mod refine;
pub mod reprojection;
pub mod room;
pub mod stage;
pub mod tree;
pub mod view;
pub mod view_check;

pub use bridge::{bridge_unaligned, Bridge, BridgeHop, BridgeParams, Bridging};
pub use camera::DepthView;
pub use error::{AlignError, PairFailure};
pub use fusion::{fuse_objects, FusedObject, Fusion, FusionParams};
pub use keyframes::{
    align_keyframes, AlignOutcome, AlignSettings, KeyFrameSet, Method, PairOutcome,
};
pub use level::{Levelling, UpSource};
pub use metrics::{camera_centre_ate, count_accuracy, match_objects, Ate};
pub use objects::{FrameObjects, ObservedObject};
pub use pairwise::{align_pair, DepthNoise, FrameView, PairAlignment, PairParams, PixelMatch};
pub use pose_graph::{
    constraints_of, loop_candidates, refine_poses, refine_with_loops, Constraint, PoseGraphParams,
    PoseGraphReport,
};
pub use refine::{refine_geometry, Recovery, RefineParams};
pub use tree::{align_mst, align_sequential, Alignment, MstParams};
pub use view_check::{align_mst_view_checked, inconsistent_edges, EdgeVerdict, ViewCheckParams};
