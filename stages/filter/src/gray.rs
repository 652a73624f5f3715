//! Working-resolution greyscale images: every check of the filter runs on one small luma
//! image per frame, so its cost does not grow with the camera's resolution.

use crate::FilterError;

/// 8-bit greyscale image, row-major.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Gray {
    pub width: usize,
    pub height: usize,
    pub data: Vec<u8>,
}

impl Gray {
    /// Pixel at (x, y); callers keep coordinates in range.
    #[inline]
    pub fn at(&self, x: usize, y: usize) -> u8 {
        self.data[y * self.width + x]
    }

    /// BT.601 luma of an RGB8 frame, box-averaged by the smallest integer factor that brings
    /// the longer side to at most `max_side` (0 = no downscaling).
    pub fn from_rgb(
        width: u32,
        height: u32,
        rgb: &[u8],
        max_side: u32,
    ) -> Result<Self, FilterError> {
        let (w, h) = (width as usize, height as usize);
        if w == 0 || h == 0 || rgb.len() < w * h * 3 {
            return Err(FilterError::BadFrame {
                width,
                height,
                bytes: rgb.len(),
            });
        }
        let longer = w.max(h);
        let f = if max_side == 0 {
            1
        } else {
            longer.div_ceil(max_side as usize).max(1)
        };
        let (ow, oh) = ((w / f).max(1), (h / f).max(1));
        let mut data = vec![0u8; ow * oh];
        // Row-wise accumulation: one pass over the input, BT.601 luma in 8.8 fixed point.
        let mut acc = vec![0u32; ow];
        for oy in 0..oh {
            acc.iter_mut().for_each(|a| *a = 0);
            let rows = oy * f..((oy + 1) * f).min(h);
            let n = (rows.len() * f.min(w)) as u32;
            for y in rows {
                let row = &rgb[y * w * 3..(y * w + (ow * f).min(w)) * 3];
                for (x, p) in row.chunks_exact(3).enumerate() {
                    acc[x / f] += 77 * p[0] as u32 + 150 * p[1] as u32 + 29 * p[2] as u32;
                }
            }
            for (d, a) in data[oy * ow..(oy + 1) * ow].iter_mut().zip(&acc) {
                *d = ((a / 256 + n / 2) / n.max(1)).min(255) as u8;
            }
        }
        Ok(Self {
            width: ow,
            height: oh,
            data,
        })
    }

    /// Box-averaged by the smallest integer factor that brings the longer side to at most
    /// `max_side` (a copy when it already fits).
    pub fn shrink_to(&self, max_side: usize) -> Gray {
        let f = self.width.max(self.height).div_ceil(max_side.max(1)).max(1);
        if f == 1 {
            return self.clone();
        }
        let (ow, oh) = ((self.width / f).max(1), (self.height / f).max(1));
        let mut data = vec![0u8; ow * oh];
        for oy in 0..oh {
            for ox in 0..ow {
                let mut sum = 0u32;
                let mut n = 0u32;
                for y in oy * f..((oy + 1) * f).min(self.height) {
                    for x in ox * f..((ox + 1) * f).min(self.width) {
                        sum += self.at(x, y) as u32;
                        n += 1;
                    }
                }
                data[oy * ow + ox] = ((sum + n / 2) / n.max(1)) as u8;
            }
        }
        Gray {
            width: ow,
            height: oh,
            data,
        }
    }

    /// Mean over a (2r+1)² box at every pixel (borders clamped), via an integral image.
    pub fn box_blur(&self, r: usize) -> Gray {
        let (w, h) = (self.width, self.height);
        let mut integral = vec![0u64; (w + 1) * (h + 1)];
        for y in 0..h {
            let mut row = 0u64;
            for x in 0..w {
                row += self.at(x, y) as u64;
                integral[(y + 1) * (w + 1) + x + 1] = integral[y * (w + 1) + x + 1] + row;
            }
        }
        let mut data = vec![0u8; w * h];
        for y in 0..h {
            let (y0, y1) = (y.saturating_sub(r), (y + r + 1).min(h));
            for x in 0..w {
                let (x0, x1) = (x.saturating_sub(r), (x + r + 1).min(w));
                let s = integral[y1 * (w + 1) + x1] + integral[y0 * (w + 1) + x0]
                    - integral[y0 * (w + 1) + x1]
                    - integral[y1 * (w + 1) + x0];
                let n = ((y1 - y0) * (x1 - x0)) as u64;
                data[y * w + x] = ((s + n / 2) / n) as u8;
            }
        }
        Gray {
            width: w,
            height: h,
            data,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn downscales_by_integer_factor() {
        let rgb = vec![100u8; 640 * 480 * 3];
        let g = Gray::from_rgb(640, 480, &rgb, 320).unwrap();
        assert_eq!((g.width, g.height), (320, 240));
        assert!(g.data.iter().all(|&v| v == 100));
        assert!(Gray::from_rgb(10, 10, &rgb[..5], 0).is_err());
    }

    #[test]
    fn box_blur_keeps_flat_images() {
        let g = Gray {
            width: 5,
            height: 4,
            data: vec![7; 20],
        };
        assert_eq!(g.box_blur(2).data, vec![7; 20]);
    }
}
