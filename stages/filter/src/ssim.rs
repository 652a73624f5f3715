//! SSIM (Wang et al. 2004): 11 × 11 Gaussian window, σ = 1.5, K1 = 0.01, K2 = 0.03, mean over
//! the image — the costly check the filter runs only on candidate scene changes.

use crate::gray::Gray;
use crate::FilterError;

fn gaussian_taps() -> [f32; 11] {
    let mut k = [0f32; 11];
    let mut sum = 0.0;
    for (i, v) in k.iter_mut().enumerate() {
        let d = i as f32 - 5.0;
        *v = (-(d * d) / (2.0 * 1.5 * 1.5)).exp();
        sum += *v;
    }
    k.iter_mut().for_each(|v| *v /= sum);
    k
}

/// Separable Gaussian blur with clamped borders.
fn blur(src: &[f32], w: usize, h: usize, taps: &[f32; 11]) -> Vec<f32> {
    let mut tmp = vec![0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            let mut s = 0.0;
            for (k, t) in taps.iter().enumerate() {
                let xx = (x as isize + k as isize - 5).clamp(0, w as isize - 1) as usize;
                s += t * src[y * w + xx];
            }
            tmp[y * w + x] = s;
        }
    }
    let mut out = vec![0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            let mut s = 0.0;
            for (k, t) in taps.iter().enumerate() {
                let yy = (y as isize + k as isize - 5).clamp(0, h as isize - 1) as usize;
                s += t * tmp[yy * w + x];
            }
            out[y * w + x] = s;
        }
    }
    out
}

/// Mean SSIM of two greyscale images of the same size, in [-1, 1] (1 = identical).
pub fn ssim(a: &Gray, b: &Gray) -> Result<f64, FilterError> {
    if a.width != b.width || a.height != b.height {
        return Err(FilterError::SizeMismatch {
            a: (a.width, a.height),
            b: (b.width, b.height),
        });
    }
    let (w, h) = (a.width, a.height);
    let taps = gaussian_taps();
    let fa: Vec<f32> = a.data.iter().map(|&v| v as f32).collect();
    let fb: Vec<f32> = b.data.iter().map(|&v| v as f32).collect();
    let aa: Vec<f32> = fa.iter().map(|v| v * v).collect();
    let bb: Vec<f32> = fb.iter().map(|v| v * v).collect();
    let ab: Vec<f32> = fa.iter().zip(&fb).map(|(x, y)| x * y).collect();
    let (ma, mb) = (blur(&fa, w, h, &taps), blur(&fb, w, h, &taps));
    let (saa, sbb, sab) = (
        blur(&aa, w, h, &taps),
        blur(&bb, w, h, &taps),
        blur(&ab, w, h, &taps),
    );
    let c1 = (0.01f64 * 255.0).powi(2);
    let c2 = (0.03f64 * 255.0).powi(2);
    let mut total = 0.0f64;
    for i in 0..w * h {
        let (mx, my) = (ma[i] as f64, mb[i] as f64);
        let vx = (saa[i] as f64 - mx * mx).max(0.0);
        let vy = (sbb[i] as f64 - my * my).max(0.0);
        let cxy = sab[i] as f64 - mx * my;
        total +=
            ((2.0 * mx * my + c1) * (2.0 * cxy + c2)) / ((mx * mx + my * my + c1) * (vx + vy + c2));
    }
    Ok(total / (w * h) as f64)
}
