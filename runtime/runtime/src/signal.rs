//! SIGTERM/SIGINT turn into a flag that every blocking wait of the runtime checks, so a
//! stage returns promptly (the supervisor allows 1.5 s before SIGKILL) and still writes its
//! stats; a send after the request returns `Stopped` too, so a stage that never waits stops.

use std::sync::atomic::{AtomicBool, Ordering};

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_sig: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
}

/// Installs the handler for SIGTERM and SIGINT (idempotent).
pub fn install_stop_handler() {
    for sig in [libc::SIGTERM, libc::SIGINT] {
        // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
        unsafe {
            let mut action: libc::sigaction = std::mem::zeroed();
            action.sa_sigaction = on_signal as *const () as usize;
            libc::sigemptyset(&mut action.sa_mask);
            action.sa_flags = libc::SA_RESTART;
            libc::sigaction(sig, &action, std::ptr::null_mut());
        }
    }
}

/// True once SIGTERM or SIGINT arrived (or [`request_stop`] was called).
pub fn stop_requested() -> bool {
    STOP.load(Ordering::SeqCst)
}

/// Asks every wait in this process to return [`crate::TransportError::Stopped`].
pub fn request_stop() {
    STOP.store(true, Ordering::SeqCst);
}
