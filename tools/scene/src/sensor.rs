//! Simulated structured-light RGB-D depth from exact depth.
//!
//! Structured-light sensors (Kinect v1, PrimeSense) triangulate: they measure disparity
//! d = f·b / z in sub-pixel steps, so both the random error and the quantisation step grow
//! with z². We model: Gaussian noise σ = `noise_at_1m`·z² (1 cm at 1 m by default), disparity
//! quantised to 1/8 px with a 7.5 cm baseline, no return beyond `max_range` or closer than
//! `min_range`, holes along depth discontinuities (the projector's shadow and mixed pixels,
//! widened towards the far side) and sparse random dropouts.

/// Sensor model parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorModel {
    /// σ at 1 m, metres (σ(z) = noise_at_1m · z²).
    pub noise_at_1m: f64,
    pub baseline_m: f64,
    /// Disparity step in pixels.
    pub disparity_step_px: f64,
    pub min_range: f64,
    pub max_range: f64,
    /// Relative depth jump between neighbours that counts as an edge.
    pub edge_jump: f64,
    /// Pixels invalidated on the far side of an edge.
    pub edge_width: usize,
    /// Probability of a random dropout per pixel.
    pub dropout: f64,
}

impl Default for SensorModel {
    fn default() -> Self {
        SensorModel {
            noise_at_1m: 0.01,
            baseline_m: 0.075,
            disparity_step_px: 0.125,
            min_range: 0.35,
            max_range: 5.0,
            edge_jump: 0.05,
            edge_width: 2,
            dropout: 0.003,
        }
    }
}

/// A small fast deterministic generator (SplitMix64) for per-pixel noise.
pub(crate) struct SplitMix(pub u64);

impl SplitMix {
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in (0, 1].
    #[inline]
    pub fn unit(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 1.0) / (1u64 << 53) as f64
    }

    /// An approximately standard normal deviate: the Irwin–Hall sum of four 16-bit
    /// uniforms, centred and scaled to unit variance (tails end at ±3.46σ). One generator
    /// call and no transcendental functions per pixel keep the sensor model cheap.
    #[inline]
    pub fn normal(&mut self) -> f64 {
        let r = self.next_u64();
        let sum = (r & 0xffff) + ((r >> 16) & 0xffff) + ((r >> 32) & 0xffff) + (r >> 48);
        // Each term is uniform on 0..=65535: mean 32767.5, variance (65536² − 1) / 12.
        let centred = sum as f64 - 4.0 * 32767.5;
        centred / (4.0 * (65536.0f64 * 65536.0 - 1.0) / 12.0).sqrt()
    }
}

/// Sensor depth (metres, 0 = hole) from exact depth (0 = nothing) for a `width`-wide image.
pub fn simulate(exact: &[f32], width: usize, fx: f64, model: &SensorModel, seed: u64) -> Vec<f32> {
    let n = exact.len();
    let height = n.checked_div(width).unwrap_or(0);
    let mut hole = vec![false; n];
    // Edges: mark the far pixel of every jump and extend the hole away from the near side.
    let mark = |hole: &mut Vec<bool>, x: usize, y: usize, dx: i64, dy: i64| {
        for k in 0..model.edge_width as i64 {
            let (xx, yy) = (x as i64 + dx * k, y as i64 + dy * k);
            if xx >= 0 && yy >= 0 && (xx as usize) < width && (yy as usize) < height {
                hole[yy as usize * width + xx as usize] = true;
            }
        }
    };
    for y in 0..height {
        for x in 0..width {
            let i = y * width + x;
            let z = exact[i];
            if x + 1 < width {
                let zr = exact[i + 1];
                if jump(z, zr, model.edge_jump) {
                    if z > zr {
                        mark(&mut hole, x, y, -1, 0);
                    } else {
                        mark(&mut hole, x + 1, y, 1, 0);
                    }
                }
            }
            if y + 1 < height {
                let zd = exact[i + width];
                if jump(z, zd, model.edge_jump) {
                    if z > zd {
                        mark(&mut hole, x, y, 0, -1);
                    } else {
                        mark(&mut hole, x, y + 1, 0, 1);
                    }
                }
            }
        }
    }
    let fb = fx * model.baseline_m;
    let mut rng = SplitMix(seed ^ 0xdeb7_5e75_0000_0001);
    let mut out = vec![0.0f32; n];
    // Dropouts are drawn as a run-length: the gap to the next dropout is geometric.
    let log_keep = (1.0 - model.dropout.clamp(0.0, 0.999_999)).ln();
    let next_gap = |rng: &mut SplitMix| -> usize {
        if log_keep == 0.0 {
            usize::MAX
        } else {
            (rng.unit().ln() / log_keep) as usize
        }
    };
    let mut until_drop = next_gap(&mut rng);
    for i in 0..n {
        let z = exact[i] as f64;
        let drop = until_drop == 0;
        if drop {
            until_drop = next_gap(&mut rng);
        } else {
            until_drop -= 1;
        }
        if hole[i] || drop || !(z >= model.min_range && z <= model.max_range) {
            continue;
        }
        let g = rng.normal();
        let noisy = z + g * model.noise_at_1m * z * z;
        if noisy <= 0.0 {
            continue;
        }
        let disparity = fb / noisy;
        let q = (disparity / model.disparity_step_px).round() * model.disparity_step_px;
        if q <= 0.0 {
            continue;
        }
        let zq = fb / q;
        if zq <= model.max_range {
            out[i] = zq as f32;
        }
    }
    out
}

fn jump(a: f32, b: f32, rel: f64) -> bool {
    if a <= 0.0 || b <= 0.0 {
        return a != b;
    }
    let (a, b) = (a as f64, b as f64);
    (a - b).abs() > rel * a.min(b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_grows_with_z_squared_and_range_is_limited() {
        let model = SensorModel::default();
        let (w, h) = (200, 100);
        for z in [1.0f32, 2.0, 3.0] {
            let exact = vec![z; w * h];
            let out = simulate(&exact, w, 525.0, &model, 9);
            let valid: Vec<f64> = out
                .iter()
                .filter(|v| **v > 0.0)
                .map(|v| (*v - z) as f64)
                .collect();
            assert!(valid.len() as f64 > 0.99 * (w * h) as f64 * (1.0 - model.dropout) - 50.0);
            let mean = valid.iter().sum::<f64>() / valid.len() as f64;
            let sd =
                (valid.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / valid.len() as f64).sqrt();
            let want = model.noise_at_1m * (z as f64).powi(2);
            // Quantisation adds a little variance (step²/12).
            let step = (z as f64).powi(2) / (525.0 * model.baseline_m) * model.disparity_step_px;
            let expected = (want * want + step * step / 12.0).sqrt();
            assert!(
                (sd - expected).abs() < 0.1 * expected,
                "z {z}: sd {sd} expected {expected}"
            );
            assert!(mean.abs() < 0.1 * want, "z {z}: bias {mean}");
        }
        // Beyond the range and too close: no returns.
        let out = simulate(&vec![5.5f32; 100], 10, 525.0, &model, 1);
        assert!(out.iter().all(|v| *v == 0.0));
        let out = simulate(&vec![0.2f32; 100], 10, 525.0, &model, 1);
        assert!(out.iter().all(|v| *v == 0.0));
    }

    #[test]
    fn depth_edges_become_holes_on_the_far_side() {
        let model = SensorModel {
            dropout: 0.0,
            ..SensorModel::default()
        };
        // Left half 1 m, right half 3 m.
        let (w, h) = (20, 4);
        let exact: Vec<f32> = (0..w * h)
            .map(|i| if i % w < 10 { 1.0 } else { 3.0 })
            .collect();
        let out = simulate(&exact, w, 525.0, &model, 2);
        for y in 0..h {
            let row = &out[y * w..(y + 1) * w];
            assert!(row[9] > 0.0, "near side kept");
            assert_eq!(row[10], 0.0);
            assert_eq!(row[11], 0.0);
            assert!(row[13] > 0.0);
        }
    }
}
