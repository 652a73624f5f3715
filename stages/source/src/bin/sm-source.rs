//! Process entry of the source stage kinds.

use std::process::ExitCode;

use sm_runtime::{entry, stage_main};
use sm_source::stages::{MemorySource, QuerySource, SceneSource, VideoSource};

fn main() -> ExitCode {
    stage_main(&[
        entry::<SceneSource>("source.scene"),
        entry::<VideoSource>("source.video"),
        entry::<QuerySource>("source.query"),
        entry::<MemorySource>("source.memory"),
    ])
}
