//! How a node's process ended, in a form that can be printed, compared and stored in
//! `stats.json`.

use std::fmt;

use serde::{Deserialize, Serialize};

/// Final state of one node process, decoded from the `wait4()` status word.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ExitStatus {
    /// The process called `exit(code)`.
    Exited { code: i32 },
    /// The process was terminated by a signal.
    Signaled {
        /// Conventional name, e.g. `SIGSEGV` (or `SIG<n>` when unknown).
        signal: String,
        /// Raw signal number.
        number: i32,
        /// Whether the kernel reported a core dump.
        core_dumped: bool,
    },
}

impl ExitStatus {
    /// Decodes a raw status word as returned by `wait4()`.
    pub fn from_raw(status: libc::c_int) -> Self {
        if libc::WIFSIGNALED(status) {
            let number = libc::WTERMSIG(status);
            ExitStatus::Signaled {
                signal: signal_name(number),
                number,
                core_dumped: libc::WCOREDUMP(status),
            }
        } else {
            ExitStatus::Exited {
                code: libc::WEXITSTATUS(status),
            }
        }
    }

    /// `true` only for a clean `exit(0)`: the one outcome that counts as success.
    pub fn success(&self) -> bool {
        matches!(self, ExitStatus::Exited { code: 0 })
    }

    /// The exit code, when the process exited (rather than being killed).
    pub fn code(&self) -> Option<i32> {
        match self {
            ExitStatus::Exited { code } => Some(*code),
            ExitStatus::Signaled { .. } => None,
        }
    }

    /// The signal number, when the process was killed by one.
    pub fn signal(&self) -> Option<i32> {
        match self {
            ExitStatus::Exited { .. } => None,
            ExitStatus::Signaled { number, .. } => Some(*number),
        }
    }
}

impl fmt::Display for ExitStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ExitStatus::Exited { code } => write!(f, "exit code {code}"),
            ExitStatus::Signaled {
                signal,
                core_dumped,
                ..
            } => {
                write!(f, "killed by signal {signal}")?;
                if *core_dumped {
                    write!(f, " (core dumped)")?;
                }
                Ok(())
            }
        }
    }
}

/// Conventional Linux name of a signal number (`SIG<n>` for real-time and unknown ones).
pub fn signal_name(number: i32) -> String {
    let name = match number {
        libc::SIGHUP => "SIGHUP",
        libc::SIGINT => "SIGINT",
        libc::SIGQUIT => "SIGQUIT",
        libc::SIGILL => "SIGILL",
        libc::SIGTRAP => "SIGTRAP",
        libc::SIGABRT => "SIGABRT",
        libc::SIGBUS => "SIGBUS",
        libc::SIGFPE => "SIGFPE",
        libc::SIGKILL => "SIGKILL",
        libc::SIGUSR1 => "SIGUSR1",
        libc::SIGSEGV => "SIGSEGV",
        libc::SIGUSR2 => "SIGUSR2",
        libc::SIGPIPE => "SIGPIPE",
        libc::SIGALRM => "SIGALRM",
        libc::SIGTERM => "SIGTERM",
        libc::SIGSTKFLT => "SIGSTKFLT",
        libc::SIGCHLD => "SIGCHLD",
        libc::SIGCONT => "SIGCONT",
        libc::SIGSTOP => "SIGSTOP",
        libc::SIGTSTP => "SIGTSTP",
        libc::SIGTTIN => "SIGTTIN",
        libc::SIGTTOU => "SIGTTOU",
        libc::SIGURG => "SIGURG",
        libc::SIGXCPU => "SIGXCPU",
        libc::SIGXFSZ => "SIGXFSZ",
        libc::SIGVTALRM => "SIGVTALRM",
        libc::SIGPROF => "SIGPROF",
        libc::SIGWINCH => "SIGWINCH",
        libc::SIGIO => "SIGIO",
        libc::SIGPWR => "SIGPWR",
        libc::SIGSYS => "SIGSYS",
        other => return format!("SIG{other}"),
    };
    name.to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decodes_exit_code_and_signal_words() {
        // Linux status words: exit code in bits 8..16, signal in bits 0..7, core flag 0x80.
        assert_eq!(ExitStatus::from_raw(3 << 8), ExitStatus::Exited { code: 3 });
        assert!(ExitStatus::from_raw(0).success());
        let segv = ExitStatus::from_raw(libc::SIGSEGV | 0x80);
        assert_eq!(
            segv,
            ExitStatus::Signaled {
                signal: "SIGSEGV".into(),
                number: 11,
                core_dumped: true
            }
        );
        assert_eq!(segv.to_string(), "killed by signal SIGSEGV (core dumped)");
        assert_eq!(ExitStatus::Exited { code: 3 }.to_string(), "exit code 3");
        assert_eq!(signal_name(40), "SIG40");
    }
}
