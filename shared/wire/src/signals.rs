//! Which stop signal arrived: only SIGINT and SIGTERM stop a process of a run.
//!
//! iceoryx2 installs a handler for every non-fatal signal (SIGCONT, SIGUSR1, ...), so any of
//! them interrupts a wait with `Interrupt`; and its "last signal" is a single slot that a later
//! signal overwrites. [`install`] records the first SIGINT or SIGTERM in a flag of our own
//! (chained after iceoryx2's handler by signal-hook), and waits ask [`stop_signal`]: an interrupt
//! without a stop signal (Ctrl-Z then `fg`, a debugger, a process manager's SIGCONT) is ignored.

use std::sync::Once;
use std::sync::atomic::{AtomicI32, Ordering};

static STOP: AtomicI32 = AtomicI32::new(0);
static INSTALL: Once = Once::new();

/// A signal that stops a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopSignal {
    /// SIGINT (Ctrl-C).
    Interrupt,
    /// SIGTERM.
    Terminate,
}

impl StopSignal {
    /// `SIGINT` or `SIGTERM`.
    pub fn name(self) -> &'static str {
        match self {
            StopSignal::Interrupt => "SIGINT",
            StopSignal::Terminate => "SIGTERM",
        }
    }

    /// The conventional exit status of a process stopped by this signal (128 + its number).
    pub fn exit_code(self) -> u8 {
        match self {
            StopSignal::Interrupt => 128 + libc::SIGINT as u8,
            StopSignal::Terminate => 128 + libc::SIGTERM as u8,
        }
    }
}

/// Installs the SIGINT/SIGTERM recorder once per process (after iceoryx2's own handlers, which
/// would otherwise replace it). Called by every waiter and node constructor; cheap to repeat.
pub fn install() {
    INSTALL.call_once(|| {
        // Initialise iceoryx2's handler table first: it sets its handlers on first use.
        let _ = iceoryx2_bb_posix::signal::SignalHandler::last_signal();
        for sig in [libc::SIGINT, libc::SIGTERM] {
            // SAFETY: the action is one atomic compare-exchange, which is async-signal-safe.
            let r = unsafe {
                signal_hook::low_level::register(sig, move || {
                    let _ = STOP.compare_exchange(0, sig, Ordering::SeqCst, Ordering::SeqCst);
                })
            };
            if let Err(e) = r {
                tracing::warn!("cannot install the handler of signal {sig}: {e}");
            }
        }
    });
}

/// The first SIGINT or SIGTERM this process received, if any.
pub fn stop_signal() -> Option<StopSignal> {
    match STOP.load(Ordering::SeqCst) {
        libc::SIGINT => Some(StopSignal::Interrupt),
        libc::SIGTERM => Some(StopSignal::Terminate),
        _ => None,
    }
}
