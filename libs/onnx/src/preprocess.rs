//! Turning RGB8 frames into a model's float input as its manifest entry describes, for a
//! whole batch at once.

use crate::error::{OnnxError, Result};
use crate::manifest::{ChannelOrder, Layout, Preprocessing};

/// A borrowed RGB8 image, row-major, `width * height * 3` bytes.
#[derive(Debug, Clone, Copy)]
pub struct ImageRef<'a> {
    pub rgb: &'a [u8],
    pub width: u32,
    pub height: u32,
}

impl<'a> ImageRef<'a> {
    /// Checks that the buffer holds exactly `width * height` RGB pixels.
    pub fn new(rgb: &'a [u8], width: u32, height: u32) -> Result<ImageRef<'a>> {
        let expected = width as usize * height as usize * 3;
        if rgb.len() != expected || width == 0 || height == 0 {
            return Err(OnnxError::Input {
                model: String::from("(image)"),
                message: format!(
                    "image buffer has {} bytes, {width}x{height} RGB needs {expected}",
                    rgb.len()
                ),
            });
        }
        Ok(ImageRef { rgb, width, height })
    }
}

impl Preprocessing {
    /// Shape of a batch of `batch` images: `[b,3,h,w]` or `[b,h,w,3]`.
    pub fn batch_shape(&self, batch: usize) -> Vec<usize> {
        let (h, w) = (self.height as usize, self.width as usize);
        match self.layout {
            Layout::Nchw => vec![batch, 3, h, w],
            Layout::Nhwc => vec![batch, h, w, 3],
        }
    }

    /// The batch tensor (shape [`Preprocessing::batch_shape`]) for these images.
    pub fn batch_tensor(&self, images: &[ImageRef<'_>]) -> Result<Vec<f32>> {
        let per_image = self.width as usize * self.height as usize * 3;
        let mut out = vec![0.0f32; per_image * images.len()];
        for (image, chunk) in images.iter().zip(out.chunks_mut(per_image.max(1))) {
            self.write_image(image, chunk)?;
        }
        Ok(out)
    }

    /// Writes one image into `out` (one batch slot).
    pub fn write_image(&self, image: &ImageRef<'_>, out: &mut [f32]) -> Result<()> {
        let image = ImageRef::new(image.rgb, image.width, image.height)?;
        let (w, h) = (self.width as usize, self.height as usize);
        if out.len() != w * h * 3 {
            return Err(OnnxError::Input {
                model: String::from("(image)"),
                message: format!("batch slot has {} values, needs {}", out.len(), w * h * 3),
            });
        }
        let order: [usize; 3] = match self.channels {
            ChannelOrder::Rgb => [0, 1, 2],
            ChannelOrder::Bgr => [2, 1, 0],
        };
        let mul: [f32; 3] = std::array::from_fn(|c| self.scale / self.std[c]);
        let add: [f32; 3] = std::array::from_fn(|c| -self.mean[c] / self.std[c]);
        let xs = sample_axis(image.width as usize, w);
        let ys = sample_axis(image.height as usize, h);
        let src_w = image.width as usize;
        for (oy, &(y0, y1, fy)) in ys.iter().enumerate() {
            let row0 = &image.rgb[y0 * src_w * 3..(y0 + 1) * src_w * 3];
            let row1 = &image.rgb[y1 * src_w * 3..(y1 + 1) * src_w * 3];
            for (ox, &(x0, x1, fx)) in xs.iter().enumerate() {
                for (c, &src_c) in order.iter().enumerate() {
                    let p = |row: &[u8], x: usize| f32::from(row[x * 3 + src_c]);
                    let top = p(row0, x0) + (p(row0, x1) - p(row0, x0)) * fx;
                    let bottom = p(row1, x0) + (p(row1, x1) - p(row1, x0)) * fx;
                    let v = top + (bottom - top) * fy;
                    let index = match self.layout {
                        Layout::Nchw => c * w * h + oy * w + ox,
                        Layout::Nhwc => (oy * w + ox) * 3 + c,
                    };
                    out[index] = v * mul[c] + add[c];
                }
            }
        }
        Ok(())
    }
}

/// Bilinear sample positions along one axis with half-pixel centres (the convention of
/// OpenCV `INTER_LINEAR` and `align_corners=False`): `(i0, i1, weight of i1)` per output.
pub fn sample_axis(src: usize, dst: usize) -> Vec<(usize, usize, f32)> {
    let scale = src as f32 / dst.max(1) as f32;
    let last = src.saturating_sub(1);
    (0..dst)
        .map(|o| {
            let s = ((o as f32 + 0.5) * scale - 0.5).max(0.0);
            let i0 = (s.floor() as usize).min(last);
            let i1 = (i0 + 1).min(last);
            (i0, i1, s - i0 as f32)
        })
        .collect()
}

/// Bilinear resize of a single-channel float map (e.g. a depth or mask output back to the
/// frame size).
pub fn resize_plane(
    src: &[f32],
    src_w: usize,
    src_h: usize,
    dst_w: usize,
    dst_h: usize,
) -> Vec<f32> {
    if src.len() != src_w * src_h || src.is_empty() {
        return vec![0.0; dst_w * dst_h];
    }
    let xs = sample_axis(src_w, dst_w);
    let ys = sample_axis(src_h, dst_h);
    let mut out = Vec::with_capacity(dst_w * dst_h);
    for &(y0, y1, fy) in &ys {
        for &(x0, x1, fx) in &xs {
            let a = src[y0 * src_w + x0];
            let b = src[y0 * src_w + x1];
            let c = src[y1 * src_w + x0];
            let d = src[y1 * src_w + x1];
            let top = a + (b - a) * fx;
            let bottom = c + (d - c) * fx;
            out.push(top + (bottom - top) * fy);
        }
    }
    out
}
