//! # wire: the rfs-swarm inter-process wire over iceoryx2 0.10
//!
//! - [`payload`]: `#[repr(C)]` payload types with versioned iceoryx2 type names.
//! - [`convert`]: every conversion between `rfs` types (mixtures, agents, scans, controls,
//!   estimates) and wire records, written in place, validated on receive.
//! - [`service`]: run ids, the in-code iceoryx2 [`Config`](iceoryx2::config::Config) per run,
//!   service names, QoS and the one set of functions that opens every service.
//! - [`logs`]: iceoryx2's own messages sent through `tracing` (`RUST_LOG`).
//! - [`sync`]: blocking waits ([`Waiter`]), the start-up [`barrier`], dead nodes and clean-up.
//! - [`tick`]: the per-tick protocol: receiving one tick's sample (duplicates of a redone tick),
//!   the restore blob.
//! - [`topology`]: who writes, reads and is woken by each topic; everything else derives from it.
//! - [`ports`]: a stage's data ports opened from the topology, its typed inputs and outputs.
//! - [`stage`]: the runner of the four stage processes ([`stage::stage_main`]).
//!
//! ## A stage process
//! ```no_run
//! use std::time::Duration;
//! use wire::*;
//! # fn main() -> Result<()> {
//! let run = RunId::from_env()?.expect("RFS_WIRE_RUN is set by the supervisor");
//! let cfg = run.config()?;
//! let node = create_node(&cfg, "filter")?;
//! let ch = RunChannels::open(&node, run, OpenMode::OpenOrCreate)?;
//! let steps = ch.step.receiver(ReaderKind::Pipeline)?;
//! let done = ch.done.sender()?;
//! let out = ch.mixture.sender(1024)?; // shared memory sized for 1024 components
//! let waiter = Waiter::new()?;
//! let step_wait = waiter.attach(steps.listener(), steps.name())?;
//! let mixture = rfs::Mixture::new(6).unwrap();
//! loop {
//!     match step_wait.wait(Duration::from_secs(30))? {
//!         Wake::Ready(_) => {}
//!         Wake::TimedOut => continue,
//!         Wake::Interrupted | Wake::Terminated => break,
//!     }
//!     while let Some(cmd) = steps.try_recv()? {
//!         match check_step(steps.name(), &cmd, &Expect::any_tick(run.0))? {
//!             StepKind::Shutdown => return Ok(()),
//!             _ => {
//!                 out.publish_mixture(run, cmd.tick, 0, &mixture)?;
//!                 done.send(&DoneReport::new(run.0, cmd.tick, StageId::Filter, DoneStatus::Ok))?;
//!             }
//!         }
//!     }
//! }
//! # Ok(())
//! # }
//! ```

pub mod cleanup;
pub mod convert;
pub mod endpoint;
pub mod error;
pub mod heartbeat;
pub mod iox;
pub mod logs;
pub mod payload;
pub mod ports;
pub mod service;
pub mod signals;
pub mod stage;
pub mod sync;
pub mod tick;
pub mod topology;

#[cfg(test)]
mod ipc_tests;

pub use convert::{
    Expect, check_done, check_stamp, check_step, component_of, mixture_header, read_mixture,
    read_mixture_into, read_mixture_strict, validate,
};
pub use error::{Result, WireError};
pub use payload::*;
pub use service::*;
pub use sync::*;

pub use logs::iceoryx_logs_to_tracing;
