//! Posed views for SpatialMind: what pose estimation (`sm-align`) and memory building
//! (`sm-refine`) both stand on: depth views of key frames and their camera model
//! ([`camera`]), rigid fits ([`kabsch`]), the depth error model ([`noise`]), objects seen in
//! one frame ([`objects`]), ground-truth correspondences of rendered scenes ([`oracle`]),
//! the XFeat caches ([`matching`]) and union-find ([`sets`]).
//!
//! Conventions: camera frames are x right, y down, z forward (metres); transforms are named
//! `a_from_b` (`root_from_camera * point_in_camera`).

pub mod camera;
pub mod error;
pub mod kabsch;
pub mod matching;
pub mod noise;
pub mod objects;
pub mod oracle;
pub mod sets;

pub use camera::DepthView;
pub use error::AlignError;
pub use noise::DepthNoise;
pub use objects::{FrameObjects, ObservedObject};
pub use sets::DisjointSets;
pub use sm_vision::matching::PixelMatch;
