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
//!   `done` and `snapshot` allow [`STAGES`] + [`RESTART_SPARE`] = 6 publishers.
//! - `max_nodes` = 15 everywhere: one node per process, monitors included.
//! - `history_size(1)` everywhere: a late-joining monitor (subscriber with history request 1)
//!   gets the last sample at once. Pipeline subscribers request no history, so a restarted stage
//!   never sees a stale step or input as new.
//! - `subscriber_max_buffer_size`: 3 for the lock-step topics (the tick's sample, a duplicate
//!   of it from an abandoned attempt of a tick redone after a restart, and the next tick's),
//!   2 x [`STAGES`] = 8 for `done` and `snapshot` (every stage can answer a command and a
//!   restore before the supervisor drains), 2 x [`STAGES`] for `restore` (one blob per stage,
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
    StepCommand, TickSummary,
};

/// The iceoryx2 service flavour used by every process: inter-process, single-threaded ports.
pub type Svc = ipc::Service;

/// Number of pipeline stages (plant, sensor, filter, controller).
pub const STAGES: usize = 4;
/// Processes of a run besides monitors: the supervisor and the stages.
pub const PROCESSES: usize = 1 + STAGES;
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

/// A run id: names the iceoryx2 prefix and the services of one run (or one test).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct RunId(pub u64);

impl RunId {
    /// A fresh id, unique across processes and calls (process id, clock, counter, mixed).
    pub fn unique() -> Self {
        static COUNTER: AtomicU64 = AtomicU64::new(0);
        let nanos = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.as_nanos() as u64)
            .unwrap_or(0);
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let mut z = nanos ^ (u64::from(std::process::id()) << 40) ^ n.wrapping_mul(0x9e37_79b9);
        // splitmix64 finaliser
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        Self(z ^ (z >> 31))
    }

    /// Parses the 16-hex-digit form written by [`RunId::env_value`].
    pub fn parse(s: &str) -> Result<Self> {
        u64::from_str_radix(s.trim(), 16)
            .map(Self)
            .map_err(|e| WireError::Name {
                name: s.into(),
                problem: format!("not a hexadecimal run id: {e}"),
            })
    }

    /// The run id handed down in [`RUN_ENV`], `None` when the variable is not set.
    pub fn from_env() -> Result<Option<Self>> {
        match std::env::var(RUN_ENV) {
            Ok(v) => Self::parse(&v).map(Some),
            Err(std::env::VarError::NotPresent) => Ok(None),
            Err(e) => Err(WireError::Name {
                name: RUN_ENV.into(),
                problem: e.to_string(),
            }),
        }
    }

    /// The value to put into [`RUN_ENV`] for a child process.
    pub fn env_value(&self) -> String {
        format!("{:016x}", self.0)
    }

    /// The iceoryx2 `global.prefix` of the run: `rfs_<id>_`.
    pub fn prefix(&self) -> String {
        format!("rfs_{:016x}_", self.0)
    }

    /// The service name of `topic` in this run: `rfs/<id>/<topic>`.
    pub fn service_name(&self, topic: Topic) -> String {
        format!("rfs/{:016x}/{}", self.0, topic.name())
    }

    /// The iceoryx2 configuration of the run, built in code: defaults plus the run's prefix.
    /// No config file is read (iceoryx2 would look in `./config/iceoryx2.toml` first, which is
    /// this project's scenario folder).
    pub fn config(&self) -> Result<Config> {
        let mut cfg = Config::default();
        cfg.global.prefix =
            FileName::new(self.prefix().as_bytes()).map_err(|e| WireError::Config {
                problem: format!("prefix {:?}: {e:?}", self.prefix()),
            })?;
        Ok(cfg)
    }
}

/// Creates this process's node for the run, named `name` (e.g. "supervisor", "filter"; the
/// name is what [`crate::list_nodes`] reports). SIGINT/SIGTERM are caught and surface as
/// [`crate::Wake::Interrupted`]/[`crate::Wake::Terminated`] from waits.
pub fn create_node(cfg: &Config, name: &str) -> Result<Node<Svc>> {
    crate::signals::install();
    let node_name = NodeName::new(name).map_err(|e| WireError::Name {
        name: name.into(),
        problem: format!("{e:?}"),
    })?;
    NodeBuilder::new()
        .name(&node_name)
        .config(cfg)
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<Svc>()
        .map_err(|e| WireError::Node {
            node: name.into(),
            problem: format!("{e:?}"),
        })
}

/// The topics of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Topic {
    /// supervisor -> stages: [`StepCommand`].
    Step,
    /// stages -> supervisor: [`DoneReport`].
    Done,
    /// plant -> sensor, supervisor: `[AgentState]`.
    Truth,
    /// sensor -> filter: `[Measurement]`.
    Scan,
    /// filter -> controller: `[Component]`.
    Mixture,
    /// controller -> plant: `[Control]`.
    Controls,
    /// supervisor -> monitors: [`TickSummary`].
    Summary,
    /// filter -> supervisor, monitors: the extracted estimates as `[AgentState]` (id = index).
    Estimates,
    /// supervisor -> monitors: the desired target points of the tick as `[Measurement]`.
    Targets,
    /// stages -> supervisor: a stage's state after a tick as bytes (`Header::flags` = stage code,
    /// `Header::tick` = the next tick the state is ready for).
    Snapshot,
    /// supervisor -> stages: a state to restore as bytes (`Header::flags` = stage code).
    Restore,
    /// supervisor -> monitors: [`RunInfo`], once per run.
    Info,
}

/// Quality of service of a topic's publish-subscribe and event services.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// Publishers (and notifiers) at most.
    pub max_publishers: usize,
    /// Subscribers (and listeners) at most.
    pub max_subscribers: usize,
    /// Nodes that may open the service at the same time.
    pub max_nodes: usize,
    /// Samples a subscriber buffers.
    pub buffer: usize,
    /// Samples kept for late joiners.
    pub history: usize,
    /// Samples a subscriber may hold at once.
    pub borrowed: usize,
}

impl Topic {
    /// Every topic, in pipeline order.
    pub const ALL: [Topic; 12] = [
        Topic::Step,
        Topic::Done,
        Topic::Truth,
        Topic::Scan,
        Topic::Mixture,
        Topic::Controls,
        Topic::Summary,
        Topic::Estimates,
        Topic::Targets,
        Topic::Snapshot,
        Topic::Restore,
        Topic::Info,
    ];

    /// The last segment of the service name.
    pub fn name(self) -> &'static str {
        match self {
            Topic::Step => "step",
            Topic::Done => "done",
            Topic::Truth => "truth",
            Topic::Scan => "scan",
            Topic::Mixture => "mixture",
            Topic::Controls => "controls",
            Topic::Summary => "summary",
            Topic::Estimates => "estimates",
            Topic::Targets => "targets",
            Topic::Snapshot => "snapshot",
            Topic::Restore => "restore",
            Topic::Info => "info",
        }
    }

    /// The QoS of the topic (see the module documentation for the reasons). The reader and writer
    /// limits come from the topology ([`crate::topology`]).
    pub const fn qos(self) -> Qos {
        let subs = PROCESSES + MAX_MONITORS + RESTART_SPARE;
        // A window of ticks in flight: a tick's outputs, done reports and snapshots wait in the
        // supervisor's buffers until it collects them; a leftover of an abandoned attempt and
        // the truth announced for the next tick come on top.
        let buffer = match self {
            Topic::Done | Topic::Snapshot => STAGES * (MAX_WINDOW + 2),
            Topic::Summary => 4,
            Topic::Restore => 2 * STAGES,
            // A window of steps, and bursts after a restart (restore, then step).
            Topic::Step => MAX_WINDOW + 2 * STAGES,
            Topic::Targets | Topic::Info => 3,
            _ => MAX_WINDOW + 4,
        };
        Qos {
            max_publishers: crate::topology::max_writers(self),
            max_subscribers: crate::topology::max_readers(self),
            max_nodes: subs,
            buffer,
            history: 1,
            borrowed: 2,
        }
    }
}

/// Whether a process may create a missing service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OpenMode {
    /// Open the service, creating it if it does not exist (supervisor, stages).
    OpenOrCreate,
    /// Only open an existing service (monitors: never create a ghost run).
    OpenOnly,
}

/// A topic's publish-subscribe service and its paired event service.
pub struct Channel<P: Debug + IceoryxSend + ?Sized + 'static, H: Debug + ZeroCopySend + 'static> {
    topic: Topic,
    name: String,
    pubsub: PubSubFactory<Svc, P, H>,
    event: EventFactory<Svc>,
}

/// Subscriber and listener counts of a channel, as its dynamic configuration shows them now.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counts {
    /// Publishers connected.
    pub publishers: usize,
    /// Subscribers connected.
    pub subscribers: usize,
    /// Notifiers connected.
    pub notifiers: usize,
    /// Listeners connected.
    pub listeners: usize,
}

/// Anything whose connected ports can be counted: what the start-up barrier watches.
pub trait Counted {
    /// The service name.
    fn service(&self) -> &str;
    /// The current counts.
    fn counts(&self) -> Counts;
}

impl<P: Debug + IceoryxSend + ?Sized, H: Debug + ZeroCopySend> Counted for Channel<P, H> {
    fn service(&self) -> &str {
        &self.name
    }
    fn counts(&self) -> Counts {
        let ps = self.pubsub.dynamic_config();
        let ev = self.event.dynamic_config();
        Counts {
            publishers: ps.number_of_publishers(),
            subscribers: ps.number_of_subscribers(),
            notifiers: ev.number_of_notifiers(),
            listeners: ev.number_of_listeners(),
        }
    }
}

/// Subscriber flavour: pipeline readers never get history, monitors get the last sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReaderKind {
    /// A stage or the supervisor: no history (a restart never sees stale input as new).
    Pipeline,
    /// A late-joining monitor: the last sample on connection.
    Monitor,
}

impl<P: Debug + IceoryxSend + ?Sized, H: Debug + ZeroCopySend> Channel<P, H> {
    /// The service name (`rfs/<run>/<topic>`).
    pub fn name(&self) -> &str {
        &self.name
    }
    /// The topic.
    pub fn topic(&self) -> Topic {
        self.topic
    }
    /// The underlying iceoryx2 publish-subscribe factory (for anything this crate lacks).
    pub fn pubsub(&self) -> &PubSubFactory<Svc, P, H> {
        &self.pubsub
    }
    /// The underlying iceoryx2 event factory.
    pub fn event(&self) -> &EventFactory<Svc> {
        &self.event
    }

    fn notifier(&self) -> Result<Notifier<Svc>> {
        self.event
            .notifier_builder()
            .default_event_id(EventId::new(EVENT_SAMPLE))
            .create()
            .map_err(|e| port_error(&self.name, "notifier", e))
    }

    /// A subscriber and its wake-up listener.
    pub fn receiver(&self, kind: ReaderKind) -> Result<Receiver<P, H>> {
        let reader = self.reader(kind)?;
        let listener = self.listener()?;
        Ok(Receiver { reader, listener })
    }

    /// A wake-up listener alone (its subscriber made by [`Channel::reader`]).
    pub fn listener(&self) -> Result<Listener<Svc>> {
        self.event
            .listener_builder()
            .create()
            .map_err(|e| port_error(&self.name, "listener", e))
    }

    /// A subscriber without a wake-up listener.
    pub fn reader(&self, kind: ReaderKind) -> Result<Reader<P, H>> {
        let q = self.topic.qos();
        let history = match kind {
            ReaderKind::Pipeline => 0,
            ReaderKind::Monitor => q.history,
        };
        let subscriber = self
            .pubsub
            .subscriber_builder()
            .buffer_size(q.buffer)
            .history_request(history)
            .create()
            .map_err(|e| port_error(&self.name, "subscriber", e))?;
        Ok(Reader {
            name: self.name.clone(),
            subscriber,
        })
    }
}

impl<M: Debug + ZeroCopySend + Copy> Channel<M, ()> {
    /// A publisher and its notifier for a fixed-size topic.
    pub fn sender(&self) -> Result<Sender<M, ()>> {
        let publisher = self
            .pubsub
            .publisher_builder()
            .create()
            .map_err(|e| port_error(&self.name, "publisher", e))?;
        Ok(Sender {
            name: self.name.clone(),
            publisher,
            notifier: self.notifier()?,
            capacity: MAX_RECORDS,
        })
    }
}

impl<E: Record> Channel<[E], Header> {
    /// A publisher and its notifier for a bulk topic, with shared memory pre-sized for
    /// `initial_len` records per sample and power-of-two growth beyond it.
    pub fn sender(&self, initial_len: usize) -> Result<Sender<[E], Header>> {
        let publisher = self
            .pubsub
            .publisher_builder()
            .initial_max_slice_len(initial_len.clamp(1, MAX_RECORDS))
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(|e| port_error(&self.name, "publisher", e))?;
        Ok(Sender {
            name: self.name.clone(),
            publisher,
            notifier: self.notifier()?,
            capacity: MAX_RECORDS,
        })
    }
}

fn port_error(service: &str, port: &'static str, e: impl Debug) -> WireError {
    WireError::Port {
        service: service.into(),
        port,
        problem: format!("{e:?}"),
    }
}

fn transfer_error(service: &str, op: &'static str, e: impl Debug) -> WireError {
    WireError::Transfer {
        service: service.into(),
        op,
        problem: format!("{e:?}"),
    }
}

/// The heartbeat event service of a run: every stage process notifies
/// [`EVENT_HEARTBEAT`]` + stage code` about every 100 ms from a thread of its own, so the
/// supervisor sees a stopped or frozen process (no heartbeat) apart from a slow tick.
pub struct Heartbeat {
    name: String,
    event: EventFactory<Svc>,
}

impl Heartbeat {
    /// The service name (`rfs/<run>/heartbeat`).
    pub fn name(&self) -> &str {
        &self.name
    }
    /// A notifier for the heartbeats of `stage`.
    pub fn notifier(&self, stage: crate::payload::StageId) -> Result<Notifier<Svc>> {
        self.event
            .notifier_builder()
            .default_event_id(EventId::new(EVENT_HEARTBEAT + stage as usize))
            .create()
            .map_err(|e| port_error(&self.name, "notifier", e))
    }
    /// A listener for every stage's heartbeats.
    pub fn listener(&self) -> Result<Listener<Svc>> {
        self.event
            .listener_builder()
            .create()
            .map_err(|e| port_error(&self.name, "listener", e))
    }
    /// Listeners and notifiers connected now.
    pub fn counts(&self) -> Counts {
        let ev = self.event.dynamic_config();
        Counts {
            notifiers: ev.number_of_notifiers(),
            listeners: ev.number_of_listeners(),
            ..Counts::default()
        }
    }
}

impl Counted for Heartbeat {
    fn service(&self) -> &str {
        &self.name
    }
    fn counts(&self) -> Counts {
        Heartbeat::counts(self)
    }
}

/// A stage's doorbell: the event service `rfs/<run>/wake/<stage>` the supervisor rings to wake
/// that stage alone. Step commands go to every stage's queue on the step topic, but a tick rings
/// at most its first stage, whose input is out already (the other stages wake on their inputs);
/// restore and shutdown ring every stage.
pub struct Doorbell {
    name: String,
    event: EventFactory<Svc>,
}

impl Doorbell {
    /// The service name.
    pub fn name(&self) -> &str {
        &self.name
    }
    /// A notifier (the supervisor).
    pub fn notifier(&self) -> Result<Notifier<Svc>> {
        self.event
            .notifier_builder()
            .default_event_id(EventId::new(EVENT_SAMPLE))
            .create()
            .map_err(|e| port_error(&self.name, "notifier", e))
    }
    /// A listener (the stage).
    pub fn listener(&self) -> Result<Listener<Svc>> {
        self.event
            .listener_builder()
            .create()
            .map_err(|e| port_error(&self.name, "listener", e))
    }
}

impl Counted for Doorbell {
    fn service(&self) -> &str {
        &self.name
    }
    fn counts(&self) -> Counts {
        let ev = self.event.dynamic_config();
        Counts {
            notifiers: ev.number_of_notifiers(),
            listeners: ev.number_of_listeners(),
            ..Counts::default()
        }
    }
}

/// Opens (or creates) the doorbell of `stage`.
pub fn open_doorbell(
    node: &Node<Svc>,
    run: RunId,
    stage: crate::payload::StageId,
    mode: OpenMode,
) -> Result<Doorbell> {
    let name = format!("rfs/{:016x}/wake/{}", run.0, stage.name());
    let sname = service_name(&name)?;
    let q = Topic::Step.qos();
    let event = open_event(node, &sname, &name, &q, mode)?;
    Ok(Doorbell { name, event })
}

/// Opens (or creates) the heartbeat event service of a run.
pub fn open_heartbeat(node: &Node<Svc>, run: RunId, mode: OpenMode) -> Result<Heartbeat> {
    let name = format!("rfs/{:016x}/heartbeat", run.0);
    let sname = service_name(&name)?;
    // One notifier per stage (plus spares for restarts): the done topic's QoS.
    let q = Topic::Done.qos();
    let event = open_event(node, &sname, &name, &q, mode)?;
    Ok(Heartbeat { name, event })
}

/// The writing end of a channel: publisher plus notifier.
pub struct Sender<P: Debug + IceoryxSend + ?Sized + 'static, H: Debug + ZeroCopySend + 'static> {
    name: String,
    publisher: Publisher<Svc, P, H>,
    notifier: Notifier<Svc>,
    /// Records one sample may carry (bulk topics; [`MAX_RECORDS`] unless sized).
    capacity: usize,
}

impl<P: Debug + IceoryxSend + ?Sized, H: Debug + ZeroCopySend> Sender<P, H> {
    /// The service name.
    pub fn name(&self) -> &str {
        &self.name
    }
    /// Wakes the readers without sending (the sample was sent through [`Sender::publisher`]).
    pub fn notify(&self) -> Result<()> {
        self.notifier
            .notify()
            .map(|_| ())
            .map_err(|e| transfer_error(&self.name, "notify", e))
    }
    /// Connects to subscribers that appeared since the last send, delivering history to late
    /// joiners now rather than on the next send.
    pub fn update_connections(&self) -> Result<()> {
        use iceoryx2::port::update_connections::UpdateConnections;
        self.publisher
            .update_connections()
            .map_err(|e| transfer_error(&self.name, "update connections", e))
    }
    /// The underlying iceoryx2 publisher.
    pub fn publisher(&self) -> &Publisher<Svc, P, H> {
        &self.publisher
    }
}

impl<M: Debug + ZeroCopySend + Copy> Sender<M, ()> {
    /// Sends `msg` (small: written straight into the loaned sample) and wakes the readers.
    /// Returns the number of subscribers reached.
    pub fn send(&self, msg: &M) -> Result<usize> {
        let sample = self
            .publisher
            .loan_uninit()
            .map_err(|e| transfer_error(&self.name, "loan", e))?;
        let n = sample
            .write_payload(*msg)
            .send()
            .map_err(|e| transfer_error(&self.name, "send", e))?;
        self.notify()?;
        Ok(n)
    }
}

impl<M: Debug + ZeroCopySend + Copy> Sender<M, ()> {
    /// Sends `msg` without waking anyone: for messages a reader collects after another wake-up
    /// (see the per-tick protocol in the supervisor's pipeline).
    pub fn send_quiet(&self, msg: &M) -> Result<usize> {
        let sample = self
            .publisher
            .loan_uninit()
            .map_err(|e| transfer_error(&self.name, "loan", e))?;
        sample
            .write_payload(*msg)
            .send()
            .map_err(|e| transfer_error(&self.name, "send", e))
    }
}

impl<E: Record> Sender<[E], Header> {
    /// This sender with room for `records` records a sample (the scenario's bound, from
    /// [`rfs::stages::Capacity`]); a larger sample is refused with
    /// [`WireError::CountOverCapacity`] naming the topic.
    pub fn with_capacity(mut self, records: usize) -> Self {
        self.capacity = records.clamp(1, MAX_RECORDS);
        self
    }

    /// Publishes `header.count` records written in place: `fill(i)` yields record `i`, which
    /// goes straight into the loaned shared memory. Wakes the readers. Returns the number of
    /// subscribers reached.
    pub fn publish(&self, header: Header, fill: impl FnMut(usize) -> E) -> Result<usize> {
        let reached = self.publish_quiet(header, fill)?;
        self.notify()?;
        Ok(reached)
    }

    /// [`Sender::publish`] without waking the readers: a stage publishes its outputs quietly and
    /// wakes the next stage with [`Sender::notify`] only after its snapshot and done report are
    /// out, so whoever is woken finds everything causally earlier already in place.
    pub fn publish_quiet(&self, header: Header, fill: impl FnMut(usize) -> E) -> Result<usize> {
        let n = header.count as usize;
        if n > self.capacity {
            return Err(WireError::CountOverCapacity {
                topic: self.name.clone(),
                count: n as u64,
                capacity: self.capacity as u64,
            });
        }
        let mut sample = self
            .publisher
            .loan_slice_uninit(n)
            .map_err(|e| transfer_error(&self.name, "loan", e))?;
        *sample.user_header_mut() = header;
        sample
            .write_from_fn(fill)
            .send()
            .map_err(|e| transfer_error(&self.name, "send", e))
    }

    /// Publishes a slice of records (copying them into the loaned sample).
    pub fn publish_slice(&self, mut header: Header, records: &[E]) -> Result<usize> {
        header.count = u32::try_from(records.len()).unwrap_or(u32::MAX);
        self.publish(header, |i| records[i])
    }

    /// [`Sender::publish_slice`] without waking the readers (see [`Sender::publish_quiet`]).
    pub fn publish_slice_quiet(&self, mut header: Header, records: &[E]) -> Result<usize> {
        header.count = u32::try_from(records.len()).unwrap_or(u32::MAX);
        self.publish_quiet(header, |i| records[i])
    }
}

impl Sender<[Component], Header> {
    /// Publishes `m` for `tick`, every component written in place into shared memory.
    pub fn publish_mixture(&self, run: RunId, tick: u64, flags: u32, m: &Mixture) -> Result<usize> {
        let reached = self.publish_mixture_quiet(run, tick, flags, m)?;
        self.notify()?;
        Ok(reached)
    }

    /// [`Sender::publish_mixture`] without waking the readers (see [`Sender::publish_quiet`]).
    pub fn publish_mixture_quiet(
        &self,
        run: RunId,
        tick: u64,
        flags: u32,
        m: &Mixture,
    ) -> Result<usize> {
        let mut h = mixture_header(m, run.0, tick);
        h.flags = flags;
        self.publish_quiet(h, |i| component_of(m, i))
    }
}

/// The reading end of a channel without a wake-up: a subscriber alone. For readers that
/// collect a topic after something else woke them (the supervisor reads a tick's outputs after
/// every done report arrived), so no notification has to be drained.
pub struct Reader<P: Debug + IceoryxSend + ?Sized + 'static, H: Debug + ZeroCopySend + 'static> {
    name: String,
    subscriber: Subscriber<Svc, P, H>,
}

/// The reading end of a channel: subscriber plus wake-up listener. Dereferences to its
/// [`Reader`] for receiving.
pub struct Receiver<P: Debug + IceoryxSend + ?Sized + 'static, H: Debug + ZeroCopySend + 'static> {
    reader: Reader<P, H>,
    listener: Listener<Svc>,
}

impl<P: Debug + IceoryxSend + ?Sized, H: Debug + ZeroCopySend> core::ops::Deref for Receiver<P, H> {
    type Target = Reader<P, H>;
    fn deref(&self) -> &Reader<P, H> {
        &self.reader
    }
}

impl<P: Debug + IceoryxSend + ?Sized, H: Debug + ZeroCopySend> Receiver<P, H> {
    /// The wake-up listener (attach it to a [`crate::Waiter`]).
    pub fn listener(&self) -> &Listener<Svc> {
        &self.listener
    }
    /// The subscriber part.
    pub fn reader(&self) -> &Reader<P, H> {
        &self.reader
    }
}

impl<P: Debug + IceoryxSend + ?Sized, H: Debug + ZeroCopySend> Reader<P, H> {
    /// The service name.
    pub fn name(&self) -> &str {
        &self.name
    }
    /// The underlying iceoryx2 subscriber.
    pub fn subscriber(&self) -> &Subscriber<Svc, P, H> {
        &self.subscriber
    }
    /// True when samples are waiting.
    pub fn has_samples(&self) -> Result<bool> {
        self.subscriber
            .has_samples()
            .map_err(|e| transfer_error(&self.name, "receive", e))
    }
}

impl<M: Debug + ZeroCopySend + Copy> Reader<M, ()> {
    /// The next message, copied out (fixed-size topics are small), or `None`.
    pub fn try_recv(&self) -> Result<Option<M>> {
        match self.subscriber.receive() {
            Ok(Some(s)) => Ok(Some(*s.payload())),
            Ok(None) => Ok(None),
            Err(e) => Err(transfer_error(&self.name, "receive", e)),
        }
    }
}

/// A received bulk sample: header and records live in shared memory until it is dropped.
pub type BulkSample<E> = Sample<Svc, [E], Header>;

impl<E: Record> Reader<[E], Header> {
    /// The next sample, validated against `expect` (schema, run, tick, count, dimension,
    /// finiteness), or `None` when nothing is pending.
    pub fn try_recv(&self, expect: &Expect) -> Result<Option<BulkSample<E>>> {
        match self.subscriber.receive() {
            Ok(Some(s)) => {
                validate(&self.name, s.user_header(), s.payload(), expect)?;
                Ok(Some(s))
            }
            Ok(None) => Ok(None),
            Err(e) => Err(transfer_error(&self.name, "receive", e)),
        }
    }

    /// The next sample without validation (the caller validates after looking at the tick).
    pub fn try_recv_raw(&self) -> Result<Option<BulkSample<E>>> {
        self.subscriber
            .receive()
            .map_err(|e| transfer_error(&self.name, "receive", e))
    }

    /// The newest pending sample (older ones are dropped unread), validated, or `None`.
    pub fn latest(&self, expect: &Expect) -> Result<Option<BulkSample<E>>> {
        let mut last = None;
        loop {
            match self.subscriber.receive() {
                Ok(Some(s)) => last = Some(s),
                Ok(None) => break,
                Err(e) => return Err(transfer_error(&self.name, "receive", e)),
            }
        }
        if let Some(s) = &last {
            validate(&self.name, s.user_header(), s.payload(), expect)?;
        }
        Ok(last)
    }
}

impl Reader<[Component], Header> {
    /// Receives the next mixture into `out` (allocations reused). `Ok(false)` when nothing is
    /// pending.
    pub fn recv_mixture_into(&self, expect: &Expect, out: &mut Mixture) -> Result<bool> {
        match self.subscriber.receive() {
            Ok(Some(s)) => {
                read_mixture_into(&self.name, s.user_header(), s.payload(), expect, out)?;
                Ok(true)
            }
            Ok(None) => Ok(false),
            Err(e) => Err(transfer_error(&self.name, "receive", e)),
        }
    }
}

fn service_name(name: &str) -> Result<ServiceName> {
    ServiceName::new(name).map_err(|e| WireError::Name {
        name: name.into(),
        problem: format!("{e:?}"),
    })
}

fn apply_qos<P: Debug + IceoryxSend + ?Sized, H: Debug + ZeroCopySend>(
    b: PubSubBuilder<P, H, Svc>,
    q: &Qos,
) -> PubSubBuilder<P, H, Svc> {
    b.max_publishers(q.max_publishers)
        .max_subscribers(q.max_subscribers)
        .max_nodes(q.max_nodes)
        .subscriber_max_buffer_size(q.buffer)
        .history_size(q.history)
        .subscriber_max_borrowed_samples(q.borrowed)
        .enable_safe_overflow(true)
}

fn pubsub_open_error(service: &str, expected: &str, e: PublishSubscribeOpenError) -> WireError {
    use PublishSubscribeOpenError as E;
    match e {
        E::IncompatibleTypes
        | E::IncompatibleMessagingPattern
        | E::IncompatibleAttributes
        | E::IncompatibleOverflowBehavior
        | E::DoesNotSupportRequestedMinBufferSize
        | E::DoesNotSupportRequestedMinHistorySize
        | E::DoesNotSupportRequestedMinSubscriberBorrowedSamples
        | E::DoesNotSupportRequestedAmountOfPublishers
        | E::DoesNotSupportRequestedAmountOfSubscribers
        | E::DoesNotSupportRequestedAmountOfNodes
        | E::VersionMismatch => WireError::Incompatible {
            service: service.into(),
            problem: format!("{e:?}; this process expects {expected}"),
        },
        other => WireError::Open {
            service: service.into(),
            problem: format!("{other:?}"),
        },
    }
}

fn pubsub_error(service: &str, expected: &str, e: PublishSubscribeOpenOrCreateError) -> WireError {
    match e {
        PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(e) => {
            pubsub_open_error(service, expected, e)
        }
        other => WireError::Open {
            service: service.into(),
            problem: format!("{other:?}"),
        },
    }
}

fn event_error(service: &str, e: impl Debug) -> WireError {
    let problem = format!("event service: {e:?}");
    if problem.contains("Incompatible") || problem.contains("DoesNotSupport") {
        WireError::Incompatible {
            service: service.into(),
            problem,
        }
    } else {
        WireError::Open {
            service: service.into(),
            problem,
        }
    }
}

fn open_event(
    node: &Node<Svc>,
    sname: &ServiceName,
    name: &str,
    q: &Qos,
    mode: OpenMode,
) -> Result<EventFactory<Svc>> {
    let b = node
        .service_builder(sname)
        .event()
        .max_listeners(q.max_subscribers)
        .max_notifiers(q.max_publishers)
        .max_nodes(q.max_nodes)
        .event_id_max_value(EVENT_MAX)
        .notifier_dropped_event(EventId::new(EVENT_PEER_LEFT))
        .notifier_dead_event(EventId::new(EVENT_PEER_DEAD))
        .disable_notifier_created_event()
        .disable_deadline();
    match mode {
        OpenMode::OpenOrCreate => b
            .open_or_create()
            .map_err(|e: EventOpenOrCreateError| event_error(name, e)),
        OpenMode::OpenOnly => b.open().map_err(|e: EventOpenError| event_error(name, e)),
    }
}

fn type_name_of<T: ZeroCopySend>() -> &'static str {
    // SAFETY: `type_name` is unsafe only for implementors (who promise uniqueness); calling it
    // just reads a static string.
    unsafe { <T as ZeroCopySend>::type_name() }
}

/// Opens (or creates) the fixed-size topic `topic` carrying `M`, with the topic's QoS and its
/// event service. The typed wrappers ([`open_step`], ...) are what processes call; this generic
/// form exists so every topic goes through the same code (and so a test can play a foreign
/// process with another type, which gets [`WireError::Incompatible`] naming the service).
pub fn open_fixed<M: Debug + ZeroCopySend + 'static>(
    node: &Node<Svc>,
    run: RunId,
    topic: Topic,
    mode: OpenMode,
) -> Result<Channel<M, ()>> {
    let name = run.service_name(topic);
    let sname = service_name(&name)?;
    let q = topic.qos();
    let expected = format!("payload {}", type_name_of::<M>());
    let b = apply_qos(node.service_builder(&sname).publish_subscribe::<M>(), &q);
    let pubsub = match mode {
        OpenMode::OpenOrCreate => b
            .open_or_create()
            .map_err(|e| pubsub_error(&name, &expected, e)),
        OpenMode::OpenOnly => b.open().map_err(|e| pubsub_open_error(&name, &expected, e)),
    }?;
    let event = open_event(node, &sname, &name, &q, mode)?;
    Ok(Channel {
        topic,
        name,
        pubsub,
        event,
    })
}

/// Opens (or creates) the bulk topic `topic`: a slice of `E` records behind a [`Header`].
/// See [`open_fixed`].
pub fn open_bulk<E: Record + 'static>(
    node: &Node<Svc>,
    run: RunId,
    topic: Topic,
    mode: OpenMode,
) -> Result<Channel<[E], Header>> {
    let name = run.service_name(topic);
    let sname = service_name(&name)?;
    let q = topic.qos();
    let expected = format!(
        "payload [{}] with header {}",
        type_name_of::<E>(),
        type_name_of::<Header>()
    );
    let b = apply_qos(
        node.service_builder(&sname)
            .publish_subscribe::<[E]>()
            .user_header::<Header>(),
        &q,
    );
    let pubsub = match mode {
        OpenMode::OpenOrCreate => b
            .open_or_create()
            .map_err(|e| pubsub_error(&name, &expected, e)),
        OpenMode::OpenOnly => b.open().map_err(|e| pubsub_open_error(&name, &expected, e)),
    }?;
    let event = open_event(node, &sname, &name, &q, mode)?;
    Ok(Channel {
        topic,
        name,
        pubsub,
        event,
    })
}

/// The step topic (supervisor -> stages).
pub type StepChannel = Channel<StepCommand, ()>;
/// The done topic (stages -> supervisor).
pub type DoneChannel = Channel<DoneReport, ()>;
/// The summary topic (supervisor -> monitors).
pub type SummaryChannel = Channel<TickSummary, ()>;
/// The truth topic (plant -> sensor, supervisor).
pub type TruthChannel = Channel<[AgentState], Header>;
/// The scan topic (sensor -> filter).
pub type ScanChannel = Channel<[Measurement], Header>;
/// The mixture topic (filter -> controller).
pub type MixtureChannel = Channel<[Component], Header>;
/// The controls topic (controller -> plant).
pub type ControlsChannel = Channel<[Control], Header>;
/// The estimates topic (filter -> supervisor, monitors).
pub type EstimatesChannel = Channel<[AgentState], Header>;
/// The targets topic (supervisor -> monitors).
pub type TargetsChannel = Channel<[Measurement], Header>;
/// The snapshot and restore topics (bytes).
pub type BlobChannel = Channel<[u8], Header>;
/// The run information topic (supervisor -> monitors).
pub type InfoChannel = Channel<RunInfo, ()>;

/// Opens the step topic.
pub fn open_step(node: &Node<Svc>, run: RunId, mode: OpenMode) -> Result<StepChannel> {
    open_fixed(node, run, Topic::Step, mode)
}
/// Opens the done topic.
pub fn open_done(node: &Node<Svc>, run: RunId, mode: OpenMode) -> Result<DoneChannel> {
    open_fixed(node, run, Topic::Done, mode)
}
/// Opens the summary topic.
pub fn open_summary(node: &Node<Svc>, run: RunId, mode: OpenMode) -> Result<SummaryChannel> {
    open_fixed(node, run, Topic::Summary, mode)
}
/// Opens the truth topic.
pub fn open_truth(node: &Node<Svc>, run: RunId, mode: OpenMode) -> Result<TruthChannel> {
    open_bulk(node, run, Topic::Truth, mode)
}
/// Opens the scan topic.
pub fn open_scan(node: &Node<Svc>, run: RunId, mode: OpenMode) -> Result<ScanChannel> {
    open_bulk(node, run, Topic::Scan, mode)
}
/// Opens the mixture topic.
pub fn open_mixture(node: &Node<Svc>, run: RunId, mode: OpenMode) -> Result<MixtureChannel> {
    open_bulk(node, run, Topic::Mixture, mode)
}
/// Opens the controls topic.
pub fn open_controls(node: &Node<Svc>, run: RunId, mode: OpenMode) -> Result<ControlsChannel> {
    open_bulk(node, run, Topic::Controls, mode)
}

/// Opens the estimates topic.
pub fn open_estimates(node: &Node<Svc>, run: RunId, mode: OpenMode) -> Result<EstimatesChannel> {
    open_bulk(node, run, Topic::Estimates, mode)
}
/// Opens the targets topic.
pub fn open_targets(node: &Node<Svc>, run: RunId, mode: OpenMode) -> Result<TargetsChannel> {
    open_bulk(node, run, Topic::Targets, mode)
}
/// Opens the snapshot topic.
pub fn open_snapshot(node: &Node<Svc>, run: RunId, mode: OpenMode) -> Result<BlobChannel> {
    open_bulk(node, run, Topic::Snapshot, mode)
}
/// Opens the restore topic.
pub fn open_restore(node: &Node<Svc>, run: RunId, mode: OpenMode) -> Result<BlobChannel> {
    open_bulk(node, run, Topic::Restore, mode)
}
/// Opens the run information topic.
pub fn open_info(node: &Node<Svc>, run: RunId, mode: OpenMode) -> Result<InfoChannel> {
    open_fixed(node, run, Topic::Info, mode)
}

/// Every channel of a run, as the supervisor holds them (it creates all services before
/// spawning the stages, so they exist as long as the supervisor lives).
pub struct RunChannels {
    /// step
    pub step: StepChannel,
    /// done
    pub done: DoneChannel,
    /// truth
    pub truth: TruthChannel,
    /// scan
    pub scan: ScanChannel,
    /// mixture
    pub mixture: MixtureChannel,
    /// controls
    pub controls: ControlsChannel,
    /// summary
    pub summary: SummaryChannel,
    /// estimates
    pub estimates: EstimatesChannel,
    /// targets
    pub targets: TargetsChannel,
    /// snapshot
    pub snapshot: BlobChannel,
    /// restore
    pub restore: BlobChannel,
    /// info
    pub info: InfoChannel,
    /// heartbeat (event only)
    pub heartbeat: Heartbeat,
}

impl RunChannels {
    /// The channel of `topic`, for its port counts.
    pub fn counted(&self, topic: Topic) -> &dyn Counted {
        match topic {
            Topic::Step => &self.step,
            Topic::Done => &self.done,
            Topic::Truth => &self.truth,
            Topic::Scan => &self.scan,
            Topic::Mixture => &self.mixture,
            Topic::Controls => &self.controls,
            Topic::Summary => &self.summary,
            Topic::Estimates => &self.estimates,
            Topic::Targets => &self.targets,
            Topic::Snapshot => &self.snapshot,
            Topic::Restore => &self.restore,
            Topic::Info => &self.info,
        }
    }

    /// Opens (or creates) every topic and the heartbeat service.
    pub fn open(node: &Node<Svc>, run: RunId, mode: OpenMode) -> Result<Self> {
        Ok(Self {
            step: open_step(node, run, mode)?,
            done: open_done(node, run, mode)?,
            truth: open_truth(node, run, mode)?,
            scan: open_scan(node, run, mode)?,
            mixture: open_mixture(node, run, mode)?,
            controls: open_controls(node, run, mode)?,
            summary: open_summary(node, run, mode)?,
            estimates: open_estimates(node, run, mode)?,
            targets: open_targets(node, run, mode)?,
            snapshot: open_snapshot(node, run, mode)?,
            restore: open_restore(node, run, mode)?,
            info: open_info(node, run, mode)?,
            heartbeat: open_heartbeat(node, run, mode)?,
        })
    }
}
