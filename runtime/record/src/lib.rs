//! sm-record: every message a graph run moves, written to an MCAP file as it crosses its
//! edge, and a recording published back into a run in place of the nodes that produced it.
//!
//! The library is the file format ([`format`]), reading ([`read`]) and writing ([`write`])
//! it, and the planning of which processes a recorded or replayed run starts ([`plan`]):
//! pure functions that `smrun` calls before anything starts. The `sm-record` binary hosts
//! the two hidden stages ([`stages`]) that do the recording and the replaying.

pub mod error;
pub mod format;
pub mod plan;
pub mod read;
pub mod stages;
pub mod write;

pub use error::{PlanError, RecordError};
pub use format::{ChannelStats, Envelope, NodeInfo, RunInfo};
pub use plan::{
    add_recorder, downstream_of, plan_replay, run_info, upstream_of, RecorderParams, ReplayPlan,
    ReplayerParams, BINARY, RECORDER_ID, RECORDER_KIND, REPLAYER_ID, REPLAYER_KIND,
};
pub use read::{extract_answers, for_each_message, ChannelInfo, ReadMessage, Recording};
pub use write::{ChannelSpec, Compression, RecordedMessage, RecordingWriter};
