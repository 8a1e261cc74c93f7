//! SIGINT and SIGTERM during `ooze run`: the handler only sets a flag (and keeps the
//! signal's number); the run sees it through [`ooze_pipeline::Progress::cancelled`] at the
//! next step boundary, writes a checkpoint and `run.json` (status `interrupted`) and
//! returns, and `ooze` exits with 128 + the signal's number (130, 143). A second signal
//! exits at once (whole files stay whole: every file is written atomically; `--resume`
//! removes stale temp files). SIGKILL cannot be caught: such a run's run.json stays
//! `running`, and `--resume` records it as interrupted.

use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};

/// Set by the handler.
pub(crate) static CANCEL: AtomicBool = AtomicBool::new(false);
/// The signal caught first (0: none).
static SIGNAL: AtomicI32 = AtomicI32::new(0);

#[cfg(unix)]
extern "C" fn handle(sig: libc::c_int) {
    // Only async-signal-safe work here: atomics and _exit.
    if CANCEL.swap(true, Ordering::SeqCst) {
        unsafe { libc::_exit(128 + sig) };
    }
    SIGNAL.store(sig, Ordering::SeqCst);
}

/// Installs the handler for SIGINT and SIGTERM (SA_RESTART: system calls in progress are
/// resumed, so a write is never cut by the signal).
pub(crate) fn install() {
    #[cfg(unix)]
    unsafe {
        let mut action: libc::sigaction = std::mem::zeroed();
        action.sa_sigaction = handle as extern "C" fn(libc::c_int) as libc::sighandler_t;
        action.sa_flags = libc::SA_RESTART;
        libc::sigemptyset(&mut action.sa_mask);
        for sig in [libc::SIGINT, libc::SIGTERM] {
            libc::sigaction(sig, &action, std::ptr::null_mut());
        }
    }
}

/// The signal caught, by name and exit code (128 + its number), if one was.
pub(crate) fn caught() -> Option<(&'static str, u8)> {
    let sig = SIGNAL.load(Ordering::SeqCst);
    #[cfg(unix)]
    let name = match sig {
        libc::SIGINT => "SIGINT",
        libc::SIGTERM => "SIGTERM",
        _ => "a signal",
    };
    #[cfg(not(unix))]
    let name = "a signal";
    (sig != 0).then(|| (name, (128 + sig) as u8))
}
