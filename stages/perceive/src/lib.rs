//! sm-perceive: the perception stage of SpatialMind (paper section 3.3) as a library.
//!
//! Backends are swappable by stage kind: detectors (`detect.centernet`, `detect.nanodet`,
//! `detect.oracle`), depth (`depth.sensor`, `depth.model`), object masks (depth cluster,
//! `segment.sam`), image embeddings (`embed.mobilenetv2`) and feature matching
//! (`match.xfeat`). Every model runs through `sm-onnx` (verified, session reused) and takes
//! a batch of frames, the batch size being a parameter.

pub mod depth;
pub mod detect;
mod error;
pub mod objects;
pub mod segment;
pub mod stage;

pub use error::{PerceiveError, Result};
pub use sm_onnx::ImageRef;
// Embeddings, XFeat matching and the image readers live in sm-vision (the alignment stages
// use them too); perception's paths to them stay.
pub(crate) use sm_vision::image_io;
pub use sm_vision::{embed, matching};
pub use sm_vision::{load_depth_u16, load_rgb, RgbImage};
