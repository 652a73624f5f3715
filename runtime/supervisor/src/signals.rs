//! SIGINT / SIGTERM handling for the supervisor process.
//!
//! The handler only records the signal (async-signal-safe); the supervisor loop polls it and
//! stops the graph. Handlers are process-wide: only one `run_graph` with `handle_signals` may
//! run at a time, and the previous handlers are restored when it returns.

use std::io;
use std::sync::atomic::{AtomicI32, AtomicU32, Ordering};

static LAST_SIGNAL: AtomicI32 = AtomicI32::new(0);
static SIGNAL_COUNT: AtomicU32 = AtomicU32::new(0);

extern "C" fn record_signal(signal: libc::c_int) {
    LAST_SIGNAL.store(signal, Ordering::SeqCst);
    SIGNAL_COUNT.fetch_add(1, Ordering::SeqCst);
}

const HANDLED: [libc::c_int; 2] = [libc::SIGINT, libc::SIGTERM];

/// Installed handlers; restores the previous ones on drop.
pub(crate) struct SignalGuard {
    previous: Vec<(libc::c_int, libc::sigaction)>,
    seen: u32,
}

impl SignalGuard {
    pub fn install() -> io::Result<Self> {
        LAST_SIGNAL.store(0, Ordering::SeqCst);
        SIGNAL_COUNT.store(0, Ordering::SeqCst);
        let mut guard = SignalGuard {
            previous: Vec::new(),
            seen: 0,
        };
        for signal in HANDLED {
            // SAFETY: sigaction is plain data; the handler only touches atomics.
            unsafe {
                let mut action: libc::sigaction = std::mem::zeroed();
                action.sa_sigaction = record_signal as *const () as libc::sighandler_t;
                action.sa_flags = libc::SA_RESTART;
                libc::sigemptyset(&mut action.sa_mask);
                let mut old: libc::sigaction = std::mem::zeroed();
                if libc::sigaction(signal, &action, &mut old) != 0 {
                    return Err(io::Error::last_os_error());
                }
                guard.previous.push((signal, old));
            }
        }
        Ok(guard)
    }

    /// The last signal received since the previous call, with how many arrived in total.
    pub fn poll(&mut self) -> Option<(libc::c_int, u32)> {
        let count = SIGNAL_COUNT.load(Ordering::SeqCst);
        if count == self.seen {
            return None;
        }
        self.seen = count;
        Some((LAST_SIGNAL.load(Ordering::SeqCst), count))
    }
}

impl Drop for SignalGuard {
    fn drop(&mut self) {
        for (signal, old) in self.previous.drain(..) {
            // SAFETY: restores an action previously returned by sigaction.
            unsafe {
                libc::sigaction(signal, &old, std::ptr::null_mut());
            }
        }
    }
}
