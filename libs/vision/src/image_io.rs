//! Owned frames and loading them from PNG/JPEG files (tests, benchmarks, scene folders).

use std::path::Path;

use sm_onnx::ImageRef;

use crate::error::{input, Result, VisionError};

/// An owned RGB8 frame.
#[derive(Debug, Clone, PartialEq)]
pub struct RgbImage {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
}

impl RgbImage {
    pub fn new(width: u32, height: u32, rgb: Vec<u8>) -> Result<RgbImage> {
        if rgb.len() != width as usize * height as usize * 3 || width == 0 || height == 0 {
            return Err(input(format!(
                "{width}x{height} RGB needs {} bytes, got {}",
                width as usize * height as usize * 3,
                rgb.len()
            )));
        }
        Ok(RgbImage { width, height, rgb })
    }

    /// A copy of the pixels of a `Frame` message (its header and binary part), checked:
    /// RGB8, and as many bytes as the header says.
    pub fn from_frame(frame: &sm_messages::Frame, pixels: &[u8]) -> Result<RgbImage> {
        if frame.format != sm_messages::PixelFormat::Rgb8 {
            return Err(input(format!(
                "frame {} is {:?}, not Rgb8",
                frame.index, frame.format
            )));
        }
        RgbImage::new(frame.width, frame.height, pixels.to_vec())
            .map_err(|e| input(format!("pixels of frame {}: {e}", frame.index)))
    }

    pub fn view(&self) -> ImageRef<'_> {
        ImageRef {
            rgb: &self.rgb,
            width: self.width,
            height: self.height,
        }
    }

    /// The top-left `width x height` part.
    pub fn crop(&self, width: u32, height: u32) -> Result<RgbImage> {
        if width > self.width || height > self.height || width == 0 || height == 0 {
            return Err(input(format!(
                "cannot crop {}x{} to {width}x{height}",
                self.width, self.height
            )));
        }
        let mut rgb = Vec::with_capacity(width as usize * height as usize * 3);
        for y in 0..height as usize {
            let start = y * self.width as usize * 3;
            rgb.extend_from_slice(&self.rgb[start..start + width as usize * 3]);
        }
        Ok(RgbImage { width, height, rgb })
    }
}

/// Loads any PNG/JPEG as RGB8.
pub fn load_rgb(path: &Path) -> Result<RgbImage> {
    let image = image::open(path).map_err(|e| VisionError::Image {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let rgb = image.to_rgb8();
    let (width, height) = rgb.dimensions();
    RgbImage::new(width, height, rgb.into_raw())
}

/// Loads a 16-bit single-channel depth PNG (raw sensor units): `(width, height, values)`.
pub fn load_depth_u16(path: &Path) -> Result<(u32, u32, Vec<u16>)> {
    let image = image::open(path).map_err(|e| VisionError::Image {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    match image {
        image::DynamicImage::ImageLuma16(buffer) => {
            let (w, h) = buffer.dimensions();
            Ok((w, h, buffer.into_raw()))
        }
        other => Err(VisionError::Image {
            path: path.to_path_buf(),
            message: format!(
                "expected a 16-bit grayscale depth image, got {:?}",
                other.color()
            ),
        }),
    }
}
