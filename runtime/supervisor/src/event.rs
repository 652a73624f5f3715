//! Messages from the helper threads (pipe readers, reapers) to the supervisor loop, which
//! owns all state and is the only place that prints or calls user callbacks.

use std::time::Instant;

use crate::status::ExitStatus;

/// Which pipe a line came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stream {
    Stdout,
    Stderr,
}

/// Resource usage of a reaped process, from `wait4()`'s `rusage`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Usage {
    pub max_rss_bytes: u64,
    pub user_cpu_s: f64,
    pub sys_cpu_s: f64,
}

#[derive(Debug)]
pub(crate) enum Event {
    Line {
        node: usize,
        stream: Stream,
        line: String,
    },
    Eof {
        node: usize,
    },
    Exited {
        node: usize,
        status: ExitStatus,
        usage: Usage,
        at: Instant,
    },
    /// `wait4` failed: the process is no longer ours to wait for (should not happen).
    WaitFailed {
        node: usize,
        error: std::io::Error,
    },
}
