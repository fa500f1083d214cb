//! The multi-process pipeline: the same loop as `rfs::run::run_in_process`, run as four stage
//! processes (plant, sensor, filter, controller) stepped tick by tick over iceoryx2.
//!
//! # Topics
//! Services `rfs/<run>/<topic>` under the iceoryx2 prefix `rfs_<run>_`. Who writes each topic,
//! who reads it and whom it wakes is declared once, in `wire::topology::ROUTES`; the barrier's
//! counts, the QoS limits, the stepped stages and the first stage of a tick derive from it. The
//! control topics: `step` (supervisor -> stages: `StepCommand`), `done` (stages -> supervisor:
//! `DoneReport`), `snapshot` and `restore` (bytes), the `heartbeat` event (every stage, every
//! 100 ms) and one doorbell per stage; `summary`, `targets` and `info` feed the monitors.
//!
//! # Files
//! [`procs`] (the stage processes), [`barrier`] (ports and the start-up barrier), [`stepping`]
//! (granting ticks, done reports, collecting outputs), [`recovery`] (health, restarts,
//! restores), [`faults`] (fault injection); this file holds the run itself.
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
//! ([`crate::recorder`]), which writes it through the same `record_of` and `RunRecorder` as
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
use rfs::Mixture;
use rfs::lmb::Label;
use rfs::run::closed_loop::{OspaSettings, RunRecorder};
use rfs::run::summary::LogHistogram;
use rfs::run::{RunOutcome, TickObserver};
use rfs::scenario::Scenario;
use rfs::stages::estimator::Labeled;
use rfs::stages::{Agent, ControlStep, Estimate};
use serde_json::json;
use wire::convert::{read_agents, read_controls, read_points};
use wire::tick::{encode_restore, recv_tick};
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
    /// The file format of the run directory's tables (`--format`).
    pub tables: std::sync::Arc<dyn rfs::run::tables::TableFormat>,
    /// Relay the run over Zenoh, with a stage on another host or not (`--zenoh`, `--remote`).
    pub remote: Option<remote::Remote>,
}

/// How often the supervisor looks for dead and stalled stages (also while ticks run fast).
const HEALTH_PERIOD: Duration = Duration::from_millis(100);

/// Why an exchange with the stages did not complete.
enum ExchangeFailure {
    /// These stages died or stalled: restart them and redo the tick.
    Stages(Vec<(StageId, String)>),
    /// Stop the run.
    Fatal(anyhow::Error),
}

impl From<WireError> for ExchangeFailure {
    fn from(e: WireError) -> Self {
        ExchangeFailure::Fatal(e.into())
    }
}

impl From<anyhow::Error> for ExchangeFailure {
    fn from(e: anyhow::Error) -> Self {
        ExchangeFailure::Fatal(e)
    }
}

mod barrier;
mod faults;
mod procs;
mod recovery;
mod remote;
mod stepping;

/// A stage failed in a way a restart would repeat (its exit status
/// [`wire::stage::EXIT_DETERMINISTIC`]): the run stops without retrying it, and the supervisor
/// exits with that status too.
#[derive(Debug)]
pub struct NotRetried(pub String);

impl std::fmt::Display for NotRetried {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for NotRetried {}

use barrier::SupervisorPorts;
pub use faults::parse_fault;
use procs::Procs;
pub use remote::Remote;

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

/// The filter's expected count and count variance from its done report of the tick.
fn filter_report(dones: &[DoneReport]) -> Result<(f64, f64)> {
    match dones[StageId::Filter as usize].report() {
        Some(StageReport::Filter {
            expected_count,
            count_variance,
            ..
        }) => Ok((expected_count, count_variance)),
        other => bail!("the filter's done report is not a filter's: {other:?}"),
    }
}

/// The controller's step of the tick: its `controls` and the values of its done report.
fn control_step(dones: &[DoneReport], controls: Vec<f64>) -> Result<ControlStep> {
    match dones[StageId::Controller as usize].report() {
        Some(StageReport::Controller {
            distance,
            effort,
            objective,
            braked,
            iterations,
        }) => Ok(ControlStep {
            controls,
            distance,
            effort,
            iterations,
            objective,
            braked,
        }),
        other => bail!("the controller's done report is not a controller's: {other:?}"),
    }
}

/// How many ticks the stages may run ahead of what the supervisor has collected: `requested`
/// (`--window`), 1 by default. Measured on this project's VMs (BENCHMARKS.md), running ahead
/// buys no throughput: it takes the supervisor out of the chain but wakes it across CPUs, which
/// costs the waking stage about as much as the supervisor's hop in lock-step.
fn window_for(requested: Option<u64>) -> u64 {
    requested.unwrap_or(1).clamp(1, MAX_WINDOW as u64)
}

/// Truth, extracted points and controls of one tick.
/// What [`Sup::collect`] reads of a tick: the truth, the point estimates, the controls and, from
/// a labeled filter, the points' labels and existences.
type CollectedTick = (
    Vec<Agent>,
    Vec<Vec<f64>>,
    Vec<f64>,
    Option<(Vec<[u64; 2]>, Vec<f64>)>,
);

/// The supervisor's side of a running pipeline: its ports and channels (borrowed for the run, `'a`;
/// the done waiter's attachment, `'w`), the stage processes, and where the lock-step stands (the
/// granted ticks in flight, the committed snapshots for restores). Its methods are in `stepping.rs`
/// (granting and collecting ticks), `recovery.rs` (restarts and restores), `barrier.rs` (the
/// start-up barrier) and `faults.rs` (the fault injectors).
struct Sup<'a, 'w> {
    /// Every stage's doorbell (factories, for the barrier) and the notifiers ringing them.
    bells: &'a [Doorbell],
    ringers: &'a [wire::iox::Notifier],
    /// The done listener attached to the supervisor's waiter.
    done_wait: &'a Attached<'w, 'w>,
    s: &'a Scenario,
    opts: &'a Options,
    run: RunId,
    cfg: wire::iox::Config,
    node: &'a wire::iox::Node,
    ch: &'a RunChannels,
    ports: &'a SupervisorPorts,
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

/// Runs scenario `s` as a pipeline into `out`. `on_tick(k, steps)` after every recorded tick.
pub fn run_pipeline(
    s: &Scenario,
    out: &Path,
    opts: &Options,
    on_tick: &mut dyn FnMut(u64, u64),
    observer: Option<Box<dyn TickObserver>>,
) -> Result<RunOutcome> {
    let wall = Instant::now();
    // SIGINT/SIGTERM from here on stop the run at the next check and its guards remove what it
    // made; without the handlers yet, a signal in the start-up would kill the process and leave
    // the stage scenario directory behind (a soak's SIGTERM as a lap starts).
    wire::signals::install();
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
    wire::cleanup::write_pid_file(&tmp).with_context(|| format!("writing {}", tmp.display()))?;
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

    let perfect = s.is_perfect_information();
    let tracking = (!perfect).then(|| OspaSettings::of(s));
    let desired = s
        .desired()
        .ok_or_else(|| anyhow!("{}: the scenario has no [desired] section", s.file))?;
    let steps = s.spec.steps as u64;

    let node = create_node(&cfg, wire::SUPERVISOR_NODE)?;
    let ch = RunChannels::open(&node, run, OpenMode::OpenOrCreate)?;
    let bells: Vec<Doorbell> = StageId::ALL
        .into_iter()
        .map(|st| open_doorbell(&node, run, st, OpenMode::OpenOrCreate))
        .collect::<std::result::Result<_, _>>()?;
    let ringers: Vec<wire::iox::Notifier> = bells
        .iter()
        .map(Doorbell::notifier)
        .collect::<std::result::Result<_, _>>()?;
    let ports = SupervisorPorts {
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
    let _monitor_relay = remote::monitor_relay(opts.remote.as_ref(), run, &scenario_file)?;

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
            cpus: placement.clone(),
            agents: capacity.agents,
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
            remote: opts.remote.clone(),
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
    let result = drive(
        &mut sup,
        out,
        tracking,
        &desired,
        placement.others,
        on_tick,
        observer,
    );
    // Stop every stage (also after an error or a signal), then let the guards remove the run.
    for _ in 0..2 {
        let mut cmd = StepCommand::new(run.0, steps, StepKind::Shutdown);
        cmd.seq = sup.next_seq();
        let _ = ports.step.send(&cmd);
    }
    let _ = sup.ring(&StageId::ALL);
    if wire::signals::stop_signal().is_some() {
        // A stage inside a long solve reads the Shutdown only after it: SIGTERM ends the solve
        // within milliseconds (rfs::stop), so a stopped run ends well within a second.
        for st in StageId::ALL {
            sup.procs.signal(st, libc::SIGTERM, &sup.cfg);
        }
    }
    sup.procs.reap(Duration::from_secs(3));
    let restarts = sup.procs.restarts;
    let sup_window = sup.window;
    let events = std::mem::take(&mut sup.events);
    drop(sup);
    let (rec, times, rtiming) = result?;
    let LoopTimes {
        round_trips,
        cycles,
        collects,
        mean_tick_us,
    } = times;
    let q = quantile_us;
    let (co_med, co_p99) = (q(&collects, 0.5), q(&collects, 0.99));
    let (rt_med, rt_p99) = (q(&round_trips, 0.5), q(&round_trips, 0.99));
    let (cy_med, cy_p99) = (q(&cycles, 0.5), q(&cycles, 0.99));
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
            // Tick k collected -> its records written by the recording thread.
            "recorder_lag_ms": {
                "median": rtiming.lag.quantile(0.5),
                "p99": rtiming.lag.quantile(0.99),
                "max": rtiming.lag.quantile(1.0),
            },
        },
        "timing": { "stage_ms": rtiming.stages.json() },
    });
    let outcome = rec.finish(s, "pipeline", wall.elapsed().as_secs_f64(), extra)?;
    Ok(outcome)
}

/// The `q` quantile of durations recorded in ms, in us (NaN when nothing was recorded, which the
/// summary writes as null).
fn quantile_us(h: &LogHistogram, q: f64) -> f64 {
    if h.is_empty() {
        f64::NAN
    } else {
        h.quantile(q) * 1e3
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
    observer: Option<Box<dyn TickObserver>>,
) -> Result<(RunRecorder, LoopTimes, recorder::Timing)> {
    let s = sup.s;
    // Stages must be connected before the recorder creates its temporary directory, so a failed
    // start leaves nothing behind either.
    let waited = match sup.connect(&StageId::ALL) {
        Ok(d) => d,
        Err(ExchangeFailure::Stages(f)) => {
            sup.restart(0, f)?;
            Duration::ZERO
        }
        Err(ExchangeFailure::Fatal(e)) => return Err(e),
    };
    tracing::debug!("start-up barrier passed after {waited:?}");
    let setup = recorder::Setup {
        s,
        run: sup.run,
        tracking,
        desired,
    };
    let mut rec = RunRecorder::new_as(s, out, tracking, sup.opts.tables.clone())?;
    if let Some(o) = observer {
        rec.observe(o);
    }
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
            (Ok(times), Ok((rec, timing))) => Ok((rec, times, timing)),
            // A recorder error makes the loop stop at its next send: report the cause.
            (_, Err(e)) => Err(e),
            (Err(e), Ok(_)) => Err(e),
        }
    })
}

/// What the loop measured, in microseconds.
struct LoopTimes {
    /// Step(k) sent -> every done(k) in.
    round_trips: LogHistogram,
    /// The plant finishing tick k after tick k - 1.
    cycles: LogHistogram,
    /// Tick k collected -> tick k + 1 collected.
    collects: LogHistogram,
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
    let mut round_trips = LogHistogram::default();
    let mut cycles = LogHistogram::default();
    let mut last_finish: Option<u64> = None;
    let started = Instant::now();
    let mut collects = LogHistogram::default();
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
        let (truth, points, controls, labels) = sup.collect(k, &mut mix)?;
        sup.in_flight.pop_front();
        sup.grant_upto(k + sup.window)?;
        // The chain's period: the plant finishing tick k after tick k - 1.
        let finish = dones[StageId::Plant as usize].finished_ns;
        if let Some(prev) = last_finish
            && finish > prev
        {
            cycles.add((finish - prev) as f64 * 1e-6);
        }
        last_finish = Some(finish);
        round_trips.add(rt.as_secs_f64() * 1e3);
        let now = Instant::now();
        if let Some(prev) = last_collect {
            collects.add(now.duration_since(prev).as_secs_f64() * 1e3);
        }
        last_collect = Some(now);
        let (expected_count, count_variance) = filter_report(&dones)?;
        let ctrl = control_step(&dones, controls)?;
        let data = recorder::TickData {
            k,
            truth,
            est: Estimate {
                mixture: mix,
                points,
                expected_count,
                labeled: labels.map(|(l, r)| Labeled {
                    labels: l
                        .iter()
                        .map(|l| Label {
                            birth: l[0],
                            index: l[1] as u32,
                        })
                        .collect(),
                    existence: r,
                    variance: count_variance,
                }),
            },
            ctrl,
            dones,
            round_trip: rt,
            collected: now,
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
