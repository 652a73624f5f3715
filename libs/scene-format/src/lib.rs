//! sm-scene-format: the project's input format, a scene directory (docs/SCENE_FORMAT.md).
//!
//! - [`reader::SceneDir`]: frames, depth, camera, and the ground truth a rendered or
//!   recorded scene carries (poses, objects, visibility, questions);
//! - [`writer::SceneWriter`]: the same layout written, for the renderer, resampling and
//!   tools that import other datasets.
//!
//! The renderer and the question generator that produce such directories are in `sm-scene`
//! (tools/scene); stages read scenes through this crate only.

pub mod error;
pub mod format;
pub mod reader;
pub mod writer;

pub use error::{Result, SceneError};
pub use format::{Camera, FramePose, GtObject, Question, SceneInfo, VisibilityFile, VisibleObject};
pub use reader::{parse_camera, parse_questions, SceneDir};
pub use writer::SceneWriter;
