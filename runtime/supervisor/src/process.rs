//! Starting a node process and reaping it.
//!
//! Each node runs in its own process group (pgid = its pid) so that one `kill(-pgid)` reaches
//! anything it forked, and with `PR_SET_PDEATHSIG = SIGKILL` so that the kernel kills it
//! when the supervisor dies, even by SIGKILL. The parent-death signal fires when the *thread*
//! that forked the child exits; children are therefore forked on the thread that called
//! `run_graph`, which stays blocked in it until every child has been reaped.

use std::io;
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::mpsc::Sender;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Instant;

use crate::event::Stream;
use crate::event::{Event, Usage};
use crate::output::spawn_reader;
use crate::spec::LaunchSpec;
use crate::status::ExitStatus;

/// A started node process.
#[derive(Debug)]
pub(crate) struct Child {
    pub pid: libc::pid_t,
    pub started: Instant,
    /// How many of its output pipes are being read (normally 2).
    pub streams: usize,
    /// `true` once `wait4` has released the pid. Held locked while signalling, so that the
    /// supervisor can never signal a pid (or group) that the kernel may already have reused.
    reaped: Arc<Mutex<bool>>,
}

fn lock(flag: &Mutex<bool>) -> MutexGuard<'_, bool> {
    flag.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

impl Child {
    /// Sends `signal` to the node's whole process group unless it has already been reaped.
    /// Returns whether a signal was sent.
    pub fn signal_group(&self, signal: libc::c_int) -> bool {
        let reaped = lock(&self.reaped);
        if *reaped {
            return false;
        }
        // SAFETY: plain syscall; the pid is still ours (zombie or alive) while `reaped` is
        // false and locked.
        unsafe { libc::kill(-self.pid, signal) == 0 }
    }
}

/// Forks and execs `<program> <args..> --node <config_path>` and starts the threads that
/// forward its output and wait for it.
pub(crate) fn spawn_node(
    index: usize,
    spec: &LaunchSpec,
    config_path: &Path,
    events: &Sender<Event>,
) -> io::Result<Child> {
    let mut command = Command::new(&spec.program);
    command
        .args(&spec.args)
        .arg("--node")
        .arg(config_path)
        .envs(&spec.env)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .process_group(0);
    // SAFETY: getpid has no preconditions.
    let supervisor_pid = unsafe { libc::getpid() };
    // SAFETY: the closure runs between fork and exec and only makes async-signal-safe
    // syscalls (prctl, getppid); it allocates nothing.
    unsafe {
        command.pre_exec(move || {
            if libc::prctl(
                libc::PR_SET_PDEATHSIG,
                libc::SIGKILL as libc::c_ulong,
                0,
                0,
                0,
            ) != 0
            {
                return Err(io::Error::last_os_error());
            }
            // The supervisor may have died between fork and prctl: then no signal will come.
            if libc::getppid() != supervisor_pid {
                return Err(io::Error::from_raw_os_error(libc::ESRCH));
            }
            Ok(())
        });
    }
    let mut child = command.spawn()?;
    let started = Instant::now();
    let pid = child.id() as libc::pid_t;
    let reaped = Arc::new(Mutex::new(false));
    let handle = Child {
        pid,
        started,
        streams: 0,
        reaped: Arc::clone(&reaped),
    };
    // Take the pipes before anything can fail, so that an early error still leaves a
    // reaper running for the process.
    let stdout = child.stdout.take();
    let stderr = child.stderr.take();
    // The std handle is dropped without waiting: this module reaps the pid itself (wait4
    // gives the rusage that std's wait does not).
    drop(child);
    if let Err(err) = spawn_reaper(index, pid, Arc::clone(&reaped), events.clone()) {
        // Nobody would wait for it: take it down and reap it here.
        let _ = wait_exit_after_kill(pid, &reaped);
        return Err(err);
    }
    let mut handle = handle;
    // A pipe whose reader cannot start is dropped: the node then gets EPIPE/SIGPIPE on
    // output and fails visibly instead of blocking.
    if let Some(out) = stdout {
        if spawn_reader(index, Stream::Stdout, out, events.clone()).is_ok() {
            handle.streams += 1;
        }
    }
    if let Some(err) = stderr {
        if spawn_reader(index, Stream::Stderr, err, events.clone()).is_ok() {
            handle.streams += 1;
        }
    }
    Ok(handle)
}

fn wait_exit_after_kill(
    pid: libc::pid_t,
    reaped: &Mutex<bool>,
) -> io::Result<(ExitStatus, Usage, Instant)> {
    // SAFETY: the child has not been reaped (no reaper exists), so the pid is ours.
    unsafe {
        libc::kill(-pid, libc::SIGKILL);
    }
    wait_exit(pid, reaped)
}

/// Waits for the node on its own thread: first without reaping (the zombie keeps the pid
/// and group id reserved), SIGKILLs whatever else is left in its group, then reaps it with
/// `wait4` to get its exit status and peak RSS.
fn spawn_reaper(
    node: usize,
    pid: libc::pid_t,
    reaped: Arc<Mutex<bool>>,
    events: Sender<Event>,
) -> io::Result<()> {
    std::thread::Builder::new()
        .name(format!("sm-sup-wait-{node}"))
        .spawn(move || {
            let event = match wait_exit(pid, &reaped) {
                Ok((status, usage, at)) => Event::Exited {
                    node,
                    status,
                    usage,
                    at,
                },
                Err(error) => Event::WaitFailed { node, error },
            };
            let _ = events.send(event);
        })?;
    Ok(())
}

fn wait_exit(pid: libc::pid_t, reaped: &Mutex<bool>) -> io::Result<(ExitStatus, Usage, Instant)> {
    loop {
        // SAFETY: siginfo_t is plain data; waitid only writes into it.
        let mut info: libc::siginfo_t = unsafe { std::mem::zeroed() };
        // SAFETY: plain syscall on our own child.
        let rc = unsafe {
            libc::waitid(
                libc::P_PID,
                pid as libc::id_t,
                &mut info,
                libc::WEXITED | libc::WNOWAIT,
            )
        };
        if rc == 0 {
            break;
        }
        let err = io::Error::last_os_error();
        if err.kind() != io::ErrorKind::Interrupted {
            return Err(err);
        }
    }
    let at = Instant::now();
    let mut guard = lock(reaped);
    // SAFETY: the node is a zombie, so its pid and group id cannot have been reused.
    unsafe {
        libc::kill(-pid, libc::SIGKILL);
    }
    let mut status: libc::c_int = 0;
    // SAFETY: rusage is plain data that wait4 fills in.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    loop {
        // SAFETY: plain syscall on our own (zombie) child.
        let rc = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
        if rc == pid {
            break;
        }
        let err = io::Error::last_os_error();
        if err.kind() != io::ErrorKind::Interrupted {
            return Err(err);
        }
    }
    *guard = true;
    drop(guard);
    let seconds = |tv: libc::timeval| tv.tv_sec as f64 + tv.tv_usec as f64 * 1e-6;
    let usage = Usage {
        // Linux reports ru_maxrss in KiB.
        max_rss_bytes: (usage.ru_maxrss.max(0) as u64) * 1024,
        user_cpu_s: seconds(usage.ru_utime),
        sys_cpu_s: seconds(usage.ru_stime),
    };
    Ok((ExitStatus::from_raw(status), usage, at))
}
