//! Thread CPU time for the measurement executables (`phd_scale`, `lmb_scale`): the machine is
//! shared, so CPU time moves less with the load than the wall clock.

/// Thread CPU time, s.
pub fn cpu() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid timespec to write to.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}
