//! Opening a run's services from a stage, which may start before the supervisor creates them.

use std::time::{Duration, Instant};

use crate::error::{Result, WireError};

/// How long a stage retries opening the run's services (the supervisor creates them).
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(30);

/// Retries `f` while the service does not exist yet (the supervisor may start after a stage
/// started by hand).
pub fn retry_open<T>(what: &str, mut f: impl FnMut() -> Result<T>) -> Result<T> {
    let start = Instant::now();
    let mut said = false;
    loop {
        if let Some(s) = crate::signals::stop_signal() {
            return Err(WireError::Interrupted {
                what: format!("{what}: {} while waiting for the supervisor", s.name()),
            });
        }
        match f() {
            Ok(v) => return Ok(v),
            Err(WireError::Missing { service }) if start.elapsed() < CONNECT_TIMEOUT => {
                if !said {
                    said = true;
                    tracing::warn!(
                        "{what}: waiting up to {} s for service {service}: is the supervisor of this run running?",
                        CONNECT_TIMEOUT.as_secs()
                    );
                }
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(WireError::Missing { service }) => {
                return Err(WireError::Timeout {
                    what: format!("{what}: service {service} (is the supervisor running?)"),
                    waited: start.elapsed(),
                });
            }
            Err(e) => return Err(e),
        }
    }
}
