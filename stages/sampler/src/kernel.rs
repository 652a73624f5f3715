//! Gaussian kernels of Section 4.1: width bounds from the window and the mass band, the
//! similarity-interpolated width of Eq. 1, and the kernel itself.

/// Kernel width bounds `σ_min = 1/k`, `σ_max = r/k` (Section 4.1), so that the band
/// `[c − kσ, c + kσ]` spans one neighbour at the narrowest and the whole window at the widest.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SigmaBounds {
    pub min: f64,
    pub max: f64,
    /// Band multiplier `k`; also where the kernel is truncated (see [`gaussian_kernel`]).
    pub k: f64,
}

impl SigmaBounds {
    /// Bounds for window `r` (frames either side) and band multiplier `k` (> 0).
    pub fn new(window: usize, k: f64) -> Self {
        let k = if k > 0.0 && k.is_finite() { k } else { 2.0 };
        let r = window.max(1) as f64;
        Self {
            min: 1.0 / k,
            max: r / k,
            k,
        }
    }

    /// Eq. 1: `σ(s) = σ_min + (σ_max − σ_min) s`, with `s` clamped to `[0, 1]` (NaN → 0) so a
    /// bad similarity can never widen the kernel past the window.
    pub fn sigma(&self, similarity: f64) -> f64 {
        let s = if similarity.is_nan() {
            0.0
        } else {
            similarity.clamp(0.0, 1.0)
        };
        self.min + (self.max - self.min) * s
    }
}

/// `k = √2 · erf⁻¹(α)`: the half-width, in standard deviations, of the band that holds the
/// fraction `α` of a Gaussian's mass (α = 0.6827 → 1, α = 0.9545 → 2). `None` outside (0, 1).
pub fn k_from_mass(alpha: f64) -> Option<f64> {
    if !(alpha > 0.0 && alpha < 1.0) {
        return None;
    }
    // erf is monotone: bisection on [0, 10] is exact enough and needs no special functions crate.
    let (mut lo, mut hi) = (0.0_f64, 10.0_f64);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if erf(mid) < alpha {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(std::f64::consts::SQRT_2 * 0.5 * (lo + hi))
}

/// Error function by its Maclaurin series (|x| < 3) or continued fraction of erfc (|x| ≥ 3);
/// accurate to ~1e-14, which the band multiplier needs far less than.
pub fn erf(x: f64) -> f64 {
    if x < 0.0 {
        return -erf(-x);
    }
    if x < 3.0 {
        let mut term = x;
        let mut sum = x;
        let x2 = x * x;
        for n in 1..200 {
            term *= -x2 / n as f64;
            let add = term / (2 * n + 1) as f64;
            sum += add;
            if add.abs() < 1e-17 {
                break;
            }
        }
        2.0 / std::f64::consts::PI.sqrt() * sum
    } else {
        // erfc(x) = exp(-x²)/√π · 1/(x + 1/2/(x + 1/(x + 3/2/(x + ...)))), evaluated bottom-up.
        let mut f = x;
        for n in (1..60).rev() {
            f = x + (n as f64 / 2.0) / f;
        }
        1.0 - (-x * x).exp() / (std::f64::consts::PI.sqrt() * f)
    }
}

/// `GAUSSIANKERNEL(x; c, σ²) = exp(−(x − c)² / 2σ²)` over frames `0..len`, truncated outside
/// the band `|x − c| ≤ kσ`.
///
/// Why truncate: untruncated tails are positive (if tiny) for ~50 frames, and since
/// `P = NORMALIZE(S ⊙ N)` renormalises whatever mass is left, the search would keep walking
/// outward along vanishing tails instead of falling back to exploration. The band is exactly
/// the support Section 4.1 designs the width for ("restricting influence to adjacent frames"
/// at σ_min, "the entire window" at σ_max). Returns `(first_frame, values)`.
pub fn gaussian_kernel(center: usize, sigma: f64, band_k: f64, len: usize) -> (usize, Vec<f64>) {
    if len == 0 || center >= len || sigma.is_nan() || sigma <= 0.0 {
        return (center.min(len), Vec::new());
    }
    let half = (band_k * sigma + 1e-9).floor().max(0.0) as usize;
    let first = center.saturating_sub(half);
    let last = (center + half).min(len - 1);
    let values = (first..=last)
        .map(|x| {
            let d = x as f64 - center as f64;
            (-(d * d) / (2.0 * sigma * sigma)).exp()
        })
        .collect();
    (first, values)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounds_for_paper_defaults() {
        let b = SigmaBounds::new(3, 2.0);
        assert!((b.min - 0.5).abs() < 1e-12);
        assert!((b.max - 1.5).abs() < 1e-12);
    }

    #[test]
    fn width_interpolates_linearly_and_clamps() {
        let b = SigmaBounds::new(3, 2.0);
        assert!((b.sigma(0.0) - 0.5).abs() < 1e-12);
        assert!((b.sigma(1.0) - 1.5).abs() < 1e-12);
        assert!((b.sigma(0.5) - 1.0).abs() < 1e-12);
        assert!((b.sigma(0.25) - 0.75).abs() < 1e-12);
        assert!((b.sigma(-3.0) - 0.5).abs() < 1e-12);
        assert!((b.sigma(7.0) - 1.5).abs() < 1e-12);
        assert!((b.sigma(f64::NAN) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn mass_band_multiplier_matches_sigma_bands() {
        assert!((k_from_mass(0.6827).unwrap() - 1.0).abs() < 1e-3);
        assert!((k_from_mass(0.9545).unwrap() - 2.0).abs() < 1e-3);
        assert!(k_from_mass(1.0).is_none());
        assert!(k_from_mass(0.0).is_none());
        assert!((erf(1.0) - 0.842_700_792_949_714_9).abs() < 1e-12);
        assert!((erf(3.5) - 0.999_999_256_901_627_7).abs() < 1e-12);
    }

    #[test]
    fn kernel_support_is_the_mass_band() {
        // σ_min = 0.5, k = 2: band ±1 frame.
        let (first, v) = gaussian_kernel(10, 0.5, 2.0, 100);
        assert_eq!(first, 9);
        assert_eq!(v.len(), 3);
        assert!((v[1] - 1.0).abs() < 1e-12);
        assert!((v[0] - (-2.0_f64).exp()).abs() < 1e-12);
        // σ_max = 1.5, k = 2: band ±3 frames = the window.
        let (first, v) = gaussian_kernel(10, 1.5, 2.0, 100);
        assert_eq!(first, 7);
        assert_eq!(v.len(), 7);
        // Clipped at the video ends.
        let (first, v) = gaussian_kernel(1, 1.5, 2.0, 3);
        assert_eq!(first, 0);
        assert_eq!(v.len(), 3);
        assert!(gaussian_kernel(5, 1.0, 2.0, 3).1.is_empty());
    }
}
