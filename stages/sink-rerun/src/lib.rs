//! sm-sink-rerun: live and recorded visualisation of every intermediate of a SpatialMind
//! run with the Rerun SDK (0.36.3). This is the only crate of the workspace that depends
//! on `rerun`, so the rest builds without it.
//!
//! Layers, bottom up:
//! - [`RerunLogger`]: one recording stream in a [`SinkMode`] (`save` an `.rrd` with its
//!   footer, `connect` to a running viewer, `spawn` one), typed log calls per pipeline
//!   output, and [`LogStats`] counting everything that could not be logged;
//! - [`SceneSink`]: one `on_*` call per received message; it joins poses, intrinsics,
//!   per-frame points and the memory into frustums, trees and per-object clouds;
//! - [`paths`]: the entity paths (table in that module);
//! - [`stage`]: the `sink.rerun` stage (ports, parameters, `OUT/sink.rerun.json`);
//! - [`rrd`]: reading a saved recording back through the `rerun` CLI (tests, checks).

pub mod assign;
pub mod blueprint;
pub mod error;
pub mod geometry;
mod items;
pub mod logger;
pub mod mode;
pub mod paths;
pub mod rrd;
pub mod scene;
pub mod stage;

pub use error::SinkError;
pub use items::{CAMERA_TO_Z_UP, ROOT_CAMERA_COLOUR};
pub use logger::{
    LogStats, LoggerOptions, RerunLogger, FRAME_TIMELINE, VIDEO_TIMELINE, WALL_TIMELINE,
};
pub use mode::{SinkMode, DEFAULT_CONNECT_URL, SDK_VERSION};
pub use scene::SceneSink;
