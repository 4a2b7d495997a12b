//! SIGINT / SIGTERM as a stop flag, so that the nodes leave their loops, finish what they were
//! writing and drop their DDS entities (which tells peers they left) instead of dying mid-step.

use std::sync::atomic::{AtomicBool, Ordering};

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_signal: libc::c_int) {
    // Only an atomic store: async-signal-safe.
    STOP.store(true, Ordering::SeqCst);
}

/// Installs the handlers (idempotent) and returns the flag they set.
///
/// # Errors
/// `sigaction` failed (the message names the signal).
pub fn install() -> Result<&'static AtomicBool, String> {
    for (signal, name) in [(libc::SIGINT, "SIGINT"), (libc::SIGTERM, "SIGTERM")] {
        // SAFETY: a zeroed sigaction is a valid "no flags, empty mask" value; the handler only
        // performs an atomic store, which is async-signal-safe.
        let installed = unsafe {
            let mut action: libc::sigaction = std::mem::zeroed();
            action.sa_sigaction = on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
            libc::sigemptyset(&mut action.sa_mask);
            libc::sigaction(signal, &action, std::ptr::null_mut()) == 0
        };
        if !installed {
            return Err(format!(
                "installing the {name} handler: {}",
                std::io::Error::last_os_error()
            ));
        }
    }
    Ok(&STOP)
}

/// Whether a stop was requested (by a signal or [`request_stop`]).
pub fn stop_requested() -> bool {
    STOP.load(Ordering::SeqCst)
}

/// Requests a stop as a signal would.
pub fn request_stop() {
    STOP.store(true, Ordering::SeqCst);
}
