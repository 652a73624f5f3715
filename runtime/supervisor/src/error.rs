//! Why a run did not succeed, with everything needed to tell the user.

use std::fmt;
use std::path::PathBuf;
use std::time::Duration;

use crate::stats::RunReport;
use crate::status::ExitStatus;

/// The node whose failure is the root cause (its error came first), with the end of its
/// stderr.
#[derive(Debug, Clone)]
pub struct NodeFailure {
    pub node: String,
    pub kind: String,
    pub status: ExitStatus,
    /// The node's last stderr lines (at most `RunOptions::tail_lines`), oldest first.
    pub stderr_tail: Vec<String>,
    /// Nodes that failed after it, with errors of their own (consequences, mostly: "no
    /// memory arrived"), in the order they said so.
    pub then_failed: Vec<String>,
    /// Stats of the whole run (also written to `stats.json`).
    pub report: RunReport,
}

impl fmt::Display for NodeFailure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "node `{}` ({}) failed: {}",
            self.node, self.kind, self.status
        )?;
        if !self.then_failed.is_empty() {
            let then: Vec<String> = self.then_failed.iter().map(|n| format!("`{n}`")).collect();
            write!(f, " (then, in consequence: {})", then.join(", "))?;
        }
        if self.stderr_tail.is_empty() {
            write!(f, "; it wrote nothing to stderr")
        } else {
            write!(f, "; last lines of its stderr:")?;
            for line in &self.stderr_tail {
                write!(f, "\n  [{}] {}", self.node, line)?;
            }
            Ok(())
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum SupervisorError {
    /// The launch specs are unusable (nothing was started).
    #[error("invalid launch spec: {0}")]
    InvalidSpec(String),
    /// Preparing the output folder failed (nothing was started), or writing `stats.json`
    /// failed after a successful run.
    #[error("cannot {what} {path}: {source}")]
    Io {
        what: &'static str,
        path: PathBuf,
        source: std::io::Error,
    },
    /// A node's binary could not be started; the nodes already started were stopped.
    #[error("cannot start node `{node}` ({program}): {source}")]
    Spawn {
        node: String,
        program: PathBuf,
        source: std::io::Error,
        report: Box<RunReport>,
    },
    /// A node could not be waited for (e.g. the host process ignores SIGCHLD, so the kernel
    /// reaps children itself); the rest of the graph was stopped.
    #[error("cannot wait for node `{node}`: {source}")]
    Wait {
        node: String,
        source: std::io::Error,
        report: Box<RunReport>,
    },
    /// A node exited non-zero or died by a signal; the rest of the graph was stopped.
    #[error("{0}")]
    NodeFailed(Box<NodeFailure>),
    /// SIGINT or SIGTERM reached the supervisor; every node was stopped.
    #[error("interrupted by {signal}; all nodes stopped")]
    Interrupted {
        signal: String,
        number: i32,
        report: Box<RunReport>,
    },
    /// `RunOptions::timeout` elapsed; every node was stopped.
    #[error("graph still running after {after:?}; all nodes stopped")]
    TimedOut {
        after: Duration,
        report: Box<RunReport>,
    },
    /// The liveness check found a node stopped or the graph stalled; every node was stopped.
    #[error("{reason}; all nodes stopped")]
    Stalled {
        reason: String,
        report: Box<RunReport>,
    },
}

impl SupervisorError {
    /// Process exit code for a CLI: 128 + signal when interrupted (130 for SIGINT, 143 for
    /// SIGTERM), 1 for everything else.
    pub fn exit_code(&self) -> i32 {
        match self {
            SupervisorError::Interrupted { number, .. } => 128 + number,
            _ => 1,
        }
    }

    /// The run's stats, for errors that happen after nodes were started.
    pub fn report(&self) -> Option<&RunReport> {
        match self {
            SupervisorError::InvalidSpec(_) | SupervisorError::Io { .. } => None,
            SupervisorError::Spawn { report, .. }
            | SupervisorError::Wait { report, .. }
            | SupervisorError::Interrupted { report, .. }
            | SupervisorError::TimedOut { report, .. }
            | SupervisorError::Stalled { report, .. } => Some(report),
            SupervisorError::NodeFailed(failure) => Some(&failure.report),
        }
    }
}
