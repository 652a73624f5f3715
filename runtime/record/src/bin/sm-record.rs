//! Hosts the recorder and the replayer that smrun adds to a run (`--record`, `replay`).

use std::process::ExitCode;

use sm_record::stages::{Recorder, Replayer};
use sm_runtime::{entry, stage_main};

fn main() -> ExitCode {
    stage_main(&[
        entry::<Recorder>(sm_record::RECORDER_KIND),
        entry::<Replayer>(sm_record::REPLAYER_KIND),
    ])
}
