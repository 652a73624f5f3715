//! What to launch and how to supervise it.

use std::collections::BTreeMap;
use std::fmt;
use std::path::PathBuf;
use std::time::Duration;

use serde::{Deserialize, Serialize};
use sm_graph::NodeConfig;

use crate::cleanup::default_shm_dirs;
use crate::output::{LogLine, Progress};

/// One node to start: its resolved configuration and the binary that implements its stage.
///
/// The process is started as `<program> <args..> --node <OUT/nodes/<id>.node.json>`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaunchSpec {
    pub config: NodeConfig,
    /// The stage binary.
    pub program: PathBuf,
    /// Arguments placed before `--node` (normally empty; used to launch scripts).
    #[serde(default)]
    pub args: Vec<String>,
    /// Extra environment variables (the supervisor's environment, `RUST_LOG` included, is
    /// inherited).
    #[serde(default)]
    pub env: BTreeMap<String, String>,
    /// A node that runs beside the graph rather than in it (a bridge to other hosts): once
    /// every other node has ended well it gets SIGTERM, and its exit then ends the run.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub companion: bool,
}

impl LaunchSpec {
    pub fn new(config: NodeConfig, program: impl Into<PathBuf>) -> Self {
        LaunchSpec {
            config,
            program: program.into(),
            args: Vec::new(),
            env: BTreeMap::new(),
            companion: false,
        }
    }
}

/// Error type a cleanup callback may return; it is logged, never fatal.
pub type CleanupError = Box<dyn std::error::Error + Send + Sync>;
/// Removes stale transport resources (e.g. sm-runtime's iceoryx2 stale-node cleanup).
pub type CleanupFn = Box<dyn Fn() -> Result<(), CleanupError>>;
/// Receives `(node id, progress)` for every `SM_PROGRESS` line.
pub type ProgressFn = Box<dyn Fn(&str, &Progress)>;
/// Receives every other output line of every node.
pub type LogFn = Box<dyn Fn(&LogLine<'_>)>;

/// How to supervise a run. Callbacks run on the thread that called `run_graph`.
pub struct RunOptions {
    /// The run's output folder: `nodes/` and `stats.json` go here.
    pub out_dir: PathBuf,
    /// Time between SIGTERM and SIGKILL when stopping the graph.
    pub grace: Duration,
    /// Stop the graph (and fail) if it runs longer than this.
    pub timeout: Option<Duration>,
    /// Install SIGINT/SIGTERM handlers for the duration of the run (process-wide: only one
    /// run with this set may be in progress at a time).
    pub handle_signals: bool,
    /// How many stderr lines per node are kept for the failure report.
    pub tail_lines: usize,
    /// Called before the first node starts and after the last one is reaped.
    pub cleanup: Option<CleanupFn>,
    /// Folders in which files named with the run's `iceoryx_prefix` are removed before
    /// start and after stop (default `/dev/shm`, `/tmp/iceoryx2`).
    pub shm_dirs: Vec<PathBuf>,
    /// When a stopped node or a stalled graph ends the run ([`crate::liveness`]).
    pub liveness: crate::liveness::Liveness,
    /// Progress lines go here instead of being printed.
    pub on_progress: Option<ProgressFn>,
    /// Replaces the default printing of `[id] line` (stderr lines to stderr, stdout lines to
    /// stdout), e.g. to print through a progress-bar library.
    pub on_log: Option<LogFn>,
}

impl RunOptions {
    /// Defaults: 1.5 s grace, no timeout, signal handling on, 20 tail lines, no callbacks,
    /// the default iceoryx2 folders.
    pub fn new(out_dir: impl Into<PathBuf>) -> Self {
        RunOptions {
            out_dir: out_dir.into(),
            grace: Duration::from_millis(1500),
            timeout: None,
            handle_signals: true,
            tail_lines: 20,
            cleanup: None,
            shm_dirs: default_shm_dirs(),
            liveness: crate::liveness::Liveness::default(),
            on_progress: None,
            on_log: None,
        }
    }
}

impl fmt::Debug for RunOptions {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("RunOptions")
            .field("out_dir", &self.out_dir)
            .field("grace", &self.grace)
            .field("timeout", &self.timeout)
            .field("handle_signals", &self.handle_signals)
            .field("tail_lines", &self.tail_lines)
            .field("cleanup", &self.cleanup.is_some())
            .field("shm_dirs", &self.shm_dirs)
            .field("on_progress", &self.on_progress.is_some())
            .field("on_log", &self.on_log.is_some())
            .finish()
    }
}
