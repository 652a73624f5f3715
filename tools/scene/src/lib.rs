//! sm-scene: the project's input format and its ground truth.
//!
//! - [`reader::SceneDir`] / [`writer::SceneWriter`]: scene directories (docs/SCENE_FORMAT.md),
//!   re-exported from `sm-scene-format`.
//! - [`render::render_scene`]: renders a layout (a ground-truth [`sm_memory::Memory`], e.g.
//!   from `sm_memory::vsibench::load`, or [`layout::random_layout`]) into a scene directory
//!   with exact depth, simulated sensor depth, instance masks, poses and visibility.
//! - [`questions::generate_questions`]: VSI-Bench questions with computed ground truth.
//! - [`score`]: VSI-Bench's metrics, aggregation, the Table 1 formatter and results.json.
//! - [`gt_memory::memory_from_scene_gt`]: the ideal memory of a rendered scene.

pub mod gt_memory;
pub mod layout;
pub mod math;
pub mod questions;
pub mod raster;
pub mod render;
pub mod resample;
pub mod score;
pub mod sensor;
pub mod texture;
pub mod trajectory;

// The scene directory format itself is sm-scene-format's (the stages read it without the
// renderer); its paths stay reachable from here.
pub use sm_scene_format::{error, format, reader, writer};

pub use error::{Result, SceneError};
pub use format::{Camera, FramePose, GtObject, Question, SceneInfo, VisibilityFile, VisibleObject};
pub use gt_memory::memory_from_scene_gt;
pub use layout::{random_layout, SceneModel};
pub use questions::{
    generate_questions, generate_questions_with, questions_for_scene, QuestionOptions,
};
pub use reader::{parse_camera, parse_questions, SceneDir};
pub use render::{render_scene, RenderOptions, RenderSummary, Renderer};
pub use score::{
    aggregate, exact_match, format_table, mean_relative_accuracy, score_question, write_results,
    QuestionResult, Scores,
};
pub use writer::SceneWriter;
