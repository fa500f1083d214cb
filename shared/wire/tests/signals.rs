//! Stop signals against other interrupts (its own test binary: it raises signals in its process).

use wire::signals::{StopSignal, install, stop_signal};

#[test]
fn sigcont_is_not_a_stop_and_the_first_stop_signal_is_reported() {
    install();
    // SAFETY: raising signals in our own process; SIGCONT's default action is to continue, and
    // SIGINT/SIGTERM only set the recorder's flag once it is installed.
    unsafe { libc::raise(libc::SIGCONT) };
    assert_eq!(stop_signal(), None);
    unsafe { libc::raise(libc::SIGTERM) };
    assert_eq!(stop_signal(), Some(StopSignal::Terminate));
    unsafe { libc::raise(libc::SIGINT) };
    assert_eq!(stop_signal(), Some(StopSignal::Terminate));
    assert_eq!(StopSignal::Terminate.exit_code(), 143);
    assert_eq!(StopSignal::Interrupt.exit_code(), 130);
}
