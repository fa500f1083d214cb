//! The pipeline: four stage processes over iceoryx2, stepped by the supervisor. One test binary
//! (each binary links iceoryx2 and the workspace again): a module per concern, run one with
//! `cargo test --workspace --release --test pipeline -- MODULE::` (`--workspace`, not
//! `-p rfs-tests`, which would build the dependencies again with other features).
//! - attach: stages started by hand (`--attach`);
//! - capacity: buffers sized from the scenario, an over-capacity scenario refused up front;
//! - digest: a pipeline run has the in-process digest;
//! - faults: killed, stalled and hung stages recover with the same digest;
//! - monitor: monitors attach to a running pipeline;
//! - not_retried: a failure a restart would repeat is reported once, not retried (exit 3);
//! - signals: signals that are not a stop (SIGCONT after SIGSTOP) change nothing;
//! - soak: thousands of ticks lose or repeat no tick (the long soak is opt-in);
//! - stage_alone: a stage started with no supervisor;
//! - threads: the digest does not depend on `RAYON_NUM_THREADS`.

mod attach;
mod capacity;
mod digest;
mod faults;
mod monitor;
mod not_retried;
mod signals;
mod soak;
mod stage_alone;
mod threads;
