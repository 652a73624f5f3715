//! Source stages: where frames and the question enter a graph.
//!
//! - `source.scene` reads a scene directory (docs/SCENE_FORMAT.md) and publishes every
//!   frame (and sensor depth) once into a frame store, plus the camera intrinsics.
//! - `source.video` decodes a video file through the `ffmpeg` command (a phone or robot
//!   recording) into the same frame store.
//! - `source.query` publishes the question.

pub mod descriptors;
pub mod progress;
pub mod stages;
pub mod video;

pub use descriptors::DESCRIPTORS;
