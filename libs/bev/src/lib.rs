//! sm-bev: the visual prompt of the spatial memory (section 3.4, Figure 9), for the
//! `rasterise.bev` stage and for answerers that render a memory themselves.
//!
//! - [`bev::render_bev`]: a top-down PNG with a labelled 1 m grid, every object's oriented
//!   box footprint in its unique colour, a legend (colour swatch, index, label), and the
//!   root camera with its heading.
//! - [`text::text_block`]: the strict text block of object boxes in metres.
//! - [`render_prompt`]: both together in one of the prompt formats of the Table 5
//!   ablation ([`PromptFormat`]).

pub mod bev;
pub mod font;
pub mod text;

pub use bev::{render_bev, BevOptions, BevTransform, ObjectPoints};
pub use text::{legend_block, text_block};

use std::io::Cursor;
use std::str::FromStr;

use sm_memory::Memory;

#[derive(Debug, thiserror::Error)]
pub enum RasterError {
    #[error("image size {width}x{height} is too small (at least {min}x{min} pixels)")]
    TooSmall { width: u32, height: u32, min: u32 },
    #[error("unknown prompt format `{0}` (expected `bev+text`, `text` or `points`)")]
    UnknownFormat(String),
    #[error("PNG encoding failed: {0}")]
    Png(#[from] image::ImageError),
}

/// How the memory is shown to the VLM.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PromptFormat {
    /// BEV image of the boxes plus the text block of box coordinates (the paper's choice).
    #[default]
    BevText,
    /// The text block only, no image.
    Text,
    /// Dense object points drawn top-down in each object's colour, with the legend; the
    /// text part is the legend (labels and colours) without box coordinates.
    Points,
}

impl PromptFormat {
    pub fn as_str(self) -> &'static str {
        match self {
            PromptFormat::BevText => "bev+text",
            PromptFormat::Text => "text",
            PromptFormat::Points => "points",
        }
    }

    /// Whether an image goes with the prompt.
    pub fn has_image(self) -> bool {
        !matches!(self, PromptFormat::Text)
    }
}

impl FromStr for PromptFormat {
    type Err = RasterError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim() {
            "bev+text" | "bev" => Ok(PromptFormat::BevText),
            "text" => Ok(PromptFormat::Text),
            "points" => Ok(PromptFormat::Points),
            other => Err(RasterError::UnknownFormat(other.to_string())),
        }
    }
}

/// The visual prompt: the text part and, for image formats, the PNG bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct VisualPrompt {
    pub format: PromptFormat,
    pub text: String,
    pub png: Option<Vec<u8>>,
    pub width: u32,
    pub height: u32,
}

/// Render the memory in `format`. `points` are only used by [`PromptFormat::Points`].
pub fn render_prompt(
    memory: &Memory,
    format: PromptFormat,
    options: &BevOptions,
    points: &[ObjectPoints],
) -> Result<VisualPrompt, RasterError> {
    let (text, png) = match format {
        PromptFormat::Text => (text_block(memory), None),
        PromptFormat::BevText => {
            let img = render_bev(memory, options, None)?;
            (text_block(memory), Some(encode_png(&img)?))
        }
        PromptFormat::Points => {
            let img = render_bev(memory, options, Some(points))?;
            (legend_block(memory), Some(encode_png(&img)?))
        }
    };
    Ok(VisualPrompt {
        format,
        text,
        png,
        width: options.width,
        height: options.height,
    })
}

/// PNG bytes of an image.
pub fn encode_png(img: &image::RgbImage) -> Result<Vec<u8>, RasterError> {
    let mut out = Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png)?;
    Ok(out.into_inner())
}
