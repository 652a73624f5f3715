//! Redundant-frame filtering for SpatialMind (Section 3.1): cheap FAST/BRIEF keypoint motion
//! proposes scene changes, SSIM confirms them, near-duplicate frames are dropped.
//!
//! Hand-written rather than `imageproc` + `image-compare`: those add ~55 crates to the build
//! (a second nalgebra 0.32, rand 0.8, ab_glyph, rayon, syn 3) for three small kernels that are
//! tested here against their defining properties.

pub mod features;
pub mod filter;
pub mod gray;
pub mod ssim;
pub mod stage;

pub use features::{brief, fast_corners, hamming, match_mutual, Descriptor, Keypoint};
pub use filter::{
    compare_timings, motion, ssim_every_frame, Decision, FilterParams, FilterStats, FilterTimings,
    Motion, Prepared, RedundancyFilter,
};
pub use gray::Gray;
pub use ssim::ssim;

/// Errors of the filter.
#[derive(Debug, thiserror::Error)]
pub enum FilterError {
    #[error("bad frame {width}x{height} with {bytes} bytes of RGB8")]
    BadFrame {
        width: u32,
        height: u32,
        bytes: usize,
    },
    #[error("images differ in size: {a:?} vs {b:?}")]
    SizeMismatch {
        a: (usize, usize),
        b: (usize, usize),
    },
}
