//! Memory building for SpatialMind (paper §5.3): geometry-guided refinement of objects a
//! frame's detector missed ([`refine`]), fusion of per-frame objects across the aligned key
//! frames ([`fusion`]), free-space carving of ghosts ([`carve`]), the room's footprint and
//! axes ([`footprint`], [`room`]), and levelling onto the floor ([`level`]): from posed key
//! frames (`sm-align`'s output) to a levelled [`sm_memory::Memory`].
//!
//! Conventions: camera frames are x right, y down, z forward (metres); transforms are named
//! `a_from_b` (`root_from_camera * point_in_camera`).

pub mod carve;
pub mod footprint;
pub mod fusion;
pub mod level;
pub mod refine;
pub mod room;
pub mod stage;

// The shared ground floor, under the paths the modules use.
pub use sm_geometry::{camera, error, kabsch, objects};

pub use fusion::{fuse_objects, FusedObject, Fusion, FusionParams};
pub use level::{Levelling, UpSource};
pub use refine::{refine_geometry, Recovery, RefineParams};
