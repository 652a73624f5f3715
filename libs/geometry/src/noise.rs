//! The depth error model that alignment's inlier tests and refinement's view checks share.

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
}
