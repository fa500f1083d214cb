//! The multi-process pipeline: the same loop as `rfs::run::run_in_process`, run as four stage
//! processes (plant, sensor, filter, controller) stepped tick by tick over iceoryx2.
//!
//! # Topics (services `rfs/<run>/<topic>` under the iceoryx2 prefix `rfs_<run>_`)
//! | topic | writer -> readers | payload |
//! |---|---|---|
//! | step | supervisor -> stages | `StepCommand` (Step / Restore / Shutdown, tick, seq, stage mask) |
//! | done | stages -> supervisor | `DoneReport` (seq, status, latency, scalar outputs) |
//! | truth | plant -> sensor, filter (perfect), supervisor | `[AgentState]` |
//! | scan | sensor -> filter (GM-PHD) | `[Measurement]` |
//! | mixture | filter -> controller, plant, supervisor | `[Component]` |
//! | estimates | filter -> supervisor | `[AgentState]` (extracted points) |
//! | controls | controller -> plant, filter (GM-PHD, next tick), supervisor | `[Control]` |
//! | snapshot | plant, filter, controller -> supervisor | bytes: the state after the tick |
//! | restore | supervisor -> stages | bytes: the state to restart from |
//! | summary, targets, info | supervisor -> monitors | `TickSummary`, `[Measurement]`, `RunInfo` |
//! | heartbeat (event) | every stage -> supervisor | event id 8 + stage code, every 100 ms |
//!
//! # One tick k
//! The supervisor sends `Step(k)`. The truth of tick k is out already: the plant publishes it at
//! the end of tick k - 1 (and on a restore; at tick 0 the plant is rung and publishes it then).
//! Its reader (the filter under perfect information, the sensor otherwise) is woken by exactly one
//! of two: the plant, if `Step(k)` was there when it finished tick k - 1 (it says so in its done
//! report), or else the supervisor. The sensor turns the truth into scan(k); the filter computes
//! the estimate of tick k (perfect: from the truth, and the sensor is not stepped; GM-PHD: from
//! scan(k) and controls(k-1)); the controller computes controls(k) (at the last tick only the
//! distance, zero controls); the plant applies `assign_controls` to truth(k), mixture(k) and
//! controls(k), steps to k + 1 and publishes truth(k + 1). Every stage publishes its outputs and
//! its snapshot and sends done(k) before it wakes the next stage, so the plant's done, the last,
//! finds every other report of the tick in. The supervisor reads truth, mixture, estimates and
//! controls of tick k, grants the next step and hands tick k to its recording thread
//! ([`crate::recorder`]), which writes it through the same `make_record` and `RunRecorder` as
//! the in-process loop and feeds the monitors.
//!
//! # Window
//! By default the supervisor grants a tick only when it has collected the one before (lock-step:
//! every step carries [`STEP_WAKE`], so every plant done wakes it). With `--window W` it grants
//! up to W ticks beyond what it has collected; stages queue the steps and run on, and only every
//! W/2-th plant done wakes the supervisor, which then collects the ticks in between. Done reports
//! and snapshots are filed by tick; a restore abandons every tick in flight.
//!
//! # Placement
//! The stages share one CPU ([`crate::affinity`]): the tick is a serial chain of wake-ups, each a
//! local context switch there instead of the wake-up of an idle vCPU. In lock-step the
//! supervisor's stepping thread is part of the chain and shares that CPU; with a window it runs on
//! the other CPUs, as the recording thread always does.
//!
//! # Recovery
//! A stage that exits (kill -9), or sends no heartbeat for `stall_timeout` while a tick waits on
//! it (stopped, frozen, or its main thread blocked inside a tick: see [`wire::stage`]), is killed, its stale iceoryx2 resources are removed
//! (`wire::cleanup_dead_nodes`), it is restarted and the barrier is held again. Then every stage
//! is restored to the state before tick k (the snapshots of the last completed tick; the filter
//! also gets controls(k-1)) and tick k is redone by all stages. Stages are deterministic, so the
//! redo publishes bit-identical samples; readers drop leftovers of an abandoned attempt by tick
//! number, and done reports answer one command sequence number, so stale reports are ignored.

use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow, bail};
use iceoryx2::prelude::Node;
use rfs::Mixture;
use rfs::run::RunOutcome;
use rfs::run::closed_loop::{OspaSettings, RunRecorder};
use rfs::scenario::Scenario;
use rfs::stages::build::estimator as build_estimator;
use rfs::stages::{Agent, ControlStep, Estimate};
use serde_json::json;
use wire::tick::{encode_restore, read_agents, read_controls, read_points, recv_tick};
use wire::*;

use crate::recorder;

/// Options of a pipeline run (all scenario-independent).
#[derive(Debug, Clone)]
pub struct Options {
    /// Wait for stage processes started by hand instead of spawning them.
    pub attach: bool,
    /// Restarts allowed per stage before the run stops with an error naming the stage.
    pub max_restarts: u32,
    /// A stage that sends no heartbeat for this long while a tick waits on it is stalled.
    pub stall_timeout: Duration,
    /// Run id (hexadecimal) instead of a fresh one: tests and tools that open the run's services.
    pub run_id: Option<RunId>,
    /// Fault injection (tests): SIGKILL `stage` right after sending step `tick`.
    pub kill_at: Vec<(StageId, u64)>,
    /// Fault injection (tests): SIGSTOP `stage` right after sending step `tick`.
    pub stall_at: Vec<(StageId, u64)>,
    /// Fault injection (tests): `stage`'s main thread hangs inside `tick` (its first start only).
    pub hang_at: Vec<(StageId, u64)>,
    /// Test hook: sleep this long before every tick (so a test can act at a known point).
    pub tick_delay: Duration,
    /// Which CPU the supervisor and the stages it spawns run on (see [`crate::affinity`]).
    pub cpu: crate::affinity::Placement,
    /// Ticks the stages may run ahead of the supervisor (None: 1, lock-step).
    pub window: Option<u64>,
}

/// Parses `STAGE:TICK` (the fault injectors' syntax).
pub fn parse_fault(s: &str) -> Result<(StageId, u64)> {
    let (name, tick) = s
        .split_once(':')
        .ok_or_else(|| anyhow!("expected STAGE:TICK, got {s:?}"))?;
    let stage = StageId::ALL
        .into_iter()
        .find(|st| st.name() == name)
        .ok_or_else(|| anyhow!("unknown stage {name:?} (plant, sensor, filter, controller)"))?;
    let tick = tick.parse().with_context(|| format!("tick in {s:?}"))?;
    Ok((stage, tick))
}

/// How often the supervisor looks for dead and stalled stages (also while ticks run fast).
const HEALTH_PERIOD: Duration = Duration::from_millis(100);

/// Why an exchange with the stages did not complete.
enum Fault {
    /// These stages died or stalled: restart them and redo the tick.
    Stages(Vec<(StageId, String)>),
    /// Stop the run.
    Fatal(anyhow::Error),
}

impl From<WireError> for Fault {
    fn from(e: WireError) -> Self {
        Fault::Fatal(e.into())
    }
}

impl From<anyhow::Error> for Fault {
    fn from(e: anyhow::Error) -> Self {
        Fault::Fatal(e)
    }
}

/// Children are killed and reaped when this drops (error paths, signals, panics).
struct Procs {
    /// The supervisor's own executable, which runs the stages (`supervisor stage NAME`).
    exe: PathBuf,
    /// The CPU the stages are pinned to (inherited from the supervisor), if any.
    cpu: Option<usize>,
    run: RunId,
    scenario: PathBuf,
    attach: bool,
    children: [Option<Child>; StageId::COUNT],
    restarts: [u32; StageId::COUNT],
    /// Stages that exited with [`wire::stage::EXIT_DETERMINISTIC`]: a restart would fail again.
    deterministic: [bool; StageId::COUNT],
    /// The last line each stage wrote to stderr (its error, when it failed).
    last_line: [std::sync::Arc<std::sync::Mutex<String>>; StageId::COUNT],
    /// Fault injection: the tick each stage's first start hangs at.
    hang_at: [Option<u64>; StageId::COUNT],
}

/// Forwards a stage's stderr, line by line and prefixed with its name, to the supervisor's stderr
/// through the log writer (so lines never cut through the progress bar). Ends at the stage's exit.
fn forward_lines(
    stage: &'static str,
    from: std::process::ChildStderr,
    last: std::sync::Arc<std::sync::Mutex<String>>,
) {
    use std::io::{BufRead, Write};
    let spawned = std::thread::Builder::new()
        .name(format!("{stage}-stderr"))
        .spawn(move || {
            for line in std::io::BufReader::new(from).lines().map_while(|l| l.ok()) {
                if let Ok(mut l) = last.lock() {
                    l.clone_from(&line);
                }
                match tracing_indicatif::writer::get_indicatif_stderr_writer() {
                    Some(mut w) => {
                        let _ = writeln!(w, "[{stage}] {line}");
                    }
                    None => eprintln!("[{stage}] {line}"),
                }
            }
        });
    if let Err(e) = spawned {
        tracing::warn!("cannot forward the {stage} stage's stderr: {e}");
    }
}

impl Procs {
    fn command_line(&self, st: StageId) -> String {
        let pin = self
            .cpu
            .map(|c| format!("taskset -c {c} "))
            .unwrap_or_default();
        format!(
            "{}={} IOX2_LOG_LEVEL=Error {pin}{} stage {} --scenario {} --run {}",
            RUN_ENV,
            self.run.env_value(),
            self.exe.display(),
            st.name(),
            self.scenario.display(),
            self.run.env_value()
        )
    }

    fn spawn(&mut self, st: StageId) -> Result<()> {
        if self.attach {
            eprintln!(
                "start the {} stage:\n  {}",
                st.name(),
                self.command_line(st)
            );
            return Ok(());
        }
        // The stages run from this very executable (`supervisor stage NAME`), so no sibling
        // binary can be missing, whether built by `cargo run` or installed by `cargo install`.
        // /proc/self/exe is this very binary even after a rebuild replaced the file at its path.
        let me = Path::new("/proc/self/exe");
        let mut cmd = Command::new(if me.exists() { me } else { self.exe.as_path() });
        if let Some(t) = self.hang_at[st as usize].take() {
            cmd.env(wire::stage::HANG_AT_ENV, t.to_string());
        }
        let mut child = cmd
            .arg("stage")
            .arg(st.name())
            .arg("--scenario")
            .arg(&self.scenario)
            .arg("--run")
            .arg(self.run.env_value())
            .env(RUN_ENV, self.run.env_value())
            .env("IOX2_LOG_LEVEL", "Error")
            .stdin(std::process::Stdio::null())
            // Its log lines come back through the supervisor's log writer, above the progress bar.
            .stderr(std::process::Stdio::piped())
            // Own process group: a Ctrl-C in the terminal reaches the supervisor alone, which then
            // stops the stages in order.
            .process_group(0)
            .spawn()
            .with_context(|| {
                format!(
                    "starting the {} stage ({} stage {})",
                    st.name(),
                    self.exe.display(),
                    st.name()
                )
            })?;
        if let Some(err) = child.stderr.take() {
            forward_lines(st.name(), err, self.last_line[st as usize].clone());
        }
        if let Some(c) = self.cpu {
            crate::affinity::pin_pid(child.id() as i32, &[c])?;
        }
        self.children[st as usize] = Some(child);
        Ok(())
    }

    /// The exit status of a spawned stage that ended, if it did.
    fn exited(&mut self, st: StageId) -> Option<String> {
        let c = self.children[st as usize].as_mut()?;
        match c.try_wait() {
            Ok(Some(status)) => {
                if status.code() == Some(i32::from(wire::stage::EXIT_DETERMINISTIC)) {
                    self.deterministic[st as usize] = true;
                }
                Some(format!("exited ({status})"))
            }
            Ok(None) => None,
            Err(e) => Some(format!("cannot be waited for ({e})")),
        }
    }

    fn pid(&self, st: StageId, cfg: &iceoryx2::config::Config) -> Option<i32> {
        if let Some(c) = &self.children[st as usize] {
            return Some(c.id() as i32);
        }
        list_nodes(cfg)
            .ok()?
            .into_iter()
            .find(|n| n.name == st.name() && n.health == NodeHealth::Alive)
            .and_then(|n| n.pid)
    }

    fn kill(&mut self, st: StageId, cfg: &iceoryx2::config::Config) {
        if let Some(mut c) = self.children[st as usize].take() {
            let _ = c.kill();
            let _ = c.wait();
        } else if let Some(pid) = self.pid(st, cfg) {
            // SAFETY: plain kill(2) on a process id taken from the run's node list.
            unsafe {
                libc::kill(pid, libc::SIGKILL);
            }
        }
    }

    fn signal(&self, st: StageId, sig: i32, cfg: &iceoryx2::config::Config) {
        if let Some(pid) = self.pid(st, cfg) {
            // SAFETY: plain kill(2) on our own child's process id.
            unsafe {
                libc::kill(pid, sig);
            }
        }
    }

    /// Waits up to `grace` for every child to exit, then kills the rest.
    fn reap(&mut self, grace: Duration) {
        let start = Instant::now();
        for c in self.children.iter_mut().flatten() {
            loop {
                match c.try_wait() {
                    Ok(Some(_)) | Err(_) => break,
                    Ok(None) if start.elapsed() < grace => {
                        std::thread::sleep(Duration::from_millis(5))
                    }
                    Ok(None) => {
                        let _ = c.kill();
                        let _ = c.wait();
                        break;
                    }
                }
            }
        }
        self.children = Default::default();
    }
}

impl Drop for Procs {
    fn drop(&mut self) {
        for c in self.children.iter_mut().flatten() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// The ports of the supervisor.
struct Ports {
    step: Sender<StepCommand, ()>,
    done: Receiver<DoneReport, ()>,
    truth: Reader<[AgentState], Header>,
    mixture: Reader<[Component], Header>,
    estimates: Reader<[AgentState], Header>,
    controls: Reader<[Control], Header>,
    snapshot: Reader<[u8], Header>,
    restore: Sender<[u8], Header>,
    heartbeat: iceoryx2::port::listener::Listener<Svc>,
    /// The run's info for monitors, published before the stages start.
    info: Sender<RunInfo, ()>,
}

/// What every stage must have connected before a tick is sent (the start-up barrier, held again
/// after every restart).
fn needs<'a>(
    ch: &'a RunChannels,
    bells: &'a [Doorbell],
    perfect: bool,
) -> Vec<(&'a dyn Counted, Need)> {
    let stages = StageId::COUNT;
    // Readers of the supervisor have no listener (it reads them after the done reports).
    let read = |with_listener: usize, without: usize| Need {
        subscribers: with_listener + without,
        listeners: with_listener,
        ..Need::default()
    };
    let w1 = Need::writers(1);
    // Who listens (wakes) and who only reads, per topic: see the module documentation.
    let mut v: Vec<(&'a dyn Counted, Need)> = vec![
        (&ch.step as &dyn Counted, read(0, stages).and(w1)),
        (&ch.done, Need::writers(stages).and(Need::readers(1))),
        // Truth wakes the sensor (GM-PHD) or the filter (perfect information).
        (&ch.truth, w1.and(read(1, 1))),
        (&ch.scan, w1.and(read(if perfect { 0 } else { 1 }, 0))),
        (&ch.mixture, w1.and(read(1, 2))),
        (&ch.estimates, w1.and(read(0, 1))),
        (&ch.controls, w1.and(read(1, if perfect { 1 } else { 2 }))),
        (
            &ch.snapshot,
            Need {
                publishers: stages,
                ..Need::default()
            }
            .and(read(0, 1)),
        ),
        (
            &ch.restore,
            Need {
                publishers: 1,
                subscribers: stages,
                ..Need::default()
            },
        ),
        (
            &ch.heartbeat,
            Need {
                notifiers: stages,
                listeners: 1,
                ..Need::default()
            },
        ),
    ];
    for b in bells {
        v.push((
            b as &dyn Counted,
            Need {
                notifiers: 1,
                listeners: 1,
                ..Need::default()
            },
        ));
    }
    v
}

/// The state of one loop collecting done reports.
struct ReportWait {
    started: Instant,
    quick: Duration,
    next_note: Instant,
}

/// A granted tick and the done reports that answered it so far.
struct InFlight {
    tick: u64,
    seq: u64,
    sent: Instant,
    got: [Option<DoneReport>; StageId::COUNT],
}

/// How many ticks the stages may run ahead of what the supervisor has collected: `requested`
/// (`--window`), 1 by default. Measured on this project's VMs (BENCHMARKS.md), running ahead
/// buys no throughput: it takes the supervisor out of the chain but wakes it across CPUs, which
/// costs the waking stage about as much as the supervisor's hop in lock-step.
fn window_for(requested: Option<u64>) -> u64 {
    requested.unwrap_or(1).clamp(1, MAX_WINDOW as u64)
}

/// Truth, extracted points and controls of one tick.
type TickOutputs = (Vec<Agent>, Vec<Vec<f64>>, Vec<f64>);

struct Sup<'a, 'w> {
    /// Every stage's doorbell (factories, for the barrier) and the notifiers ringing them.
    bells: &'a [Doorbell],
    ringers: &'a [iceoryx2::port::notifier::Notifier<Svc>],
    /// The done listener attached to the supervisor's waiter.
    done_wait: &'a Attached<'w, 'w>,
    s: &'a Scenario,
    opts: &'a Options,
    run: RunId,
    cfg: iceoryx2::config::Config,
    node: &'a Node<Svc>,
    ch: &'a RunChannels,
    ports: &'a Ports,
    procs: Procs,
    perfect: bool,
    seq: u64,
    /// The snapshot each stage published for the last completed tick (None: initial state).
    committed: [Option<Vec<u8>>; StageId::COUNT],
    /// Snapshots of ticks not collected yet, by the tick they are the state for.
    snaps: std::collections::BTreeMap<u64, [Option<Vec<u8>>; StageId::COUNT]>,
    /// Ticks the stages may run ahead of what the supervisor has collected (1: lock-step).
    window: u64,
    /// Granted ticks not collected yet, oldest first, with the done reports in so far.
    in_flight: std::collections::VecDeque<InFlight>,
    /// The next tick to grant.
    next_grant: u64,
    /// The last tick whose plant done report arrived (in the current attempt), and whether the
    /// plant woke the next tick's first stage itself.
    plant_done_through: Option<u64>,
    plant_woke_next: bool,
    /// Controls of the last completed tick (the filter's restore needs them).
    prev_controls: Vec<f64>,
    last_heartbeat: [Instant; StageId::COUNT],
    /// When [`Sup::health`] last looked at the stages.
    last_check: Instant,
    faults_fired: Vec<(StageId, u64)>,
    events: Vec<String>,
}

impl Sup<'_, '_> {
    fn barrier(&mut self) -> Result<Duration, Fault> {
        let start = Instant::now();
        let limit = if self.opts.attach {
            Duration::from_secs(3600)
        } else {
            Duration::from_secs(60)
        };
        loop {
            let items = needs(self.ch, self.bells, self.perfect);
            match barrier(self.node, &items, Duration::from_millis(200)) {
                Ok(_) => return Ok(start.elapsed()),
                Err(WireError::BarrierTimeout { missing, .. }) => {
                    let dead: Vec<(StageId, String)> = StageId::ALL
                        .into_iter()
                        .filter_map(|st| self.procs.exited(st).map(|why| (st, why)))
                        .collect();
                    if !dead.is_empty() {
                        return Err(Fault::Stages(dead));
                    }
                    if start.elapsed() > limit {
                        return Err(Fault::Fatal(anyhow!(
                            "start-up barrier timed out after {:?}: {missing}",
                            start.elapsed()
                        )));
                    }
                    // Dead nodes of an earlier incarnation may hold ports: remove them.
                    let _ = cleanup_dead_nodes(&self.cfg);
                }
                Err(e) => return Err(e.into()),
            }
        }
    }

    /// The start-up barrier plus the "hello" of each (re)started stage: all its ports exist.
    fn connect(&mut self, stages: &[StageId]) -> Result<Duration, Fault> {
        let start = Instant::now();
        let mut expect = [0u64; StageId::COUNT];
        for st in stages {
            expect[*st as usize] = wire::stage::HELLO;
        }
        let limit = if self.opts.attach {
            Duration::from_secs(3600)
        } else {
            Duration::from_secs(60)
        };
        self.await_done_for("start of stage", wire::stage::HELLO, expect, limit)?;
        self.barrier()?;
        Ok(start.elapsed())
    }

    /// Rings the doorbells of `stages`.
    fn ring(&self, stages: &[StageId]) -> Result<()> {
        for st in stages {
            self.ringers[*st as usize].notify().map_err(|e| {
                anyhow!("{}: notify failed ({e:?})", self.bells[*st as usize].name())
            })?;
        }
        Ok(())
    }

    fn next_seq(&mut self) -> u64 {
        self.seq += 1;
        self.seq
    }

    /// Checks that a done report answering `what` `k` (its sequence number matched) is for
    /// tick `k` and did not fail.
    fn accept_report(&self, r: &DoneReport, what: &str, k: u64) -> Result<()> {
        let name = StageId::from_code(r.stage).map_or("unknown", StageId::name);
        if r.tick != k {
            bail!(
                "{}: {name} answered {what} {k} with tick {}",
                self.ports.done.name(),
                r.tick
            );
        }
        if r.status == DoneStatus::Failed as u32 {
            bail!(
                "the {name} stage failed at {what} {k} (its message is above); no run directory was written"
            );
        }
        Ok(())
    }

    /// Starts a loop collecting done reports: heartbeats older than now do not count as
    /// silence.
    fn report_wait(&mut self) -> ReportWait {
        let started = Instant::now();
        for t in &mut self.last_heartbeat {
            *t = (*t).max(started);
        }
        ReportWait {
            started,
            quick: Duration::from_micros(25),
            next_note: started + Duration::from_secs(10),
        }
    }

    fn drain_heartbeats(&mut self) -> Result<(), Fault> {
        let now = Instant::now();
        let hb = &mut self.last_heartbeat;
        self.ports
            .heartbeat
            .try_wait(|a| {
                let v = a.id.as_value();
                if v >= EVENT_HEARTBEAT
                    && let Some(st) = StageId::from_code((v - EVENT_HEARTBEAT) as u32)
                {
                    hb[st as usize] = now;
                }
            })
            .map(|_| ())
            .map_err(|e| Fault::Fatal(anyhow!("heartbeat listener: {e:?}")))
    }

    /// Waits for the done reports answering `expect[stage]` (sequence numbers; 0: nothing
    /// expected from the stage). Detects dead and stalled stages.
    fn await_done(
        &mut self,
        what: &str,
        k: u64,
        expect: [u64; StageId::COUNT],
    ) -> Result<[Option<DoneReport>; StageId::COUNT], Fault> {
        self.await_done_for(what, k, expect, Duration::MAX)
    }

    /// [`Sup::await_done`] giving up with an error after `limit`.
    fn await_done_for(
        &mut self,
        what: &str,
        k: u64,
        expect: [u64; StageId::COUNT],
        limit: Duration,
    ) -> Result<[Option<DoneReport>; StageId::COUNT], Fault> {
        let mut got: [Option<DoneReport>; StageId::COUNT] = [None; StageId::COUNT];
        let mut wait = self.report_wait();
        let started = wait.started;
        // While stages start (their hello), only an exit counts: a stage that has not connected
        // yet has no node and sends no heartbeat.
        let starting = k == wire::stage::HELLO;
        loop {
            while let Some(r) = self.ports.done.try_recv()? {
                let (st, _) =
                    check_done(self.ports.done.name(), &r, &Expect::any_tick(self.run.0))?;
                if r.seq != expect[st as usize] || expect[st as usize] == 0 {
                    continue; // an answer to an abandoned command
                }
                self.accept_report(&r, what, k)?;
                got[st as usize] = Some(r);
            }
            let missing: Vec<StageId> = StageId::ALL
                .into_iter()
                .filter(|st| expect[*st as usize] != 0 && got[*st as usize].is_none())
                .collect();
            if missing.is_empty() {
                // Stages a tick does not wait on are looked after too.
                if self.last_check.elapsed() >= HEALTH_PERIOD {
                    self.health(&[], starting)?;
                }
                return Ok(got);
            }
            // Restore and start answers wake the supervisor; should one of a set still be missing
            // once another is in, poll briefly.
            let polling = got.iter().any(Option::is_some);
            self.wait_for_reports(what, k, &missing, starting, polling, &mut wait)?;
            if started.elapsed() > limit {
                let names: Vec<&str> = missing.iter().map(|st| st.name()).collect();
                return Err(Fault::Fatal(anyhow!(
                    "{what}: no answer from {} within {limit:?}",
                    names.join(", ")
                )));
            }
        }
    }

    /// One wait of a loop collecting done reports for `what` `k`: until the done listener fires,
    /// a short poll ends (`polling`: a report of the set is in, the rest must be close), or the
    /// health period ends. Then looks for dead and stalled stages among `missing` when that is
    /// due, and says every 10 s what it still waits for.
    fn wait_for_reports(
        &mut self,
        what: &str,
        k: u64,
        missing: &[StageId],
        starting: bool,
        polling: bool,
        wait: &mut ReportWait,
    ) -> Result<(), Fault> {
        let timeout = if polling {
            wait.quick = (wait.quick * 2).min(HEALTH_PERIOD);
            wait.quick
        } else {
            HEALTH_PERIOD
                .saturating_sub(self.last_check.elapsed())
                .max(Duration::from_micros(50))
        };
        match self.done_wait.wait(timeout)? {
            Wake::Ready(_) => return Ok(()),
            Wake::Interrupted => return Err(Fault::Fatal(anyhow!("{}", stopped_by("SIGINT")))),
            Wake::Terminated => return Err(Fault::Fatal(anyhow!("{}", stopped_by("SIGTERM")))),
            Wake::TimedOut if self.last_check.elapsed() < HEALTH_PERIOD => return Ok(()),
            Wake::TimedOut => {}
        }
        self.health(missing, starting)?;
        let now = Instant::now();
        if now >= wait.next_note {
            wait.next_note = now + Duration::from_secs(10);
            let names: Vec<&str> = missing.iter().map(|st| st.name()).collect();
            tracing::warn!(
                "{what} {k}: still waiting for {} after {:.0} s",
                names.join(", "),
                wait.started.elapsed().as_secs_f64()
            );
        }
        Ok(())
    }

    /// Looks for dead stages (any) and stalled ones (among `missing`, the stages a wait is on).
    fn health(&mut self, missing: &[StageId], starting: bool) -> Result<(), Fault> {
        self.last_check = Instant::now();
        // Late-joining monitors get the run info.
        let _ = self.ports.info.update_connections();
        let mut faults = Vec::new();
        for st in StageId::ALL {
            if let Some(why) = self.procs.exited(st) {
                faults.push((st, why));
            }
        }
        if self.opts.attach && !starting {
            for n in dead_nodes(&self.cfg)? {
                if let Some(st) = StageId::ALL
                    .into_iter()
                    .find(|st| n.name == st.name() || n.name == format!("{}-heartbeat", st.name()))
                    && !faults.iter().any(|f| f.0 == st)
                {
                    faults.push((st, "its node is dead".into()));
                }
            }
        }
        self.drain_heartbeats()?;
        let now = Instant::now();
        for st in missing.iter().filter(|_| !starting) {
            let quiet = now.duration_since(self.last_heartbeat[*st as usize]);
            if quiet > self.opts.stall_timeout && !faults.iter().any(|f| f.0 == *st) {
                faults.push((
                    *st,
                    format!(
                        "stalled: no heartbeat for {:.0} ms",
                        quiet.as_secs_f64() * 1e3
                    ),
                ));
            }
        }
        if faults.is_empty() {
            Ok(())
        } else {
            Err(Fault::Stages(faults))
        }
    }

    /// Restarts the faulty stages: kill, clean up, respawn, barrier.
    fn restart(&mut self, k: u64, faults: Vec<(StageId, String)>) -> Result<()> {
        let mut pending = faults;
        loop {
            for (st, why) in &pending {
                let i = *st as usize;
                if self.procs.deterministic[i] {
                    // Give the forwarding thread a moment to pass on the stage's last words.
                    std::thread::sleep(Duration::from_millis(50));
                    let said = self.procs.last_line[i]
                        .lock()
                        .map(|l| l.clone())
                        .unwrap_or_default();
                    bail!(
                        "the {} stage failed at tick {k} in a way a restart would repeat ({why}): {said}; not retried, no run directory was written",
                        st.name()
                    );
                }
                self.procs.restarts[i] += 1;
                let msg = format!(
                    "tick {k}: the {} stage {why}; restart {} of at most {}",
                    st.name(),
                    self.procs.restarts[i],
                    self.opts.max_restarts
                );
                tracing::warn!("{msg}");
                self.events.push(msg);
                if self.procs.restarts[i] > self.opts.max_restarts {
                    bail!(
                        "the {} stage failed {} times (last at tick {k}: {why}); giving up after --max-restarts {}",
                        st.name(),
                        self.procs.restarts[i],
                        self.opts.max_restarts
                    );
                }
                self.procs.kill(*st, &self.cfg);
            }
            // The killed processes' nodes are dead now: remove what they left behind.
            let deadline = Instant::now() + Duration::from_secs(5);
            loop {
                let cleaned = cleanup_dead_nodes(&self.cfg)?;
                let left = dead_nodes(&self.cfg)?;
                if left.is_empty() || Instant::now() > deadline {
                    tracing::debug!("cleaned {} dead nodes", cleaned.len());
                    break;
                }
                std::thread::sleep(Duration::from_millis(5));
            }
            for (st, _) in &pending {
                self.procs.spawn(*st)?;
                self.last_heartbeat[*st as usize] = Instant::now();
            }
            let stages: Vec<StageId> = pending.iter().map(|p| p.0).collect();
            match self.connect(&stages) {
                Ok(_) => return Ok(()),
                Err(Fault::Stages(f)) => pending = f,
                Err(Fault::Fatal(e)) => return Err(e),
            }
        }
    }

    /// Restores every stage to the state before tick `k`.
    fn restore_all(&mut self, k: u64) -> Result<(), Fault> {
        // Forget what the abandoned attempt left.
        while self.ports.done.try_recv()?.is_some() {}
        while self.ports.truth.try_recv_raw()?.is_some() {}
        while self.ports.snapshot.try_recv_raw()?.is_some() {}
        self.snaps.clear();
        self.in_flight.clear();
        self.next_grant = k;
        // The plant announces truth(k) on its restore: the step of k must wake its reader.
        self.plant_done_through = k.checked_sub(1);
        self.plant_woke_next = false;
        for st in StageId::ALL {
            let prev: &[f64] = if st == StageId::Filter {
                &self.prev_controls
            } else {
                &[]
            };
            let state = self.committed[st as usize].as_deref().unwrap_or(&[]);
            let blob = encode_restore(prev, state);
            let mut h = Header::new(self.run.0, k, 1, blob.len());
            h.flags = st as u32;
            self.ports.restore.publish_slice(h, &blob)?;
        }
        // One command for every stage (arg 0): each finds its own blob.
        let seq = self.next_seq();
        let mut cmd = StepCommand::new(self.run.0, k, StepKind::Restore);
        cmd.seq = seq;
        self.ports.step.send(&cmd)?;
        self.ring(&StageId::ALL)?;
        self.await_done("restore for tick", k, [seq; StageId::COUNT])
            .map(|_| ())
    }

    /// The stage that reads the truth first (and so begins a tick).
    fn first_stage(&self) -> StageId {
        if self.perfect {
            StageId::Filter
        } else {
            StageId::Sensor
        }
    }

    /// The stages a tick steps: all but the sensor under perfect information (nothing reads
    /// its scans there; it stays connected, is watched and restarted like the others).
    fn stepped(&self) -> impl Iterator<Item = StageId> + use<> {
        let perfect = self.perfect;
        StageId::ALL
            .into_iter()
            .filter(move |st| !(perfect && *st == StageId::Sensor))
    }

    /// Grants the steps up to `limit` (at most the run's last tick) that are not granted yet.
    fn grant_upto(&mut self, limit: u64) -> Result<()> {
        let last = self.s.spec.steps as u64;
        while self.next_grant <= limit.min(last) {
            self.send_step(self.next_grant)?;
            self.next_grant += 1;
        }
        Ok(())
    }

    fn send_step(&mut self, k: u64) -> Result<()> {
        if !self.opts.tick_delay.is_zero() {
            std::thread::sleep(self.opts.tick_delay);
        }
        let last = self.s.spec.steps as u64;
        let seq = self.next_seq();
        let mut cmd = StepCommand::new(self.run.0, k, StepKind::Step);
        cmd.seq = seq;
        cmd.arg = self.stepped().map(|st| 1u64 << st as u64).sum();
        // The supervisor wakes on the plant's done of every half window (and of the last tick);
        // it collects the ticks in between without a wake-up.
        let half = (self.window / 2).max(1);
        if k.is_multiple_of(half) || k == last {
            cmd.arg |= STEP_WAKE;
        }
        self.ports.step.send(&cmd)?;
        self.in_flight.push_back(InFlight {
            tick: k,
            seq,
            sent: Instant::now(),
            got: [None; StageId::COUNT],
        });
        // The truth of tick k is out once the plant finished tick k - 1 (or restored to k). If it
        // did before this step existed, nobody woke the truth's reader: do it now. Otherwise the
        // plant wakes it (it looks for the next step before its done report) or, if it looked
        // too early, `drain_dones` does when that report arrives. At tick 0 the plant publishes
        // the truth on this step.
        self.drain_dones()?;
        if k == 0 {
            self.ring(&[StageId::Plant, self.first_stage()])?;
        } else if self.plant_done_through == Some(k - 1) && !self.plant_woke_next {
            // The plant finished tick k - 1 before this step existed and woke nobody.
            self.ring(&[self.first_stage()])?;
        }
        for (st, t) in self.opts.kill_at.clone() {
            if t == k && !self.faults_fired.contains(&(st, t)) {
                self.faults_fired.push((st, t));
                tracing::warn!(
                    "fault injection: SIGKILL to the {} stage at tick {k}",
                    st.name()
                );
                self.procs.signal(st, libc::SIGKILL, &self.cfg);
            }
        }
        for (st, t) in self.opts.stall_at.clone() {
            if t == k && !self.faults_fired.contains(&(st, t + (1 << 62))) {
                self.faults_fired.push((st, t + (1 << 62)));
                tracing::warn!(
                    "fault injection: SIGSTOP to the {} stage at tick {k}",
                    st.name()
                );
                self.procs.signal(st, libc::SIGSTOP, &self.cfg);
            }
        }
        Ok(())
    }

    /// Files every done report that has arrived under the granted tick it answers; reports
    /// answering nothing in flight (an abandoned attempt, a start) are dropped.
    fn drain_dones(&mut self) -> Result<()> {
        while let Some(r) = self.ports.done.try_recv()? {
            let (st, _) = check_done(self.ports.done.name(), &r, &Expect::any_tick(self.run.0))?;
            let Some(i) = self.in_flight.iter().position(|f| f.seq == r.seq) else {
                continue;
            };
            self.accept_report(&r, "tick", self.in_flight[i].tick)?;
            self.in_flight[i].got[st as usize] = Some(r);
            if st == StageId::Plant {
                self.plant_done_through = Some(r.tick);
                self.plant_woke_next = r.flags & DONE_WOKE_NEXT != 0;
                // The next step was granted before the plant looked for it: wake its reader.
                if !self.plant_woke_next && self.next_grant > r.tick + 1 {
                    self.ring(&[self.first_stage()])?;
                }
            }
        }
        Ok(())
    }

    /// Waits until every stepped stage has answered tick `k`, the oldest tick in flight.
    /// Detects dead and stalled stages.
    fn pump(&mut self, k: u64) -> Result<[DoneReport; StageId::COUNT], Fault> {
        let mut wait = self.report_wait();
        let stepped: Vec<StageId> = self.stepped().collect();
        loop {
            self.drain_dones()?;
            let got = self
                .in_flight
                .front()
                .filter(|f| f.tick == k)
                .ok_or_else(|| Fault::Fatal(anyhow!("tick {k} was not granted")))?
                .got;
            let missing: Vec<StageId> = stepped
                .iter()
                .copied()
                .filter(|st| got[*st as usize].is_none())
                .collect();
            if missing.is_empty() {
                // Stages a tick does not wait on are looked after too.
                if self.last_check.elapsed() >= HEALTH_PERIOD {
                    self.health(&[], false)?;
                }
                // An unstepped stage's report stays zero (latency 0 in the monitor's feed).
                return Ok(got.map(Option::unwrap_or_default));
            }
            // The plant's done wakes the supervisor at the ticks that ask for it; the others'
            // reports are in before the wake-up that leads to it. Should one still be missing
            // once the plant's is in, poll briefly.
            let polling = got[StageId::Plant as usize].is_some();
            self.wait_for_reports("tick", k, &missing, false, polling, &mut wait)?;
        }
    }

    /// Runs tick `k` (the oldest in flight) to completion, restarting, restoring and granting
    /// again from `k` on faults.
    fn complete_tick(&mut self, k: u64) -> Result<[DoneReport; StageId::COUNT]> {
        loop {
            match self.pump(k) {
                Ok(d) => return Ok(d),
                Err(Fault::Stages(f)) => self.restart(k, f)?,
                Err(Fault::Fatal(e)) => return Err(e),
            }
            // Restore everyone to the state before tick k, then redo from there.
            loop {
                match self.restore_all(k) {
                    Ok(()) => break,
                    Err(Fault::Stages(f)) => self.restart(k, f)?,
                    Err(Fault::Fatal(e)) => return Err(e),
                }
            }
            self.grant_upto(k + self.window - 1)?;
        }
    }

    /// Reads the outputs of tick `k` (all done reports are in, so every sample is there).
    fn collect(&mut self, k: u64, mix: &mut Mixture) -> Result<TickOutputs> {
        let run = self.run.0;
        let missing = |topic: &str| {
            anyhow!("{topic}: no sample for tick {k} although its writer reported done")
        };
        let p = self.ports;
        let s = recv_tick(&p.truth, run, k)?.ok_or_else(|| missing(p.truth.name()))?;
        let truth = read_agents(s.user_header(), s.payload());
        drop(s);
        let s = recv_tick(&p.mixture, run, k)?.ok_or_else(|| missing(p.mixture.name()))?;
        read_mixture_into(
            p.mixture.name(),
            s.user_header(),
            s.payload(),
            &Expect::tick(run, k),
            mix,
        )?;
        drop(s);
        let s = recv_tick(&p.estimates, run, k)?.ok_or_else(|| missing(p.estimates.name()))?;
        let points = read_points(s.user_header(), s.payload());
        drop(s);
        let s = recv_tick(&p.controls, run, k)?.ok_or_else(|| missing(p.controls.name()))?;
        let controls = read_controls(s.user_header(), s.payload());
        drop(s);
        // Snapshots of the state after tick k and of ticks still in flight (held until their
        // tick is collected).
        while let Some(s) = p.snapshot.try_recv_raw()? {
            let h = *s.user_header();
            if h.tick <= k {
                continue; // from an abandoned attempt
            }
            validate(
                p.snapshot.name(),
                &h,
                s.payload(),
                &Expect::tick(run, h.tick),
            )?;
            let st = StageId::from_code(h.flags)
                .ok_or_else(|| anyhow!("{}: unknown stage code {}", p.snapshot.name(), h.flags))?;
            self.snaps.entry(h.tick).or_default()[st as usize] = Some(s.payload().to_vec());
        }
        if let Some(after_k) = self.snaps.remove(&(k + 1)) {
            for (c, b) in self.committed.iter_mut().zip(after_k) {
                if let Some(b) = b {
                    *c = Some(b);
                }
            }
        }
        self.prev_controls.clone_from(&controls);
        Ok((truth, points, controls))
    }
}

/// Runs scenario `s` as a pipeline into `out`. `on_tick(k, steps)` after every recorded tick.
pub fn run_pipeline(
    s: &Scenario,
    out: &Path,
    opts: &Options,
    on_tick: &mut dyn FnMut(u64, u64),
) -> Result<RunOutcome> {
    init_iceoryx_log(iceoryx2::prelude::LogLevel::Error);
    let wall = Instant::now();
    // Before anything starts: every buffer the scenario needs fits.
    let capacity = crate::capacity::check(s)?;
    // Leftovers of runs that crashed (every process killed) go first.
    match wire::cleanup::remove_stale(false) {
        Ok(removed) => {
            for r in removed {
                tracing::info!(
                    "removed {} files of stale run {:016x} (its processes are gone)",
                    r.files,
                    r.run.0
                );
            }
        }
        Err(e) => tracing::warn!("cannot clean up stale runs: {e}"),
    }
    let run = opts.run_id.unwrap_or_else(RunId::unique);
    // Declared first, dropped last: removes every file of the run's prefix at the end, also on
    // errors and signals (after the stages are reaped and our node is gone).
    let _guard = RunGuard::new(run)?;
    let cfg = run.config()?;
    // The stages go on the chain's CPU as they are spawned. In lock-step the stepping thread
    // (this one) is part of the chain; with a window it wakes once per half window and runs on
    // the other CPUs, beside the recorder.
    let window = window_for(opts.window);
    let placement = crate::affinity::plan(opts.cpu, run.0)?;
    let cpu = placement.chain;
    match cpu {
        Some(c) if window > 1 && !placement.others.is_empty() => {
            crate::affinity::pin_to_set(&placement.others)?;
            tracing::info!(
                "stages pinned to CPU {c}, the supervisor to {:?} (window {window})",
                placement.others
            );
        }
        Some(c) => {
            crate::affinity::pin_to_set(&[c])?;
            tracing::info!("supervisor and stages pinned to CPU {c} (window {window})");
        }
        None => tracing::debug!("CPU placement left to the kernel (window {window})"),
    }

    // The resolved scenario (overrides applied) for the stages.
    let tmp = std::env::temp_dir().join(format!("rfs-run-{}", run.env_value()));
    std::fs::create_dir_all(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
    let _tmp_guard = RemoveDir(tmp.clone());
    let stem = Path::new(&s.file)
        .file_stem()
        .map(|x| x.to_string_lossy().into_owned())
        .unwrap_or_else(|| "scenario".into());
    let scenario_file = tmp.join(format!("{stem}.toml"));
    let mut spec = s.spec.clone();
    spec.name = Some(s.name.clone());
    std::fs::write(
        &scenario_file,
        toml::to_string(&spec).context("serialising the scenario")?,
    )
    .with_context(|| format!("writing {}", scenario_file.display()))?;

    let perfect = build_estimator(s)?.is_perfect();
    let tracking = (!perfect).then(|| OspaSettings::of(s));
    let desired = s
        .desired()
        .ok_or_else(|| anyhow!("{}: the scenario has no [desired] section", s.file))?;
    let steps = s.spec.steps as u64;

    let node = create_node(&cfg, wire::stage::SUPERVISOR_NODE)?;
    let ch = RunChannels::open(&node, run, OpenMode::OpenOrCreate)?;
    let bells: Vec<Doorbell> = StageId::ALL
        .into_iter()
        .map(|st| open_doorbell(&node, run, st, OpenMode::OpenOrCreate))
        .collect::<std::result::Result<_, _>>()?;
    let ringers: Vec<iceoryx2::port::notifier::Notifier<Svc>> = bells
        .iter()
        .map(Doorbell::notifier)
        .collect::<std::result::Result<_, _>>()?;
    let ports = Ports {
        step: ch.step.sender()?,
        done: ch.done.receiver(ReaderKind::Pipeline)?,
        truth: ch.truth.reader(ReaderKind::Pipeline)?,
        mixture: ch.mixture.reader(ReaderKind::Pipeline)?,
        estimates: ch.estimates.reader(ReaderKind::Pipeline)?,
        controls: ch.controls.reader(ReaderKind::Pipeline)?,
        snapshot: ch.snapshot.reader(ReaderKind::Pipeline)?,
        restore: ch
            .restore
            .sender(4096)?
            .with_capacity(capacity.snapshot_bytes),
        heartbeat: ch.heartbeat.listener()?,
        info: ch.info.sender()?,
    };
    // Monitors can find the run from now on, also while its stages start.
    let mut info = RunInfo {
        schema: SCHEMA_VERSION,
        positions: s.model.position_indices.len() as u32,
        run_id: run.0,
        steps,
        dt: s.spec.dt,
        pid: u64::from(std::process::id()),
        name: RunInfo::text(&s.name),
        scenario: RunInfo::text(&s.file),
        position_indices: [0; 4],
    };
    for (i, &p) in s.model.position_indices.iter().take(4).enumerate() {
        info.position_indices[i] = p as u32;
    }
    ports.info.send(&info)?;

    let exe = std::env::current_exe().context("locating the supervisor executable")?;
    let waiter = Waiter::new()?;
    let done_wait = waiter.attach(ports.done.listener(), ports.done.name())?;
    let mut sup = Sup {
        done_wait: &done_wait,
        bells: &bells,
        ringers: &ringers,
        s,
        opts,
        run,
        cfg: cfg.clone(),
        node: &node,
        ch: &ch,
        ports: &ports,
        procs: Procs {
            exe,
            cpu,
            run,
            scenario: scenario_file.clone(),
            attach: opts.attach,
            children: Default::default(),
            restarts: [0; StageId::COUNT],
            deterministic: [false; StageId::COUNT],
            last_line: Default::default(),
            hang_at: {
                let mut h = [None; StageId::COUNT];
                for (st, t) in &opts.hang_at {
                    h[*st as usize] = Some(*t);
                }
                h
            },
        },
        perfect,
        seq: 0,
        committed: Default::default(),
        snaps: Default::default(),
        window,
        in_flight: Default::default(),
        next_grant: 0,
        plant_done_through: None,
        plant_woke_next: false,
        prev_controls: Vec::new(),
        last_heartbeat: [Instant::now(); StageId::COUNT],
        last_check: Instant::now(),
        faults_fired: Vec::new(),
        events: Vec::new(),
    };
    tracing::info!(
        "pipeline run {} ({} ticks), scenario for the stages: {}",
        run.env_value(),
        steps + 1,
        scenario_file.display()
    );
    if opts.attach {
        eprintln!(
            "run {}: waiting for the four stages (start each in its own terminal):",
            run.env_value()
        );
    }
    for st in StageId::ALL {
        sup.procs.spawn(st)?;
    }
    let result = drive(&mut sup, out, tracking, &desired, placement.others, on_tick);
    // Stop every stage (also after an error or a signal), then let the guards remove the run.
    for _ in 0..2 {
        let mut cmd = StepCommand::new(run.0, steps, StepKind::Shutdown);
        cmd.seq = sup.next_seq();
        let _ = ports.step.send(&cmd);
    }
    let _ = sup.ring(&StageId::ALL);
    sup.procs.reap(Duration::from_secs(3));
    let restarts = sup.procs.restarts;
    let sup_window = sup.window;
    let events = std::mem::take(&mut sup.events);
    drop(sup);
    let (rec, times) = result?;
    let LoopTimes {
        round_trips,
        cycles,
        collects,
        mean_tick_us,
    } = times;
    let (co_med, co_p99) = (collects.quantile(0.5), collects.quantile(0.99));
    let (rt_med, rt_p99) = (round_trips.quantile(0.5), round_trips.quantile(0.99));
    let (cy_med, cy_p99) = (cycles.quantile(0.5), cycles.quantile(0.99));
    let extra = json!({
        "pipeline": {
            "run_id": run.env_value(),
            "cpu": cpu,
            "restarts": StageId::ALL.iter().map(|st| (st.name().to_string(), json!(restarts[*st as usize]))).collect::<serde_json::Map<_, _>>(),
            "events": events,
            "window": sup_window,
            // step(k) sent -> every done(k) in (with a window: includes the ticks queued ahead).
            "round_trip_us": { "median": rt_med, "p99": rt_p99 },
            // The plant finishing tick k after tick k - 1: the loop's period per tick.
            "tick_us": { "median": cy_med, "p99": cy_p99, "mean": mean_tick_us },
            // Tick k collected -> tick k + 1 collected (in lock-step: step to step).
            "collect_us": { "median": co_med, "p99": co_p99 },
        }
    });
    let outcome = rec.finish(s, "pipeline", wall.elapsed().as_secs_f64(), extra)?;
    Ok(outcome)
}

/// Quantiles of a stream of durations (us) in constant memory: a histogram with 1 % wide buckets
/// from 0.1 us to about 1000 s, so a run of any length keeps a few kilobytes.
struct Quantiles {
    counts: Vec<u64>,
    n: u64,
}

const Q_MIN: f64 = 0.1;
const Q_STEP: f64 = 0.01;
const Q_BUCKETS: usize = 1700;

impl Default for Quantiles {
    fn default() -> Self {
        Self {
            counts: vec![0; Q_BUCKETS],
            n: 0,
        }
    }
}

impl Quantiles {
    fn add(&mut self, us: f64) {
        let i = if us > Q_MIN {
            ((us / Q_MIN).ln() / Q_STEP.ln_1p()) as usize
        } else {
            0
        };
        self.counts[i.min(Q_BUCKETS - 1)] += 1;
        self.n += 1;
    }
    /// The `q` quantile (bucket midpoint), NaN when empty.
    fn quantile(&self, q: f64) -> f64 {
        if self.n == 0 {
            return f64::NAN;
        }
        let rank = ((q * self.n as f64).ceil() as u64).clamp(1, self.n);
        let mut seen = 0;
        for (i, c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                return Q_MIN * (1.0 + Q_STEP).powf(i as f64 + 0.5);
            }
        }
        f64::NAN
    }
}

fn stopped_by(signal: &str) -> String {
    format!(
        "stopped by {signal}: every stage was shut down, the run's shared memory is removed and no run directory was written (an earlier one at the same place is untouched)"
    )
}

struct RemoveDir(PathBuf);

impl Drop for RemoveDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn drive(
    sup: &mut Sup<'_, '_>,
    out: &Path,
    tracking: Option<OspaSettings>,
    desired: &rfs::desired::Desired,
    recorder_cpus: Vec<usize>,
    on_tick: &mut dyn FnMut(u64, u64),
) -> Result<(RunRecorder, LoopTimes)> {
    let s = sup.s;
    // Stages must be connected before the recorder creates its temporary directory, so a failed
    // start leaves nothing behind either.
    let waited = match sup.connect(&StageId::ALL) {
        Ok(d) => d,
        Err(Fault::Stages(f)) => {
            sup.restart(0, f)?;
            Duration::ZERO
        }
        Err(Fault::Fatal(e)) => return Err(e),
    };
    tracing::debug!("start-up barrier passed after {waited:?}");
    // Initial ids: the plant at tick 0 (built here exactly as the plant process builds it).
    let ids: Vec<u64> = rfs::stages::build::plant(s)?
        .agents()
        .iter()
        .map(|a| a.id)
        .collect();
    let setup = recorder::Setup {
        s,
        run: sup.run,
        tracking,
        desired,
    };
    let rec = RunRecorder::new(s, out, &ids, tracking)?;
    let cfg = sup.cfg.clone();
    let (tx, rx) = recorder::channel();
    std::thread::scope(|scope| {
        let handle = std::thread::Builder::new()
            .name("recorder".into())
            .spawn_scoped(scope, move || {
                recorder::run(setup, &cfg, rec, &recorder_cpus, rx)
            })
            .context("starting the recording thread")?;
        let looped = lock_step(sup, tx, on_tick);
        // The sender is dropped by now: the recorder drains what is queued and returns.
        let recorded = handle
            .join()
            .map_err(|_| anyhow!("the recording thread panicked"))?;
        match (looped, recorded) {
            (Ok(times), Ok(rec)) => Ok((rec, times)),
            // A recorder error makes the loop stop at its next send: report the cause.
            (_, Err(e)) => Err(e),
            (Err(e), Ok(_)) => Err(e),
        }
    })
}

/// What the loop measured, in microseconds.
struct LoopTimes {
    /// Step(k) sent -> every done(k) in.
    round_trips: Quantiles,
    /// The plant finishing tick k after tick k - 1.
    cycles: Quantiles,
    /// Tick k collected -> tick k + 1 collected.
    collects: Quantiles,
    /// First step sent to last tick collected, per tick.
    mean_tick_us: f64,
}

/// Steps the stages tick by tick and hands every completed tick to the recorder.
fn lock_step(
    sup: &mut Sup<'_, '_>,
    mut tx: recorder::Handoff,
    on_tick: &mut dyn FnMut(u64, u64),
) -> Result<LoopTimes> {
    let steps = sup.s.spec.steps as u64;
    let mut round_trips = Quantiles::default();
    let mut cycles = Quantiles::default();
    let mut last_finish: Option<u64> = None;
    let started = Instant::now();
    let mut collects = Quantiles::default();
    let mut last_collect: Option<Instant> = None;
    sup.grant_upto(sup.window - 1)?;
    for k in 0..=steps {
        let dones = sup.complete_tick(k)?;
        let sent = sup
            .in_flight
            .front()
            .map(|f| f.sent)
            .unwrap_or_else(Instant::now);
        let rt = sent.elapsed();
        let mut mix = Mixture::new(sup.s.model.nx())?;
        let (truth, points, controls) = sup.collect(k, &mut mix)?;
        sup.in_flight.pop_front();
        sup.grant_upto(k + sup.window)?;
        // The chain's period: the plant finishing tick k after tick k - 1.
        let finish = dones[StageId::Plant as usize].finished_ns;
        if let Some(prev) = last_finish
            && finish > prev
        {
            cycles.add((finish - prev) as f64 * 1e-3);
        }
        last_finish = Some(finish);
        round_trips.add(rt.as_secs_f64() * 1e6);
        let now = Instant::now();
        if let Some(prev) = last_collect {
            collects.add(now.duration_since(prev).as_secs_f64() * 1e6);
        }
        last_collect = Some(now);
        let f = &dones[StageId::Filter as usize];
        let c = &dones[StageId::Controller as usize];
        let data = recorder::TickData {
            k,
            truth,
            est: Estimate {
                mixture: mix,
                points,
                expected_count: f.values[0],
            },
            ctrl: ControlStep {
                controls,
                distance: c.values[0],
                effort: c.values[1],
                iterations: c.iterations,
                objective: c.values[2],
            },
            dones,
            round_trip: rt,
        };
        if tx.push(data).is_err() {
            bail!("the recording thread stopped at tick {k}");
        }
        on_tick(k, steps);
    }
    if tx.flush().is_err() {
        bail!("the recording thread stopped at the end of the run");
    }
    Ok(LoopTimes {
        round_trips,
        cycles,
        collects,
        mean_tick_us: started.elapsed().as_secs_f64() * 1e6 / (steps + 1) as f64,
    })
}
