//! Run ids, the per-run iceoryx2 [`Config`], service names, QoS, and the one place where every
//! process opens every service.
//!
//! # Naming
//! A run `r` lives under the iceoryx2 prefix `rfs_<r:016x>_` (`global.prefix`, so the files of
//! two runs or two tests never collide in `/dev/shm` and `/tmp/iceoryx2`) and names its services
//! `rfs/<r:016x>/<topic>`. Each publish-subscribe service is paired with an event service of the
//! *same name* (iceoryx2 keys services by name and messaging pattern) used as its wake-up.
//!
//! # QoS (every value, and why)
//! All processes derive the QoS from [`Topic::qos`] alone, never from run-time arguments, so
//! every process asks for exactly the same service and none fails with a QoS mismatch.
//! - `max_subscribers` and `max_publishers` come from the topology table
//!   ([`crate::topology::ROUTES`]): a topic's readers (every process that may read it, a stage
//!   counted once) or writers, plus [`RESTART_SPARE`] = 2 ports of restarted processes that may
//!   coexist with their dead predecessors until those are cleaned up. A topic monitors read
//!   allows [`PROCESSES`] + [`MAX_MONITORS`] + [`RESTART_SPARE`] = 15 subscribers; the others
//!   allow no monitor (a snapshot may be megabytes; a stage's input is never held by a viewer).
//!   `done` and `snapshot` allow [`StageId::COUNT`] + [`RESTART_SPARE`] = 6 publishers.
//! - `max_nodes` = 15 everywhere: one node per process, monitors included.
//! - `history_size(1)` everywhere: a late-joining monitor (subscriber with history request 1)
//!   gets the last sample at once. Pipeline subscribers request no history, so a restarted stage
//!   never sees a stale step or input as new.
//! - `subscriber_max_buffer_size`: 3 for the lock-step topics (the tick's sample, a duplicate
//!   of it from an abandoned attempt of a tick redone after a restart, and the next tick's),
//!   2 x [`StageId::COUNT`] = 8 for `done` and `snapshot` (every stage can answer a command and a
//!   restore before the supervisor drains), 2 x [`StageId::COUNT`] for `restore` (one blob per stage,
//!   twice when a restore is repeated) and `step` (commands come in bursts after a restart:
//!   with a too small buffer the oldest command would be dropped),
//!   4 for `summary` (monitors may lag a few ticks).
//! - `subscriber_max_borrowed_samples(2)`: a reader holds the current sample and may peek at
//!   the next one.
//! - `enable_safe_overflow(true)`: a full buffer drops its oldest sample instead of blocking
//!   the publisher, so a stalled monitor can never stall the pipeline; lock-step gating keeps the
//!   pipeline's own buffers from ever filling, and tick checks catch a lost sample.
//! - Event services: `max_listeners` = `max_subscribers`, `max_notifiers` = `max_publishers`,
//!   event ids 0..=[`EVENT_MAX`]; a dropped notifier emits [`EVENT_PEER_LEFT`] and a notifier
//!   found dead emits [`EVENT_PEER_DEAD`], so a waiting reader wakes when its writer goes away.
//!   No service-level deadline: deadlines are the waiter's local policy ([`crate::Waiter`]).
//! - Bulk publishers pre-size their shared memory for `initial_max_slice_len` records (the
//!   scenario's expected size) and grow by powers of two beyond it, up to [`MAX_RECORDS`].
//!
//! [`MAX_RECORDS`]: crate::payload::MAX_RECORDS

use core::fmt::Debug;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{SystemTime, UNIX_EPOCH};

use iceoryx2::config::Config;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::service::builder::event::{EventOpenError, EventOpenOrCreateError};
use iceoryx2::service::builder::publish_subscribe::{
    Builder as PubSubBuilder, PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
use iceoryx2::service::port_factory::event::PortFactory as EventFactory;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use rfs::Mixture;

use crate::convert::{Expect, component_of, mixture_header, read_mixture_into, validate};
use crate::error::{Result, WireError};
use crate::payload::{
    AgentState, Component, Control, DoneReport, Header, MAX_RECORDS, Measurement, Record, RunInfo,
    StageId, StepCommand, TickSummary,
};

mod channel;
mod endpoints;
mod events;
mod retry;
mod run;
mod topic;

pub use channel::*;
pub use endpoints::*;
pub use events::*;
pub use retry::{CONNECT_TIMEOUT, retry_open};
pub use run::*;
pub use topic::*;

/// The iceoryx2 service flavour used by every process: inter-process, single-threaded ports.
pub type Svc = ipc::Service;

/// Processes of a run besides monitors: the supervisor and the stages.
pub const PROCESSES: usize = 1 + StageId::COUNT;
/// Monitors that may watch a run at the same time.
pub const MAX_MONITORS: usize = 8;
/// Extra ports/nodes for restarted processes whose dead predecessor is not cleaned up yet.
pub const RESTART_SPARE: usize = 2;
/// Ticks the supervisor may let the stages run ahead of what it has collected (subscriber
/// buffers are this deep; only the slots in use are ever touched).
pub const MAX_WINDOW: usize = 16;

/// Event id a publisher notifies after sending a sample.
pub const EVENT_SAMPLE: usize = 0;
/// Event id emitted when a notifier (its writer) is dropped.
pub const EVENT_PEER_LEFT: usize = 1;
/// Event id emitted when a notifier's process is found dead.
pub const EVENT_PEER_DEAD: usize = 2;
/// Event id of stage `code`'s heartbeat on the heartbeat event service: `EVENT_HEARTBEAT + code`.
pub const EVENT_HEARTBEAT: usize = 8;
/// Largest event id in use.
pub const EVENT_MAX: usize = 15;

/// Environment variable through which a supervisor hands the run id to its children.
pub const RUN_ENV: &str = "RFS_WIRE_RUN";
