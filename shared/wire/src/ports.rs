//! A stage's data ports, opened from the topology ([`crate::topology`]): a reader for every
//! topic the stage reads under the run's information mode (with its wake-up listener where the
//! topic wakes the stage), a sender for every topic it writes. The stage runner waits on the
//! listeners and, once a tick is done, wakes the readers of the outputs; the stage logic only
//! reads and publishes.

use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::Node;

use crate::Reader;
use crate::error::Result;
use crate::payload::{AgentState, Component, Control, Header, Measurement, Record, StageId};
use crate::service::{
    Channel, OpenMode, ReaderKind, RunId, Sender, Svc, Topic, open_controls, open_estimates,
    open_mixture, open_scan, open_truth,
};
use crate::stage::{StageError, StageResult, retry_open};
use crate::topology;

/// One input: its subscriber and, when the topic wakes the stage, the listener.
pub struct Input<E: Record + 'static> {
    reader: Reader<[E], Header>,
    listener: Option<Listener<Svc>>,
    /// The tick read, counted back from the tick being worked on.
    pub lag: u64,
}

impl<E: Record> Input<E> {
    /// The subscriber.
    pub fn reader(&self) -> &Reader<[E], Header> {
        &self.reader
    }
}

/// What the ports of a stage are sized for.
#[derive(Debug, Clone, Copy)]
pub struct Sizing {
    /// Agents at the start (pre-sizes the shared memory; it grows by powers of two).
    pub initial_agents: usize,
    /// The most one tick of the scenario can put on each buffer.
    pub capacity: rfs::stages::Capacity,
}

/// The data ports of one stage.
pub struct Ports {
    stage: StageId,
    perfect: bool,
    /// truth (plant -> sensor, or filter under perfect information).
    pub truth_in: Option<Input<AgentState>>,
    /// scan (sensor -> filter).
    pub scan_in: Option<Input<Measurement>>,
    /// mixture (filter -> controller, plant).
    pub mixture_in: Option<Input<Component>>,
    /// controls (controller -> plant; the tick before -> GM-PHD filter).
    pub controls_in: Option<Input<Control>>,
    /// truth (plant).
    pub truth_out: Option<Sender<[AgentState], Header>>,
    /// scan (sensor).
    pub scan_out: Option<Sender<[Measurement], Header>>,
    /// mixture (filter).
    pub mixture_out: Option<Sender<[Component], Header>>,
    /// estimates (filter).
    pub estimates_out: Option<Sender<[AgentState], Header>>,
    /// controls (controller).
    pub controls_out: Option<Sender<[Control], Header>>,
}

fn input<E: Record>(
    stage: StageId,
    perfect: bool,
    topic: Topic,
    open: impl FnMut() -> Result<Channel<[E], Header>>,
) -> Result<Option<Input<E>>> {
    let Some((_, r)) = topology::inputs(stage, perfect).find(|(t, _)| *t == topic) else {
        return Ok(None);
    };
    let ch = retry_open(stage.name(), open)?;
    Ok(Some(Input {
        reader: ch.reader(ReaderKind::Pipeline)?,
        listener: if r.wakes { Some(ch.listener()?) } else { None },
        lag: r.lag,
    }))
}

fn output<E: Record>(
    stage: StageId,
    topic: Topic,
    sizes: (usize, usize),
    open: impl FnMut() -> Result<Channel<[E], Header>>,
) -> Result<Option<Sender<[E], Header>>> {
    if !topology::outputs(stage).any(|t| t == topic) {
        return Ok(None);
    }
    let ch = retry_open(stage.name(), open)?;
    Ok(Some(ch.sender(sizes.0)?.with_capacity(sizes.1)))
}

/// A port the topology does not give this stage.
fn missing(stage: StageId, topic: Topic, dir: &'static str) -> StageError {
    StageError::NoPort {
        stage: stage.name(),
        topic: topic.name(),
        dir,
    }
}

impl Ports {
    /// Opens (never creates) the ports of `stage` for a run under the mode `perfect`.
    pub fn open(
        node: &Node<Svc>,
        run: RunId,
        stage: StageId,
        perfect: bool,
        sizing: Sizing,
    ) -> Result<Self> {
        let m = OpenMode::OpenOnly;
        let c = sizing.capacity;
        let n0 = sizing.initial_agents.max(16);
        Ok(Self {
            stage,
            perfect,
            truth_in: input(stage, perfect, Topic::Truth, || open_truth(node, run, m))?,
            scan_in: input(stage, perfect, Topic::Scan, || open_scan(node, run, m))?,
            mixture_in: input(stage, perfect, Topic::Mixture, || {
                open_mixture(node, run, m)
            })?,
            controls_in: input(stage, perfect, Topic::Controls, || {
                open_controls(node, run, m)
            })?,
            truth_out: output(stage, Topic::Truth, (n0, c.agents), || {
                open_truth(node, run, m)
            })?,
            scan_out: output(stage, Topic::Scan, (64, c.measurements), || {
                open_scan(node, run, m)
            })?,
            mixture_out: output(stage, Topic::Mixture, (n0 * 4, c.components), || {
                open_mixture(node, run, m)
            })?,
            // Extraction gives round(w) estimates per component: at most the components plus
            // the expected cardinality, which the measurements bound.
            estimates_out: output(
                stage,
                Topic::Estimates,
                (n0, c.components + c.measurements + c.agents),
                || open_estimates(node, run, m),
            )?,
            controls_out: output(stage, Topic::Controls, (n0 * 4, c.components), || {
                open_controls(node, run, m)
            })?,
        })
    }

    /// True under perfect information.
    pub fn perfect(&self) -> bool {
        self.perfect
    }

    /// The listeners of the inputs that wake this stage.
    pub fn listeners(&self) -> Vec<&Listener<Svc>> {
        [
            self.truth_in.as_ref().and_then(|i| i.listener.as_ref()),
            self.scan_in.as_ref().and_then(|i| i.listener.as_ref()),
            self.mixture_in.as_ref().and_then(|i| i.listener.as_ref()),
            self.controls_in.as_ref().and_then(|i| i.listener.as_ref()),
        ]
        .into_iter()
        .flatten()
        .collect()
    }

    /// Wakes the readers of this tick's outputs (the topics that wake a stage). The stage that
    /// ends the chain ([`topology::chain_end`]) wakes only when `next`: the next tick was granted
    /// when it reported, so the truth it just announced starts that tick now; otherwise the
    /// supervisor's step does.
    pub fn wake(&self, next: bool) -> Result<()> {
        if self.stage == topology::chain_end() && !next {
            return Ok(());
        }
        let p = self.perfect;
        let notify = |t: Topic, s: Option<&dyn Notify>| -> Result<()> {
            match s {
                Some(s) if topology::wakes_readers(t, p) => s.notify(),
                _ => Ok(()),
            }
        };
        notify(
            Topic::Truth,
            self.truth_out.as_ref().map(|s| s as &dyn Notify),
        )?;
        notify(
            Topic::Scan,
            self.scan_out.as_ref().map(|s| s as &dyn Notify),
        )?;
        notify(
            Topic::Mixture,
            self.mixture_out.as_ref().map(|s| s as &dyn Notify),
        )?;
        notify(
            Topic::Estimates,
            self.estimates_out.as_ref().map(|s| s as &dyn Notify),
        )?;
        notify(
            Topic::Controls,
            self.controls_out.as_ref().map(|s| s as &dyn Notify),
        )
    }

    /// The truth input, or an error naming the stage and the topic.
    pub fn truth_in(&self) -> StageResult<&Input<AgentState>> {
        self.truth_in
            .as_ref()
            .ok_or_else(|| missing(self.stage, Topic::Truth, "input"))
    }
    /// The scan input.
    pub fn scan_in(&self) -> StageResult<&Input<Measurement>> {
        self.scan_in
            .as_ref()
            .ok_or_else(|| missing(self.stage, Topic::Scan, "input"))
    }
    /// The mixture input.
    pub fn mixture_in(&self) -> StageResult<&Input<Component>> {
        self.mixture_in
            .as_ref()
            .ok_or_else(|| missing(self.stage, Topic::Mixture, "input"))
    }
    /// The controls input.
    pub fn controls_in(&self) -> StageResult<&Input<Control>> {
        self.controls_in
            .as_ref()
            .ok_or_else(|| missing(self.stage, Topic::Controls, "input"))
    }
    /// The truth output.
    pub fn truth_out(&self) -> StageResult<&Sender<[AgentState], Header>> {
        self.truth_out
            .as_ref()
            .ok_or_else(|| missing(self.stage, Topic::Truth, "output"))
    }
    /// The scan output.
    pub fn scan_out(&self) -> StageResult<&Sender<[Measurement], Header>> {
        self.scan_out
            .as_ref()
            .ok_or_else(|| missing(self.stage, Topic::Scan, "output"))
    }
    /// The mixture output.
    pub fn mixture_out(&self) -> StageResult<&Sender<[Component], Header>> {
        self.mixture_out
            .as_ref()
            .ok_or_else(|| missing(self.stage, Topic::Mixture, "output"))
    }
    /// The estimates output.
    pub fn estimates_out(&self) -> StageResult<&Sender<[AgentState], Header>> {
        self.estimates_out
            .as_ref()
            .ok_or_else(|| missing(self.stage, Topic::Estimates, "output"))
    }
    /// The controls output.
    pub fn controls_out(&self) -> StageResult<&Sender<[Control], Header>> {
        self.controls_out
            .as_ref()
            .ok_or_else(|| missing(self.stage, Topic::Controls, "output"))
    }
}

/// A sender's wake-up, whatever it carries.
trait Notify {
    fn notify(&self) -> Result<()>;
}

impl<E: Record> Notify for Sender<[E], Header> {
    fn notify(&self) -> Result<()> {
        Sender::notify(self)
    }
}
