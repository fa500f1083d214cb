//! The supervisor's recording thread: turns every completed tick into the run directory's records
//! (its `TickOutputs::collected`, then the same `record_of` and `RunRecorder` as the in-process loop) and into the monitors' feed
//! (`summary`, `targets`; the stepping thread publishes `info` before the stages start).
//!
//! It runs beside the lock-step thread so that recording tick k never delays tick k + 1: the
//! lock-step thread and the stages share one CPU (see [`crate::affinity`]), this thread runs on
//! the others. Ticks arrive in order, in batches through a bounded channel: waking a thread on
//! another vCPU costs the waker tens of microseconds on this project's VMs, so the lock-step thread hands
//! over at most every [`HANDOFF_PERIOD`] (every tick when ticks are slower). When the recorder
//! falls behind by [`BACKLOG`] batches the lock-step thread waits (memory stays bounded).

use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender};
use std::time::{Duration, Instant};

use anyhow::{Result, anyhow};
use rfs::run::closed_loop::{OspaSettings, RunRecorder, record_of};
use rfs::run::summary::{LogHistogram, StageTimes};
use rfs::scenario::Scenario;
use rfs::stages::TickOutputs;
use rfs::stages::{Agent, ControlStep, Estimate};
use wire::*;

/// Batches the recorder may lag behind the loop.
pub const BACKLOG: usize = 64;
/// The longest a completed tick waits in the lock-step thread before it is handed over.
pub const HANDOFF_PERIOD: Duration = Duration::from_millis(10);
/// The largest batch.
pub const MAX_BATCH: usize = 512;

/// One completed tick, as the lock-step thread collected it.
pub struct TickData {
    pub k: u64,
    pub truth: Vec<Agent>,
    pub est: Estimate,
    pub ctrl: ControlStep,
    pub dones: [DoneReport; StageId::COUNT],
    pub round_trip: Duration,
    /// When the lock-step thread had the tick in full (the recorder's lag counts from here).
    pub collected: Instant,
}

/// The lock-step thread's end: collects ticks and hands them over in batches.
pub struct Handoff {
    tx: SyncSender<Vec<TickData>>,
    batch: Vec<TickData>,
    /// When the oldest queued tick was pushed.
    since: Instant,
    last_push: Instant,
}

impl Handoff {
    /// Queues tick `d`; hands the batch over when it is old or large enough.
    /// Fails when the recorder has stopped (its error is what the run reports).
    pub fn push(&mut self, d: TickData) -> std::result::Result<(), ()> {
        let now = Instant::now();
        // Slow ticks go over one by one, so monitors see the tick just completed.
        let slow = now.duration_since(self.last_push) >= HANDOFF_PERIOD;
        self.last_push = now;
        if self.batch.is_empty() {
            self.since = now;
        }
        self.batch.push(d);
        if slow || self.batch.len() >= MAX_BATCH || now.duration_since(self.since) >= HANDOFF_PERIOD
        {
            self.flush()?;
        }
        Ok(())
    }

    /// Hands over whatever is queued.
    pub fn flush(&mut self) -> std::result::Result<(), ()> {
        if self.batch.is_empty() {
            return Ok(());
        }
        let b = std::mem::replace(&mut self.batch, Vec::with_capacity(64));
        self.tx.send(b).map_err(|_| ())
    }
}

/// The channel between the lock-step thread and the recorder.
pub fn channel() -> (Handoff, Receiver<Vec<TickData>>) {
    let (tx, rx) = std::sync::mpsc::sync_channel(BACKLOG);
    (
        Handoff {
            tx,
            batch: Vec::with_capacity(64),
            since: Instant::now(),
            last_push: Instant::now(),
        },
        rx,
    )
}

/// What the recorder needs to know about the run.
#[derive(Clone, Copy)]
pub struct Setup<'a> {
    pub s: &'a Scenario,
    pub run: RunId,
    pub tracking: Option<OspaSettings>,
    pub desired: &'a rfs::desired::Desired,
}

/// The monitors' feed.
struct Feed {
    summary: Sender<TickSummary, ()>,
    targets: Sender<[Measurement], Header>,
}

impl Feed {
    fn open(node: &wire::iox::Node, setup: &Setup<'_>) -> Result<Self> {
        let run = setup.run;
        let summary = open_summary(node, run, OpenMode::OpenOrCreate)?.sender()?;
        let targets = open_targets(node, run, OpenMode::OpenOrCreate)?
            .sender(setup.desired.points.len().max(16))?;
        Ok(Self { summary, targets })
    }

    /// Late-joining monitors get the last summary (the run info comes from the stepping
    /// thread).
    fn update(&self) -> Result<()> {
        self.summary.update_connections()?;
        Ok(())
    }
}

/// What the recorder measured, ms.
#[derive(Default)]
pub struct Timing {
    /// Each stage's reported time per tick, and the recorder's own.
    pub stages: StageTimes,
    /// A tick collected by the lock-step thread -> its records written.
    pub lag: LogHistogram,
}

/// Records every tick sent through `rx` into `rec` until the sender is dropped, feeding the
/// monitors on the way; returns the recorder and what it measured. `cpus`: where to run (empty:
/// anywhere).
pub fn run(
    setup: Setup<'_>,
    cfg: &wire::iox::Config,
    mut rec: RunRecorder,
    cpus: &[usize],
    rx: Receiver<Vec<TickData>>,
) -> Result<(RunRecorder, Timing)> {
    if !cpus.is_empty() {
        crate::affinity::pin_to_set(cpus)?;
    }
    let node = create_node(cfg, "supervisor-recorder")?;
    let feed = Feed::open(&node, &setup)?;
    let mut target_recs: Vec<Measurement> = Vec::new();
    let mut timing = Timing::default();
    loop {
        let batch = match rx.recv_timeout(Duration::from_millis(100)) {
            Ok(b) => b,
            Err(RecvTimeoutError::Timeout) => {
                feed.update()?;
                continue;
            }
            Err(RecvTimeoutError::Disconnected) => return Ok((rec, timing)),
        };
        for d in batch {
            record_tick(&setup, &feed, &mut rec, &mut target_recs, &mut timing, d)?;
        }
    }
}

/// Records one tick and publishes its summary and targets.
fn record_tick(
    v: &Setup<'_>,
    feed: &Feed,
    rec: &mut RunRecorder,
    target_recs: &mut Vec<Measurement>,
    timing: &mut Timing,
    d: TickData,
) -> Result<()> {
    let started = Instant::now();
    let (s, run, tracking) = (v.s, v.run, v.tracking);
    let npos = s.model.position_indices.len();
    let k = d.k;
    let f = &d.dones[StageId::Filter as usize];
    let c = &d.dones[StageId::Controller as usize];
    let filter_ms = f.latency_ns as f64 * 1e-6;
    let control_ms = if k < s.spec.steps as u64 {
        c.latency_ns as f64 * 1e-6
    } else {
        0.0
    };
    let targets = v.desired.points_at(k as f64 * s.spec.dt);
    let out = TickOutputs::collected(s, k, d.truth, d.est, d.ctrl, targets, filter_ms, control_ms)?;
    let record = record_of(s, &out, tracking)?;
    let mut summary = TickSummary {
        schema: SCHEMA_VERSION,
        true_count: record.agents.len() as u32,
        run_id: run.0,
        tick: k,
        extracted_count: record.estimates.len() as u32,
        components: out.estimate.mixture.len() as u32,
        expected_count: record.expected_count,
        ospa: record.ospa,
        cost: record.cost,
        stage_latency_ns: d.dones.map(|r| r.latency_ns),
        round_trip_ns: d.round_trip.as_nanos() as u64,
        // Measured when the tick is recorded, below.
        min_separation: f64::NAN,
        min_separation_between: f64::NAN,
    };
    target_recs.clear();
    for t in &record.targets {
        let mut m = Measurement::default();
        let n = t.len().min(MEAS_DIM);
        m.z[..n].copy_from_slice(&t[..n]);
        target_recs.push(m);
    }
    feed.targets
        .publish_slice(Header::new(run.0, k, npos, target_recs.len()), target_recs)?;
    // The pipeline's supervisor does not read the scans: the observer gets none.
    (summary.min_separation, summary.min_separation_between) = rec
        .record_seen(record, &out.estimate.mixture, None)
        .map_err(|e| anyhow!("recording tick {k}: {e:#}"))?;
    feed.summary.send(&summary)?;
    feed.update()?;
    let ms = |ns: u64| ns as f64 * 1e-6;
    let t = &mut timing.stages;
    t.plant.add(ms(d.dones[StageId::Plant as usize].latency_ns));
    if tracking.is_some() {
        t.sensor
            .add(ms(d.dones[StageId::Sensor as usize].latency_ns));
    }
    t.filter.add(filter_ms);
    if k < s.spec.steps as u64 {
        t.controller.add(control_ms);
    }
    let now = Instant::now();
    t.record
        .add(now.duration_since(started).as_secs_f64() * 1e3);
    timing
        .lag
        .add(now.duration_since(d.collected).as_secs_f64() * 1e3);
    Ok(())
}
