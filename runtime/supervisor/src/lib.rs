//! Supervision of a SpatialMind graph run: every node is its own OS process, started as
//! `<stage binary> --node OUT/nodes/<id>.node.json`, in its own process group and with the
//! parent-death signal set, so that no node outlives the supervisor. Output is forwarded
//! line by line with a `[node id]` prefix, the first failure stops the graph, and
//! `OUT/stats.json` records exit status, peak RSS and the nodes' own counters.
//!
//! See `SUPERVISION.md` in this crate for the full contract.

pub mod cleanup;
pub mod error;
mod event;
pub mod liveness;
pub mod output;
mod process;
mod signals;
pub mod spec;
pub mod stats;
pub mod status;
pub mod supervisor;

pub use cleanup::{
    default_shm_dirs, process_alive, remove_prefixed_files, remove_stale_runs, run_prefix,
    stale_runs, StaleRun,
};
pub use error::{NodeFailure, SupervisorError};
pub use event::Stream;
pub use liveness::Liveness;
pub use output::{LogLine, Progress, PROGRESS_MARKER};
pub use spec::{CleanupError, CleanupFn, LaunchSpec, LogFn, ProgressFn, RunOptions};
pub use stats::{NodeStats, Outcome, RunReport, RunStats, StatsReadError, Totals};
pub use status::{signal_name, ExitStatus};
pub use supervisor::{node_config_path, node_counters_path, run_graph};
