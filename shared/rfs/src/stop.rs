//! Stopping a long computation from outside: the solvers and the long loops of a tick ask
//! [`requested`] as they go (a relaxed atomic load and, once a process installed one, a call of
//! its check), and give up with [`RfsError::Stopped`] when it says so. `rfs` does no IPC and
//! installs no signal handler: the binary that does (the supervisor, a stage) installs its check
//! with [`set_check`], e.g. "a SIGINT or SIGTERM arrived", so a signal ends a tick of any length
//! within milliseconds.

use crate::error::{Result, RfsError};
use std::sync::OnceLock;
use std::sync::atomic::{AtomicBool, Ordering};

static CHECK: OnceLock<fn() -> bool> = OnceLock::new();
static STOPPED: AtomicBool = AtomicBool::new(false);

/// Installs the process's stop check (the first call wins).
pub fn set_check(check: fn() -> bool) {
    let _ = CHECK.set(check);
}

/// Whether the process was asked to stop (sticky once true).
pub fn requested() -> bool {
    if STOPPED.load(Ordering::Relaxed) {
        return true;
    }
    let now = CHECK.get().is_some_and(|c| c());
    if now {
        STOPPED.store(true, Ordering::Relaxed);
    }
    now
}

/// Forgets a stop that was handled, for a host that goes on after it (the Python package, after
/// a Ctrl-C ended one call): later calls run again until the check says stop.
pub fn reset() {
    STOPPED.store(false, Ordering::Relaxed);
}

/// `Err(RfsError::Stopped)` naming `what` when a stop was requested.
pub fn check(what: &str) -> Result<()> {
    if requested() {
        Err(RfsError::Stopped { what: what.into() })
    } else {
        Ok(())
    }
}
