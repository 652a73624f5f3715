//! Per-object masks and 3D points: a mask per detection inside its box (the dominant depth
//! cluster, background rejected, or a SAM mask), back-projected with the intrinsics into
//! `points_in_camera` (x right, y down, z forward, metres), outliers removed.

mod backproject;
mod exclusive;
mod mask;
mod mask_score;
mod outliers;
mod structure;

pub use backproject::{backproject, points_in_camera_for_frame, points_to_bytes, ObjectParams};
pub use exclusive::resolve_shared_pixels;
pub use mask::{dominant_depth_mask, dominant_depth_mask_without, BoxMask, MaskParams};
pub use mask_score::{score_mask, MaskScore};
pub use outliers::remove_outliers;
pub use structure::{background_in_box, find_planes, FramePlanes, StructureParams};
