//! What alignment knows of one frame and of one correspondence, and the depth error model:
//! the types the pair fit ([`crate::pairwise`]) and its refinements ([`crate::icp`],
//! [`crate::reprojection`], [`crate::consistency`]) share, below all of them.

use nalgebra::Point3;
use sm_messages::CameraIntrinsics;

use crate::camera::DepthView;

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

/// Depth error model, `σ(z) = abs + rel·z + quad·z²` metres: inlier thresholds and fit
/// weights follow it, because a far match is much less certain than a near one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthNoise {
    pub abs_m: f64,
    pub rel: f64,
    pub quad_per_m: f64,
    /// Whether the error is independent from pixel to pixel (a sensor's), so that fitting a
    /// surface over a window of pixels reduces it; a depth model errs smoothly across a
    /// window, and rendered depth has no noise to reduce.
    pub per_pixel: bool,
}

impl DepthNoise {
    /// Rendered exact depth: only pixel quantisation and interpolation.
    pub const EXACT: DepthNoise = DepthNoise {
        abs_m: 0.004,
        rel: 0.003,
        quad_per_m: 0.0,
        per_pixel: false,
    };
    /// Structured-light sensors (Kinect v1 / PrimeSense, TUM RGB-D, sm-scene's simulated
    /// sensor): about 1 cm at 1 m, growing with z².
    pub const STRUCTURED_LIGHT: DepthNoise = DepthNoise {
        abs_m: 0.003,
        rel: 0.0,
        quad_per_m: 0.01,
        per_pixel: true,
    };
    /// Monocular metric depth models: a few percent of the range.
    pub const MONOCULAR: DepthNoise = DepthNoise {
        abs_m: 0.01,
        rel: 0.05,
        quad_per_m: 0.0,
        per_pixel: false,
    };

    /// The model for a `Depth` message's `source` (`"sensor"`, `"model:<name>"`,
    /// `"oracle"`); unknown sources get the monocular model, the most cautious one.
    pub fn for_source(source: &str) -> DepthNoise {
        match source {
            "sensor" => DepthNoise::STRUCTURED_LIGHT,
            "oracle" | "exact" => DepthNoise::EXACT,
            _ => DepthNoise::MONOCULAR,
        }
    }

    /// The same model with every term multiplied by `k`.
    pub fn scaled(&self, k: f64) -> DepthNoise {
        DepthNoise {
            abs_m: self.abs_m * k,
            rel: self.rel * k,
            quad_per_m: self.quad_per_m * k,
            per_pixel: self.per_pixel,
        }
    }

    pub fn sigma(&self, z: f64) -> f64 {
        let z = z.abs();
        self.abs_m + self.rel * z + self.quad_per_m * z * z
    }

    /// [`Self::sigma`] with an independent extra error (metres) added in quadrature.
    pub fn sigma_with(&self, z: f64, extra_m: f64) -> f64 {
        self.sigma(z).hypot(extra_m)
    }

    /// Variance of the residual of one correspondence (both ends noisy).
    pub(crate) fn pair_variance(&self, c: &Correspondence) -> f64 {
        let [ea, eb] = c.extra_depth_sigma_m;
        self.sigma_with(c.a.z, ea).powi(2) + self.sigma_with(c.b.z, eb).powi(2)
    }
}
