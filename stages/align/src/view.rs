//! What alignment knows of one frame and of one correspondence, and the depth error model:
//! the types the pair fit ([`crate::pairwise`]) and its refinements ([`crate::icp`],
//! [`crate::reprojection`], [`crate::consistency`]) share, below all of them.

use nalgebra::Point3;
use sm_messages::CameraIntrinsics;

use crate::camera::DepthView;
pub use sm_geometry::DepthNoise;

/// One pixel correspondence: pixel in frame a, pixel in frame b, matcher score.
pub use sm_vision::matching::PixelMatch;

/// What alignment needs from one key frame.
#[derive(Debug, Clone, Copy)]
pub struct FrameView<'a> {
    pub intrinsics: CameraIntrinsics,
    pub depth: DepthView<'a>,
    /// `[x1, y1, x2, y2]` boxes of the target and cue objects in this frame.
    pub boxes: &'a [[f32; 4]],
    /// Row-major RGB8 pixels, when available: the consistency check then also compares
    /// colours (identical objects in a symmetric room fool geometry alone).
    pub rgb: Option<&'a [u8]>,
    /// Every detection of the frame as `(box, label)`, for the label consistency check
    /// (empty: no check).
    pub labelled: &'a [([f32; 4], String)],
}

/// A 3D correspondence with a confidence weight.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Correspondence {
    /// Point in frame a's camera coordinates.
    pub a: Point3<f64>,
    /// The same scene point in frame b's camera coordinates.
    pub b: Point3<f64>,
    pub weight: f64,
    /// Depth error of each end beyond [`DepthNoise`] (metres, 0 when unknown): where the
    /// depth was fitted over a window, the keypoint's own pixel error times the surface's
    /// depth gradient. A keypoint a pixel off on a slanted floor reads another depth, and no
    /// averaging over the window removes that.
    pub extra_depth_sigma_m: [f64; 2],
}

impl Correspondence {
    /// A correspondence whose depths carry only the noise model's error.
    pub fn new(a: Point3<f64>, b: Point3<f64>, weight: f64) -> Self {
        Self {
            a,
            b,
            weight,
            extra_depth_sigma_m: [0.0; 2],
        }
    }
}

/// The residual variance of one correspondence (both ends noisy, each with its extra error).
pub(crate) fn pair_variance(noise: &DepthNoise, c: &Correspondence) -> f64 {
    let [ea, eb] = c.extra_depth_sigma_m;
    noise.sigma_with(c.a.z, ea).powi(2) + noise.sigma_with(c.b.z, eb).powi(2)
}
