//! sm-vision: the vision primitives more than one stage needs, below every stage.
//!
//! - [`RgbImage`] and the PNG readers for frames and 16-bit depth;
//! - [`embed`]: MobileNetV2 image embeddings and their cosine similarity (`embed.mobilenetv2`,
//!   and the alignment bench's key-frame similarity);
//! - [`matching`]: XFeat keypoints and descriptors with mutual-nearest-neighbour matching
//!   (the perception stage's `match.xfeat` and the alignment stages' pixel matches).
//!
//! Every model runs through `sm-onnx` (verified, session reused).

pub mod embed;
mod error;
pub mod image_io;
pub mod matching;

pub use error::{Result, VisionError};
pub use image_io::{load_depth_u16, load_rgb, RgbImage};
