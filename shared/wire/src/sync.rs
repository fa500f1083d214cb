//! Waiting without spinning, the start-up barrier, dead-node detection and clean-up.

use std::time::{Duration, Instant};

use iceoryx2::config::Config;
use iceoryx2::node::{NodeView, NodeWaitFailure};
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;

use crate::error::{Result, WireError};
use crate::service::{Counted, EVENT_PEER_DEAD, EVENT_PEER_LEFT, EVENT_SAMPLE, Svc};

/// Blocks on event listeners (epoll underneath): no spinning, wakes on notification, timeout
/// or SIGINT/SIGTERM. One per process (or thread); attach each listener once and wait on the
/// returned [`Attached`] every tick.
pub struct Waiter {
    ws: WaitSet<Svc>,
}

/// The wake-up for a stop signal received, if any.
fn stopped() -> Option<Wake> {
    crate::signals::stop_signal().map(|s| match s {
        crate::signals::StopSignal::Interrupt => Wake::Interrupted,
        crate::signals::StopSignal::Terminate => Wake::Terminated,
    })
}

/// What a wait returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// Notifications arrived (already drained from the listener): receive now.
    Ready(Events),
    /// Nothing arrived before the timeout.
    TimedOut,
    /// SIGINT arrived: shut down cleanly.
    Interrupted,
    /// SIGTERM arrived: shut down cleanly.
    Terminated,
}

/// The notifications a wake-up carried.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Events {
    /// A writer sent at least one sample.
    pub samples: bool,
    /// A writer's notifier was dropped (its process left or restarted its port).
    pub peer_left: bool,
    /// A writer was found dead by someone's stale-node clean-up.
    pub peer_dead: bool,
}

/// A listener attached to a [`Waiter`].
pub struct Attached<'w, 'a> {
    ws: &'w WaitSet<Svc>,
    guard: WaitSetGuard<'w, 'a, Svc>,
    listener: &'a Listener<Svc>,
    what: String,
}

impl Waiter {
    /// A waiter that reports SIGINT/SIGTERM instead of dying on them, and goes on waiting
    /// through any other signal (SIGCONT, ...; see [`crate::signals`]).
    pub fn new() -> Result<Self> {
        crate::signals::install();
        let ws = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Svc>()
            .map_err(|e| WireError::WaitSet {
                problem: format!("{e:?}"),
            })?;
        Ok(Self { ws })
    }

    /// Blocks until any of `attached` is notified, `timeout` passes or a stop signal arrives,
    /// and drains the listeners that fired (only those: draining costs a system call each).
    pub fn wait_and_drain(&self, attached: &[Attached<'_, '_>], timeout: Duration) -> Result<Wake> {
        let start = Instant::now();
        loop {
            if let Some(stop) = stopped() {
                return Ok(stop);
            }
            match self.wait_once(attached, timeout.saturating_sub(start.elapsed()))? {
                // Another signal interrupted the wait: wait on for the time that is left.
                None if start.elapsed() < timeout => {}
                None => return Ok(Wake::TimedOut),
                Some(w) => return Ok(w),
            }
        }
    }

    /// One wait; `None` when a signal other than a stop signal interrupted it.
    fn wait_once(&self, attached: &[Attached<'_, '_>], timeout: Duration) -> Result<Option<Wake>> {
        let mut hit = false;
        let mut failed = None;
        let r = self
            .ws
            .wait_and_process_once_with_timeout(
                |id| {
                    hit = true;
                    for a in attached.iter().filter(|a| id.has_event_from(&a.guard)) {
                        if let Err(e) = a.drain() {
                            failed = Some(e);
                        }
                    }
                    CallbackProgression::Continue
                },
                timeout,
            )
            .map_err(|e| WireError::WaitSet {
                problem: format!("wait: {e:?}"),
            })?;
        if let Some(e) = failed {
            return Err(e);
        }
        Ok(match r {
            WaitSetRunResult::Interrupt | WaitSetRunResult::TerminationRequest => stopped(),
            _ if hit => Some(Wake::Ready(Events::default())),
            _ => Some(Wake::TimedOut),
        })
    }

    /// Blocks until any attached listener is notified or `timeout` passes (or a signal arrives),
    /// draining nothing: the caller then asks its listeners what came.
    pub fn wait_any(&self, timeout: Duration) -> Result<()> {
        self.ws
            .wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, timeout)
            .map(|_| ())
            .map_err(|e| WireError::WaitSet {
                problem: format!("wait: {e:?}"),
            })
    }

    /// Attaches `listener` (e.g. [`crate::Receiver::listener`]); `what` names it in errors.
    pub fn attach<'w, 'a>(
        &'w self,
        listener: &'a Listener<Svc>,
        what: &str,
    ) -> Result<Attached<'w, 'a>> {
        let guard = self
            .ws
            .attach_notification(listener)
            .map_err(|e| WireError::WaitSet {
                problem: format!("attach {what}: {e:?}"),
            })?;
        Ok(Attached {
            ws: &self.ws,
            guard,
            listener,
            what: what.into(),
        })
    }
}

impl Attached<'_, '_> {
    /// Drains pending notifications without blocking.
    pub fn drain(&self) -> Result<Events> {
        let mut ev = Events::default();
        self.listener
            .try_wait(|a| match a.id.as_value() {
                EVENT_SAMPLE => ev.samples = true,
                EVENT_PEER_LEFT => ev.peer_left = true,
                EVENT_PEER_DEAD => ev.peer_dead = true,
                _ => {}
            })
            .map_err(|e| WireError::Transfer {
                service: self.what.clone(),
                op: "wait",
                problem: format!("{e:?}"),
            })?;
        Ok(ev)
    }

    /// Blocks until this listener is notified, `timeout` passes or a signal arrives. The
    /// notifications are drained before returning `Ready`; receive *all* pending samples
    /// afterwards, since one wake-up may stand for several samples.
    pub fn wait(&self, timeout: Duration) -> Result<Wake> {
        let start = Instant::now();
        loop {
            let left = timeout.saturating_sub(start.elapsed());
            if left.is_zero() {
                return Ok(Wake::TimedOut);
            }
            let mut hit = false;
            let r = self
                .ws
                .wait_and_process_once_with_timeout(
                    |id| {
                        if id.has_event_from(&self.guard) {
                            hit = true;
                        }
                        CallbackProgression::Continue
                    },
                    left,
                )
                .map_err(|e| WireError::WaitSet {
                    problem: format!("wait on {}: {e:?}", self.what),
                })?;
            if let Some(stop) = stopped() {
                return Ok(stop);
            }
            // Any other interrupt (or none): go on for the time that is left.
            let _ = r;
            if hit {
                let ev = self.drain()?;
                if ev != Events::default() {
                    return Ok(Wake::Ready(ev));
                }
            }
        }
    }
}

/// What the start-up barrier waits for on one service: at least these many ports.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Need {
    /// Publishers.
    pub publishers: usize,
    /// Subscribers.
    pub subscribers: usize,
    /// Notifiers.
    pub notifiers: usize,
    /// Listeners.
    pub listeners: usize,
}

impl Need {
    /// `n` readers: subscribers and their listeners.
    pub fn readers(n: usize) -> Self {
        Self {
            subscribers: n,
            listeners: n,
            ..Self::default()
        }
    }
    /// `n` writers: publishers and their notifiers.
    pub fn writers(n: usize) -> Self {
        Self {
            publishers: n,
            notifiers: n,
            ..Self::default()
        }
    }
    /// Both requirements.
    pub fn and(self, o: Need) -> Self {
        Self {
            publishers: self.publishers + o.publishers,
            subscribers: self.subscribers + o.subscribers,
            notifiers: self.notifiers + o.notifiers,
            listeners: self.listeners + o.listeners,
        }
    }
}

fn shortfall(c: &dyn Counted, need: &Need) -> Option<String> {
    let have = c.counts();
    let mut parts = Vec::new();
    for (what, h, n) in [
        ("publishers", have.publishers, need.publishers),
        ("subscribers", have.subscribers, need.subscribers),
        ("notifiers", have.notifiers, need.notifiers),
        ("listeners", have.listeners, need.listeners),
    ] {
        if h < n {
            parts.push(format!("{what} {h}/{n}"));
        }
    }
    (!parts.is_empty()).then(|| format!("{}: {}", c.service(), parts.join(", ")))
}

/// The start-up barrier: waits until every service shows at least the needed ports in its
/// dynamic configuration (iceoryx2 publishers silently drop samples for subscribers that have
/// not connected yet, so tick 0 must wait for this). Polls every 0.5 ms through
/// `node.wait`, which also reports SIGINT/SIGTERM. On timeout the error lists every service
/// still short and any dead node of the run. Returns the time it took.
pub fn barrier(
    node: &Node<Svc>,
    items: &[(&dyn Counted, Need)],
    timeout: Duration,
) -> Result<Duration> {
    let start = Instant::now();
    loop {
        let missing: Vec<String> = items.iter().filter_map(|(c, n)| shortfall(*c, n)).collect();
        if missing.is_empty() {
            return Ok(start.elapsed());
        }
        if start.elapsed() >= timeout {
            let mut missing = missing.join("; ");
            if let Ok(dead) = dead_nodes(node.config())
                && !dead.is_empty()
            {
                missing.push_str("; dead nodes: ");
                missing.push_str(&describe(&dead));
            }
            return Err(WireError::BarrierTimeout {
                waited: start.elapsed(),
                missing,
            });
        }
        match node.wait(Duration::from_micros(500)) {
            Ok(()) => {}
            Err(NodeWaitFailure::Interrupt) | Err(NodeWaitFailure::TerminationRequest) => {
                if let Some(stop) = crate::signals::stop_signal() {
                    return Err(WireError::Interrupted {
                        what: format!("start-up barrier ({})", stop.name()),
                    });
                }
            }
        }
    }
}

/// Liveness of a node as iceoryx2 sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NodeHealth {
    /// Its process holds the node's monitor: alive.
    Alive,
    /// Its process is gone without cleaning up (crash, `kill -9`).
    Dead,
    /// Not readable with our permissions.
    Inaccessible,
    /// In an undefined state (being created or removed).
    Undefined,
}

/// One node of a run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeInfo {
    /// The node name ([`crate::create_node`]), or its id when the details are unreadable.
    pub name: String,
    /// Its process id, when known.
    pub pid: Option<i32>,
    /// Liveness.
    pub health: NodeHealth,
}

fn describe(nodes: &[NodeInfo]) -> String {
    nodes
        .iter()
        .map(|n| match n.pid {
            Some(p) => format!("{} (pid {p})", n.name),
            None => n.name.clone(),
        })
        .collect::<Vec<_>>()
        .join(", ")
}

fn info<V: NodeView>(v: &V, health: NodeHealth) -> NodeInfo {
    match v.details() {
        Some(d) => NodeInfo {
            name: d.name().as_str().to_string(),
            pid: Some(d.process_id().value()),
            health,
        },
        None => NodeInfo {
            name: format!("{:?}", v.id()),
            pid: None,
            health,
        },
    }
}

fn list_states(cfg: &Config) -> Result<Vec<NodeState<Svc>>> {
    let mut out = Vec::new();
    Node::<Svc>::list(cfg, |s| {
        out.push(s);
        CallbackProgression::Continue
    })
    .map_err(|e| WireError::Node {
        node: "*".into(),
        problem: format!("list: {e:?}"),
    })?;
    Ok(out)
}

/// Every node under the config's prefix (i.e. of one run).
pub fn list_nodes(cfg: &Config) -> Result<Vec<NodeInfo>> {
    Ok(list_states(cfg)?
        .iter()
        .map(|s| match s {
            NodeState::Alive(v) => info(v, NodeHealth::Alive),
            NodeState::Dead(v) => info(v, NodeHealth::Dead),
            NodeState::Inaccessible(id) => NodeInfo {
                name: format!("{id:?}"),
                pid: None,
                health: NodeHealth::Inaccessible,
            },
            NodeState::Undefined(id) => NodeInfo {
                name: format!("{id:?}"),
                pid: None,
                health: NodeHealth::Undefined,
            },
        })
        .collect())
}

/// The dead nodes of a run: how the supervisor notices a crashed stage (together with a
/// missed deadline or a [`Events::peer_left`] wake-up).
pub fn dead_nodes(cfg: &Config) -> Result<Vec<NodeInfo>> {
    Ok(list_nodes(cfg)?
        .into_iter()
        .filter(|n| n.health == NodeHealth::Dead)
        .collect())
}

/// Returns an error naming the dead nodes of the run, if any.
pub fn ensure_no_dead_nodes(cfg: &Config) -> Result<()> {
    let dead = dead_nodes(cfg)?;
    if dead.is_empty() {
        Ok(())
    } else {
        Err(WireError::DeadNodes {
            nodes: describe(&dead),
        })
    }
}

/// Removes the stale resources (ports, connections, data segments, services they alone held)
/// of every dead node of the run; returns the nodes cleaned. Safe while other nodes run.
pub fn cleanup_dead_nodes(cfg: &Config) -> Result<Vec<NodeInfo>> {
    use iceoryx2::node::NodeCleanupFailure as F;
    let mut cleaned = Vec::new();
    let states = list_states(cfg)?;
    if states.iter().any(|s| matches!(s, NodeState::Dead(_))) {
        remove_unsized_segments(cfg);
    }
    for s in states {
        if let NodeState::Dead(v) = s {
            let i = info(&v, NodeHealth::Dead);
            let id = *v.id();
            match v.try_remove_stale_resources() {
                Ok(()) => cleaned.push(i),
                // Someone else (a restarted stage cleans dead nodes as it creates its own) has
                // cleaned it or is doing so: the caller waits until the node is gone. Without
                // its details (killed before it wrote them), iceoryx2 looks for it under its
                // default prefix and says "already cleaned up": its files are removed here.
                Err(F::ResourcesAlreadyCleanedUp) => {
                    if remove_dead_node_files(cfg, &id) > 0 {
                        cleaned.push(i);
                    }
                }
                Err(F::AnotherInstanceIsCleaningUpTheNode) => {}
                // A process killed while it created a port or a service leaves a file that
                // iceoryx2's clean-up does not expect (a port tag without its port): it stops
                // there, with the node half removed. The process is gone, so its files go.
                Err(e @ (F::InternalError | F::VersionMismatch | F::Interrupt)) => {
                    let removed = remove_dead_node_files(cfg, &id);
                    if removed == 0 {
                        return Err(WireError::Node {
                            node: i.name,
                            problem: format!("stale resource clean-up: {e:?}"),
                        });
                    }
                    tracing::debug!(
                        "node {}: iceoryx2's clean-up stopped ({e:?}); removed its {removed} remaining files",
                        i.name
                    );
                    cleaned.push(i);
                }
                Err(e) => {
                    return Err(WireError::Node {
                        node: i.name,
                        problem: format!("stale resource clean-up: {e:?}"),
                    });
                }
            }
        }
    }
    Ok(cleaned)
}

/// A segment this old and still empty was left by a process killed between creating it and
/// sizing it (a live one sizes it at once).
const UNSIZED_AGE: Duration = Duration::from_millis(200);

/// Removes the run's empty shared-memory segments in `/dev/shm`, waiting until each is
/// [`UNSIZED_AGE`] old (or sized meanwhile). iceoryx2 0.10 opens a segment of size zero in a
/// loop without a time-out (`dynamic_storage::posix_shared_memory`, `MappingSizeIsZero`), so
/// its clean-up of a node killed while creating one would never return.
fn remove_unsized_segments(cfg: &Config) {
    let prefix = String::from_utf8_lossy(cfg.global.prefix.as_bytes()).into_owned();
    let Ok(rd) = std::fs::read_dir("/dev/shm") else {
        return;
    };
    for e in rd.flatten() {
        if !crate::cleanup::has_prefix(&e.file_name().to_string_lossy(), &prefix) {
            continue;
        }
        let path = e.path();
        while let Ok(m) = std::fs::metadata(&path) {
            if m.len() > 0 {
                break;
            }
            let age = m.modified().ok().and_then(|t| t.elapsed().ok());
            if age.is_some_and(|a| a >= UNSIZED_AGE) {
                if std::fs::remove_file(&path).is_ok() {
                    tracing::debug!("removed the empty segment {}", path.display());
                }
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

/// Removes by hand the files of dead node `id` that iceoryx2's own clean-up left: those of the
/// run (its prefix) in the node's directory (`<node dir>/<id>/`: details, service and port
/// tags), the directory once empty, and the node's monitor files beside it. Returns how many
/// files it removed. Only for a node iceoryx2 reports dead: its process is gone.
fn remove_dead_node_files(cfg: &Config, id: &iceoryx2::identifiers::UniqueNodeId) -> usize {
    // iceoryx2 names the directory with the id in decimal and displays it in hexadecimal.
    let Ok(value) = u128::from_str_radix(&id.to_string(), 16) else {
        return 0;
    };
    let node_dir = std::path::PathBuf::from(
        String::from_utf8_lossy(cfg.global.node_dir().as_bytes()).into_owned(),
    );
    let prefix = String::from_utf8_lossy(cfg.global.prefix.as_bytes()).into_owned();
    let mut removed = 0;
    let own_dir = node_dir.join(value.to_string());
    if let Ok(rd) = std::fs::read_dir(&own_dir) {
        for e in rd.flatten() {
            if e.file_name().to_string_lossy().starts_with(&prefix)
                && std::fs::remove_file(e.path()).is_ok()
            {
                removed += 1;
            }
        }
    }
    // Empty now unless another run's node shares the id (it never does: ids are unique).
    let _ = std::fs::remove_dir(&own_dir);
    let monitor = format!("{prefix}{value}.node_monitor");
    if let Ok(rd) = std::fs::read_dir(&node_dir) {
        for e in rd.flatten() {
            if e.file_name().to_string_lossy().starts_with(&monitor)
                && std::fs::remove_file(e.path()).is_ok()
            {
                removed += 1;
            }
        }
    }
    removed
}

/// The runs that have iceoryx2 services on this machine (alive or left behind by a crash), found
/// from the service directory: every service of run `r` is stored as `rfs_<r:016x>_<hash>.service`
/// (the run's prefix, see [`crate::RunId::prefix`]). Sorted, without duplicates.
pub fn list_runs() -> Vec<crate::RunId> {
    let cfg = Config::default();
    let dir = String::from_utf8_lossy(cfg.global.service_dir().as_bytes()).into_owned();
    let mut out = Vec::new();
    if let Ok(entries) = std::fs::read_dir(&dir) {
        for e in entries.flatten() {
            let name = e.file_name();
            let name = name.to_string_lossy();
            if let Some(rest) = name.strip_prefix("rfs_")
                && rest.len() > 17
                && rest.as_bytes()[16] == b'_'
                && let Ok(id) = u64::from_str_radix(&rest[..16], 16)
            {
                out.push(crate::RunId(id));
            }
        }
    }
    out.sort();
    out.dedup();
    out
}

/// What [`remove_run`] removed.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Removal {
    /// Dead nodes whose resources were removed.
    pub dead_nodes: Vec<NodeInfo>,
    /// Services that outlived every node and were removed by force.
    pub orphan_services: Vec<String>,
}

/// Removes everything of a run at its end: stale resources of dead nodes, services left
/// without any node, and the prefix's management file in `/dev/shm`. Refuses while any node
/// of the run is alive ([`WireError::StillInUse`]): drop every node of this process first.
pub fn remove_run(cfg: &Config) -> Result<Removal> {
    let dead_nodes = cleanup_dead_nodes(cfg)?;
    let alive: Vec<NodeInfo> = list_nodes(cfg)?
        .into_iter()
        .filter(|n| n.health == NodeHealth::Alive)
        .collect();
    if !alive.is_empty() {
        return Err(WireError::StillInUse {
            nodes: describe(&alive),
        });
    }
    let mut orphans = Vec::new();
    Svc::list(cfg, |s| {
        use iceoryx2::service::static_config::messaging_pattern::MessagingPattern as Static;
        let pattern = match s.static_details.messaging_pattern() {
            Static::PublishSubscribe(_) => Some(MessagingPattern::PublishSubscribe),
            Static::Event(_) => Some(MessagingPattern::Event),
            Static::RequestResponse(_) => Some(MessagingPattern::RequestResponse),
            Static::Blackboard(_) => Some(MessagingPattern::Blackboard),
            _ => None,
        };
        if let Some(p) = pattern {
            orphans.push((*s.static_details.name(), p));
        }
        CallbackProgression::Continue
    })
    .map_err(|e| WireError::Node {
        node: "*".into(),
        problem: format!("service list: {e:?}"),
    })?;
    let mut orphan_services = Vec::new();
    if !orphans.is_empty() {
        let node = NodeBuilder::new()
            .config(cfg)
            .create::<Svc>()
            .map_err(|e| WireError::Node {
                node: "cleanup".into(),
                problem: format!("{e:?}"),
            })?;
        for (name, pattern) in orphans {
            // SAFETY: no node of this run is alive (checked above), so no process uses it.
            if let Ok(true) = unsafe { node.force_remove_service(&name, pattern) } {
                orphan_services.push(name.as_str().to_string());
            }
        }
    }
    // SAFETY: no node of this run is alive (checked above; our clean-up node is dropped), so
    // no process uses the prefix's management segment. Removing it is the only way to leave
    // /dev/shm clean (iceoryx2 0.10 exposes it as a hidden testing function).
    let _ = unsafe { iceoryx2::testing::remove_global_mgmt_segment::<Svc>(cfg) };
    // What iceoryx2 does not know of: files of nodes killed while they were being created.
    let swept = crate::cleanup::sweep_prefix(cfg);
    if swept > 0 {
        tracing::debug!("removed {swept} files of nodes killed while they started");
    }
    Ok(Removal {
        dead_nodes,
        orphan_services,
    })
}

/// True when a node named [`crate::service::SUPERVISOR_NODE`] is alive in the run, or
/// [`crate::service::BRIDGE_NODE`]: on a host that runs part of a run for a supervisor elsewhere,
/// the bridge stands in for it (an error when the run's node list cannot be read: the caller
/// decides what that means).
pub fn supervisor_alive(cfg: &Config) -> Result<bool> {
    Ok(list_nodes(cfg)?.iter().any(|n| {
        (n.name == crate::service::SUPERVISOR_NODE || n.name == crate::service::BRIDGE_NODE)
            && n.health == NodeHealth::Alive
    }))
}

/// Removes a run's resources when dropped (also while unwinding from a failed test): create
/// it before any node of the run so it drops after them.
pub struct RunGuard {
    run: crate::RunId,
    cfg: Config,
}

impl RunGuard {
    /// A guard for `run`.
    pub fn new(run: crate::RunId) -> Result<Self> {
        Ok(Self {
            run,
            cfg: run.config()?,
        })
    }
    /// A guard for a fresh unique run (tests).
    pub fn unique() -> Result<Self> {
        Self::new(crate::RunId::unique())
    }
    /// The run.
    pub fn run(&self) -> crate::RunId {
        self.run
    }
    /// The run's config.
    pub fn config(&self) -> &Config {
        &self.cfg
    }
}

impl Drop for RunGuard {
    fn drop(&mut self) {
        // Monitors notice the end of the run within a few hundred ms and leave; the last one
        // out removes what is left (see the monitor), so a short wait is enough here.
        let start = Instant::now();
        loop {
            match remove_run(&self.cfg) {
                Ok(_) => return,
                Err(WireError::StillInUse { .. }) if start.elapsed() < Duration::from_secs(2) => {
                    std::thread::sleep(Duration::from_millis(20));
                }
                Err(e) => {
                    // Monitors still attached (an old or suspended one) are not a failure: the
                    // last monitor out removes what is left.
                    let only_monitors = list_nodes(&self.cfg).is_ok_and(|nodes| {
                        let alive: Vec<_> = nodes
                            .iter()
                            .filter(|n| n.health == NodeHealth::Alive)
                            .collect();
                        !alive.is_empty()
                            && alive.iter().all(|n| n.name == crate::service::MONITOR_NODE)
                    });
                    if only_monitors {
                        tracing::debug!(
                            "run {:016x}: monitors still attached remove its resources",
                            self.run.0
                        );
                    } else {
                        eprintln!("wire: run {:016x} not fully removed: {e}", self.run.0);
                    }
                    return;
                }
            }
        }
    }
}
