//! The common shell of a stage process: connect to a run, wait for commands without spinning,
//! step, publish, report, restore, send heartbeats, leave when the supervisor is gone.
//!
//! A stage binary supplies a [`StageLogic`] (its library stage) and calls [`stage_main`]; the
//! runner opens the stage's ports from the topology ([`crate::ports::Ports`]), waits on the inputs
//! that wake it and wakes the readers of its outputs. The protocol, from the stage's side:
//! - `Step(k, seq)` whose mask includes the stage: forget anything collected for an earlier
//!   attempt of a tick and work on tick `k` (poll inputs until all of tick `k` arrived, compute,
//!   publish outputs and, if the state changed, a snapshot), then `done(k, seq)`.
//! - `Restore(k, seq, stage)`: abandon the current tick, restore the state carried by the restore
//!   topic's blob for this stage and tick `k` (empty blob: the initial state), then `done(k, seq)`.
//! - `Shutdown`: exit 0. SIGINT/SIGTERM: exit 0 as well.
//! - No command for [`IDLE_CHECK`] and no supervisor node alive: exit with an error.
//!
//! A heartbeat thread with a node of its own ([`crate::heartbeat`]) notifies the run's heartbeat
//! service every [`HEARTBEAT_PERIOD`](crate::heartbeat::HEARTBEAT_PERIOD), so the supervisor
//! tells a stopped process from a long tick. It beats only while the main thread is alive too:
//! when the main thread has been computing a tick (inside [`StageLogic::process`] or
//! [`StageLogic::restore`]) without using any CPU time for
//! [`HUNG_AFTER`](crate::heartbeat::HUNG_AFTER) (blocked: a deadlock, a wait that never ends),
//! the beats stop and the supervisor treats the stage as stalled. A main thread that spins forever uses CPU and looks like a long tick.

use std::collections::VecDeque;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use iceoryx2::config::Config;
use iceoryx2::prelude::*;

use crate::convert::check_step;
use crate::error::{Result, WireError};
pub use crate::error::{StageError, StageResult};
use crate::heartbeat::{MainThread, spawn_heartbeat};
use crate::payload::{DoneReport, DoneStatus, Header, StageId, StageReport, StepKind};
use crate::service::retry_open;
use crate::service::{
    BlobChannel, DoneChannel, OpenMode, ReaderKind, RunId, Sender, StepChannel, Svc, open_done,
    open_restore, open_snapshot, open_step,
};
use crate::sync::{Waiter, Wake};

pub use crate::ports::{Inputs, Outputs, Ports};

/// Tick and sequence number of the "hello" done report a stage sends once all its ports exist
/// (the supervisor waits for it after a start or restart: port counts alone may still include a
/// dead predecessor's ports until its resources are cleaned up).
pub const HELLO: u64 = u64::MAX;

/// Test hook: the tick at which the main thread hangs inside `poll` (set by the supervisor's
/// hidden `--hang-at` on a stage's first start only).
pub const HANG_AT_ENV: &str = "RFS_FAULT_HANG_AT";
/// How long a stage waits without any event before it checks that its supervisor still lives.
pub const IDLE_CHECK: Duration = Duration::from_millis(500);

/// What a stage produced for one tick.
#[derive(Debug, Clone, Default)]
pub struct Outcome {
    /// The stage's report for its done report ([`DoneReport::set_report`]).
    pub report: StageReport,
    /// The state after the tick, encoded, when it changed (published before done).
    pub snapshot: Option<Vec<u8>>,
}

/// A stage's behaviour, free of transport: like a task of a dataflow runtime it gets the tick's
/// typed inputs and publishes typed outputs. The runner owns the ports ([`Ports`], opened from the
/// topology): it waits on the inputs that wake the stage, reads every input of the tick
/// ([`Inputs`]) and, once the logic has published ([`Outputs`]) and the tick's snapshot and done
/// report are sent, wakes the readers of the outputs ([`Ports::wake`]), so the chain goes on only
/// when everything this stage owes the supervisor is in, and only just before the stage blocks
/// (the stage it wakes does not pre-empt it).
pub trait StageLogic {
    /// Outputs due as tick `k` begins, before any input arrives (the plant announces the truth
    /// of a tick that the tick before did not).
    fn start(&mut self, _k: u64, _out: &mut Outputs) -> StageResult<()> {
        Ok(())
    }
    /// Tick `k` on its inputs (every input the topology gives this stage is in): compute and
    /// publish through `out`.
    fn process(&mut self, k: u64, input: &Inputs, out: &mut Outputs) -> StageResult<Outcome>;
    /// Restore the state for running tick `tick` next from `state` (empty: the initial state).
    fn restore(&mut self, tick: u64, state: &[u8], out: &mut Outputs) -> StageResult<()>;
}

/// The runner's side of a stage's data: its ports, the inputs gathered so far, its outputs.
struct Io<'a> {
    ports: &'a Ports,
    inputs: Inputs,
    out: Outputs<'a>,
}

/// A stage's connection to its run.
pub struct StageCtx {
    /// The run.
    pub run: RunId,
    /// This stage.
    pub stage: StageId,
    /// The run's iceoryx2 config.
    pub cfg: Config,
    /// This process's node.
    pub node: Node<Svc>,
    /// Sizes and dimensions of the ports (the most one tick of the scenario can put on each
    /// buffer, the snapshot's included).
    pub sizing: crate::ports::Sizing,
    step: StepChannel,
    done: DoneChannel,
    restore: BlobChannel,
    snapshot: BlobChannel,
    hb_stop: Arc<AtomicBool>,
    /// Set while the main thread computes (poll, restore), read by the heartbeat.
    busy: Arc<AtomicBool>,
    hb_thread: Option<std::thread::JoinHandle<()>>,
}

impl Drop for StageCtx {
    fn drop(&mut self) {
        self.hb_stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.hb_thread.take() {
            let _ = t.join();
        }
    }
}

impl StageCtx {
    /// Connects `stage` to `run`: creates the node, opens (never creates) the control topics,
    /// starts the heartbeat.
    pub fn connect(run: RunId, stage: StageId, sizing: crate::ports::Sizing) -> Result<Self> {
        let cfg = run.config()?;
        let node = crate::service::create_node(&cfg, stage.name())?;
        let step = retry_open("connect", || open_step(&node, run, OpenMode::OpenOnly))?;
        let done = retry_open("connect", || open_done(&node, run, OpenMode::OpenOnly))?;
        let restore = retry_open("connect", || open_restore(&node, run, OpenMode::OpenOnly))?;
        let snapshot = retry_open("connect", || open_snapshot(&node, run, OpenMode::OpenOnly))?;
        let hb_stop = Arc::new(AtomicBool::new(false));
        let busy = Arc::new(AtomicBool::new(false));
        let hb_thread = Some(spawn_heartbeat(
            run,
            stage,
            cfg.clone(),
            hb_stop.clone(),
            MainThread::current(busy.clone()),
        )?);
        Ok(Self {
            run,
            stage,
            cfg,
            node,
            sizing,
            step,
            done,
            restore,
            snapshot,
            hb_stop,
            busy,
            hb_thread,
        })
    }
}

/// Runs the stage until shutdown. Returns `Ok` on a shutdown command or signal.
pub fn run_stage<L: StageLogic + ?Sized>(
    ctx: &StageCtx,
    ports: &Ports,
    logic: &mut L,
) -> Result<()> {
    let mut io = Io {
        ports,
        inputs: Inputs::new(ctx.sizing.nx).map_err(|e| WireError::Config {
            problem: e.to_string(),
        })?,
        out: Outputs::new(ports),
    };
    let io = &mut io;
    let run = ctx.run;
    let me = ctx.stage;
    // Commands are read from the step topic without its wake-up; the supervisor rings this
    // stage's doorbell when it must wake (the first stage of a tick whose input is out already;
    // restore and shutdown).
    let steps: crate::Reader<crate::StepCommand, ()> = ctx.step.reader(ReaderKind::Pipeline)?;
    let bell = crate::service::open_doorbell(&ctx.node, run, me, OpenMode::OpenOnly)?;
    let bell_listener = bell.listener()?;
    let restore = ctx.restore.reader(ReaderKind::Pipeline)?;
    let done: Sender<DoneReport, ()> = ctx.done.sender()?;
    let snapshot: Sender<[u8], Header> = ctx
        .snapshot
        .sender(4096)?
        .with_capacity(ctx.sizing.capacity.snapshot_bytes);
    let waiter = Waiter::new()?;
    let mut attached = vec![waiter.attach(&bell_listener, bell.name())?];
    for l in ports.listeners() {
        attached.push(waiter.attach(l, "input")?);
    }
    let mut cmds = Commands {
        queue: VecDeque::new(),
        current: None,
        started: false,
        idle_since: Instant::now(),
        trace: std::env::var_os("RFS_STAGE_TRACE").is_some(),
    };
    let mut backoff = Duration::from_micros(250);
    // Wake-ups still due for a finished tick: the next stage's (`Some(next)`, see
    // `Ports::wake`) and, for the stage that ends the chain, the supervisor's.
    let mut pending_wake: Option<bool> = None;
    let mut wake_supervisor = false;
    let mut hello = DoneReport::new(run.0, HELLO, me, DoneStatus::Ok);
    hello.seq = HELLO;
    hello.values[0] = f64::from(std::process::id());
    done.send(&hello)?;
    let hang_at: Option<u64> = std::env::var(HANG_AT_ENV).ok().and_then(|v| v.parse().ok());
    if cmds.trace {
        eprintln!("{}[{}]: ready", me.name(), std::process::id());
    }
    let ctl = CommandPorts {
        ctx,
        steps: &steps,
        restore: &restore,
        done: &done,
    };
    loop {
        if ctl.read(&mut cmds, io, logic)? {
            return Ok(());
        }
        if cmds.current.is_none()
            && let Some(step) = cmds.queue.pop_front()
        {
            backoff = Duration::from_micros(250);
            io.inputs.begin(ports);
            cmds.started = false;
            cmds.current = Some(step);
        }
        if let Some(step) = cmds.current {
            let k = step.tick;
            let t0 = Instant::now();
            ctx.busy.store(true, Ordering::Relaxed);
            if hang_at == Some(k) {
                // Test hook: the main thread blocks for good inside the tick.
                loop {
                    std::thread::sleep(Duration::from_secs(3600));
                }
            }
            let polled = (|| -> StageResult<Option<Outcome>> {
                if !cmds.started {
                    cmds.started = true;
                    logic.start(k, &mut io.out)?;
                }
                if !io.inputs.poll(ports, k)? {
                    return Ok(None);
                }
                logic.process(k, &io.inputs, &mut io.out).map(Some)
            })();
            ctx.busy.store(false, Ordering::Relaxed);
            match polled {
                Ok(Some(out)) => {
                    if let Some(b) = &out.snapshot {
                        let mut h = Header::new(run.0, k + 1, 1, b.len());
                        h.flags = me as u32;
                        snapshot.publish_slice(h, b)?;
                    }
                    cmds.current = None;
                    let took = t0.elapsed();
                    if me == crate::topology::chain_end() {
                        // The plant ends the chain; its done goes to the supervisor, which is
                        // not what `wake` wakes. If the next tick is granted already, the plant
                        // wakes its first reader (below, before it blocks) and says so in its
                        // done report: then the supervisor does not (exactly one of the two
                        // does). Only a step that asks for it has the report wake the supervisor.
                        if ctl.read(&mut cmds, io, logic)? {
                            return Ok(());
                        }
                        let next = cmds.queue.front().is_some_and(|s| s.tick == k + 1);
                        ctl.report(&step, DoneStatus::Ok, &out, took, true, next)?;
                        pending_wake = Some(next);
                        wake_supervisor |= step.wake;
                    } else {
                        // Done before the wake-up: whoever the chain reaches next finds this
                        // report in.
                        ctl.report(&step, DoneStatus::Ok, &out, took, true, false)?;
                        pending_wake = Some(false);
                    }
                    continue;
                }
                Ok(None) => {}
                Err(e) => {
                    eprintln!("{}: tick {k}: {e}", me.name());
                    ctl.report(
                        &step,
                        DoneStatus::Failed,
                        &Outcome::default(),
                        Duration::ZERO,
                        false,
                        false,
                    )?;
                    cmds.current = None;
                    continue;
                }
            }
        }
        // Inputs that are causally earlier than the one a stage listens to are read without a
        // wake-up; should one still be missing, a short, growing timeout polls again.
        let timeout = if cmds.current.is_some() {
            backoff = (backoff * 2).min(IDLE_CHECK);
            backoff
        } else {
            backoff = Duration::from_micros(250);
            IDLE_CHECK
        };
        // Wake-ups go out as the last thing before blocking: whoever they wake (on this CPU)
        // then does not pre-empt a stage that still has its loop to finish.
        if let Some(next) = pending_wake.take() {
            ports.wake(next)?;
        }
        if wake_supervisor {
            wake_supervisor = false;
            done.notify()?;
        }
        match waiter.wait_and_drain(&attached, timeout)? {
            Wake::Ready(_) => {}
            Wake::TimedOut => {
                if cmds.current.is_none()
                    && cmds.queue.is_empty()
                    && cmds.idle_since.elapsed() >= IDLE_CHECK
                    // A node list that cannot be read is no proof the supervisor is gone.
                    && !crate::sync::supervisor_alive(&ctx.cfg).unwrap_or(true)
                {
                    return Err(WireError::Interrupted {
                        what: format!(
                            "{}: the supervisor of run {:016x} is gone",
                            me.name(),
                            run.0
                        ),
                    });
                }
            }
            Wake::Interrupted | Wake::Terminated => return Ok(()),
        }
    }
}

/// A granted step: the tick, the command's sequence number, whether the plant's done wakes the
/// supervisor.
#[derive(Debug, Clone, Copy)]
struct Step {
    tick: u64,
    seq: u64,
    wake: bool,
}

/// The steps granted and not yet done, in order, and the one being worked on.
struct Commands {
    queue: VecDeque<Step>,
    current: Option<Step>,
    /// Whether the current step's [`StageLogic::start`] ran.
    started: bool,
    idle_since: Instant,
    trace: bool,
}

/// The stage's command and report ports.
struct CommandPorts<'a> {
    ctx: &'a StageCtx,
    steps: &'a crate::Reader<crate::StepCommand, ()>,
    restore: &'a crate::Reader<[u8], Header>,
    done: &'a Sender<DoneReport, ()>,
}

impl CommandPorts<'_> {
    /// Sends the done report answering `step`.
    fn report(
        &self,
        step: &Step,
        status: DoneStatus,
        out: &Outcome,
        took: Duration,
        quiet: bool,
        woke_next: bool,
    ) -> Result<()> {
        let mut r = DoneReport::new(self.ctx.run.0, step.tick, self.ctx.stage, status);
        if woke_next {
            r.flags |= crate::payload::DONE_WOKE_NEXT;
        }
        r.seq = step.seq;
        r.latency_ns = took.as_nanos() as u64;
        r.finished_ns = crate::payload::monotonic_ns();
        r.set_report(&out.report);
        if status == DoneStatus::Failed {
            r.error_code = 1;
        }
        if quiet && status == DoneStatus::Ok {
            self.done.send_quiet(&r).map(|_| ())
        } else {
            self.done.send(&r).map(|_| ())
        }
    }

    /// Reads every pending command: steps for this stage join the queue; a restore abandons the
    /// queue and the tick in progress (they belong to the attempt being undone) and is carried
    /// out at once. True on shutdown.
    fn read<L: StageLogic + ?Sized>(
        &self,
        cmds: &mut Commands,
        io: &mut Io,
        logic: &mut L,
    ) -> Result<bool> {
        let (run, me) = (self.ctx.run, self.ctx.stage);
        while let Some(cmd) = self.steps.try_recv()? {
            cmds.idle_since = Instant::now();
            if cmds.trace {
                eprintln!(
                    "{}[{}]: command kind {} tick {} seq {} arg {}",
                    me.name(),
                    std::process::id(),
                    cmd.kind,
                    cmd.tick,
                    cmd.seq,
                    cmd.arg
                );
            }
            match check_step(self.steps.name(), &cmd, &crate::Expect::any_tick(run.0))? {
                StepKind::Shutdown => return Ok(true),
                StepKind::Snapshot => {}
                StepKind::Restore => {
                    if !cmd.targets(me) {
                        continue;
                    }
                    cmds.queue.clear();
                    cmds.current = None;
                    self.restore(&cmd, io, logic)?;
                }
                StepKind::Step => {
                    if cmd.targets(me) {
                        cmds.queue.push_back(Step {
                            tick: cmd.tick,
                            seq: cmd.seq,
                            wake: cmd.wakes_supervisor(),
                        });
                    }
                }
            }
        }
        Ok(false)
    }

    /// Restores the state `cmd` asks for from this stage's blob and reports.
    fn restore<L: StageLogic + ?Sized>(
        &self,
        cmd: &crate::StepCommand,
        io: &mut Io,
        logic: &mut L,
    ) -> Result<()> {
        let (run, me) = (self.ctx.run, self.ctx.stage);
        let mut blob = None;
        while let Some(s) = self.restore.try_recv_raw()? {
            let h = s.user_header();
            if h.run_id == run.0 && h.flags == me as u32 && h.tick == cmd.tick {
                crate::validate(
                    self.restore.name(),
                    h,
                    s.payload(),
                    &crate::Expect::tick(run.0, cmd.tick),
                )?;
                blob = Some(s.payload().to_vec());
            }
        }
        let t0 = Instant::now();
        self.ctx.busy.store(true, Ordering::Relaxed);
        let result = match blob {
            Some(b) => (|| -> StageResult<()> {
                let (prev, state) = crate::tick::decode_restore(&b)?;
                io.inputs.restored(io.ports, cmd.tick, prev);
                logic.restore(cmd.tick, state, &mut io.out)
            })(),
            None => Err(StageError::Mismatch(format!(
                "{}: no restore blob for tick {}",
                self.restore.name(),
                cmd.tick
            ))),
        };
        self.ctx.busy.store(false, Ordering::Relaxed);
        let step = Step {
            tick: cmd.tick,
            seq: cmd.seq,
            wake: true,
        };
        match result {
            Ok(()) => self.report(
                &step,
                DoneStatus::Ok,
                &Outcome::default(),
                t0.elapsed(),
                false,
                false,
            ),
            Err(e) => {
                eprintln!("{}: restore for tick {} failed: {e}", me.name(), cmd.tick);
                self.report(
                    &step,
                    DoneStatus::Failed,
                    &Outcome::default(),
                    t0.elapsed(),
                    false,
                    false,
                )
            }
        }
    }
}

/// The arguments every stage takes, standalone (`plant --scenario FILE --run ID`) or through the
/// supervisor's own executable (`supervisor stage plant --scenario FILE --run ID`).
#[derive(clap::Args, Debug, Clone)]
pub struct StageArgs {
    /// The resolved scenario file the supervisor wrote for this run.
    #[arg(long, value_name = "FILE")]
    pub scenario: std::path::PathBuf,
    /// The run id (16 hex digits) printed by `supervisor run --attach`.
    #[arg(long, value_name = "RUN_ID", env = crate::RUN_ENV)]
    pub run: String,
}

/// `main` of a standalone stage binary: clap parsing (`--help`, `--version`) and [`stage_main`]'s
/// work through `run`, the stage crate's library entry point.
pub fn standalone_main(
    stage: StageId,
    run: fn(StageArgs) -> std::process::ExitCode,
) -> std::process::ExitCode {
    use clap::{Args, FromArgMatches};
    let cmd = clap::Command::new(stage.name())
        .version(env!("CARGO_PKG_VERSION"))
        .about(format!(
            "rfs-swarm {} stage: normally started by `supervisor run`; start it by hand for \
             `supervisor run --attach`, which prints this command line",
            stage.name()
        ));
    let m = StageArgs::augment_args(cmd).get_matches();
    match StageArgs::from_arg_matches(&m) {
        Ok(a) => run(a),
        Err(e) => e.exit(),
    }
}

/// Logs of a stage process: `RUST_LOG` (default `warn`) to stderr, which the supervisor reads
/// and forwards line by line with the stage's name; colour only on a terminal.
fn init_stage_logs() {
    use std::io::IsTerminal;
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| {
        tracing_subscriber::EnvFilter::new(crate::logs::default_filter("warn"))
    });
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .without_time()
        .try_init();
    crate::iceoryx_logs_to_tracing();
}

/// The whole work of a stage process: load the scenario, build the stage with `build`, connect
/// and run. Errors go to stderr as one line naming the stage; the exit code is 1 on error.
pub fn stage_main<L: StageLogic>(
    stage: StageId,
    args: StageArgs,
    build: impl FnOnce(&rfs::scenario::Scenario) -> StageResult<L>,
) -> std::process::ExitCode {
    // The runner is compiled once, here, for `dyn StageLogic`: generic over `L` it was compiled
    // again in each of the four stage crates (about 10 CPU s each; one virtual call per tick).
    let mut build = Some(build);
    stage_main_dyn(stage, args, &mut |s| {
        let build = build.take().expect("a stage is built once");
        Ok(Box::new(build(s)?))
    })
}

/// [`stage_main`] for a logic behind `dyn`.
#[allow(clippy::type_complexity)]
fn stage_main_dyn<'a>(
    stage: StageId,
    args: StageArgs,
    build: &mut dyn FnMut(&rfs::scenario::Scenario) -> StageResult<Box<dyn StageLogic + 'a>>,
) -> std::process::ExitCode {
    init_stage_logs();
    // A failure that a restart would repeat (the scenario, a buffer too small) exits with
    // EXIT_DETERMINISTIC, so the supervisor stops the run instead of retrying it.
    let result = (|| -> std::result::Result<(), StageFailure> {
        let run = RunId::parse(&args.run).map_err(StageFailure::repeats)?;
        let s =
            rfs::scenario::Scenario::load(&args.scenario, &[]).map_err(StageFailure::repeats)?;
        let capacity = rfs::stages::Capacity::of(&s).map_err(StageFailure::repeats)?;
        // The logic first: a scenario it rejects fails the same way on every restart.
        let mut logic = build(&s).map_err(StageFailure::repeats)?;
        let sizing = crate::ports::Sizing {
            initial_agents: s.initial.len(),
            capacity,
            nx: s.model.nx(),
            nz: s.model.position_indices.len(),
            nu: s.model.nu(),
        };
        let ctx = StageCtx::connect(run, stage, sizing).map_err(StageFailure::transient)?;
        let io = Ports::open(&ctx.node, run, stage, s.is_perfect_information(), sizing)
            .map_err(StageFailure::transient)?;
        run_stage(&ctx, &io, &mut *logic).map_err(|e| StageFailure {
            deterministic: matches!(e, WireError::CountOverCapacity { .. }),
            message: e.to_string(),
        })
    })();
    // A stage that outlives every other process of its run (started by hand with no supervisor,
    // or the last one out) removes what its node left, down to the prefix's management segment;
    // while any other node of the run lives this does nothing.
    if let Ok(run) = RunId::parse(&args.run)
        && let Ok(cfg) = run.config()
    {
        let _ = crate::sync::remove_run(&cfg);
    }
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(f) => {
            // Not eprintln!: stderr is the supervisor's pipe, which may be gone.
            use std::io::Write;
            let _ = writeln!(std::io::stderr(), "{}: error: {}", stage.name(), f.message);
            if f.deterministic {
                std::process::ExitCode::from(EXIT_DETERMINISTIC)
            } else {
                std::process::ExitCode::FAILURE
            }
        }
    }
}

/// Why a stage process ended, and whether a restart would end the same way.
struct StageFailure {
    /// The same inputs fail the same way (the scenario, a buffer too small): the supervisor stops
    /// the run instead of restarting the stage.
    deterministic: bool,
    message: String,
}

impl StageFailure {
    fn repeats(e: impl std::fmt::Display) -> Self {
        Self {
            deterministic: true,
            message: e.to_string(),
        }
    }

    fn transient(e: impl std::fmt::Display) -> Self {
        Self {
            deterministic: false,
            message: e.to_string(),
        }
    }
}

/// Exit status of a stage whose failure a restart would repeat (bad scenario, over capacity).
pub const EXIT_DETERMINISTIC: u8 = 3;
