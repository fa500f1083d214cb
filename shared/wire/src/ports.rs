//! A stage's data ports, opened from the topology ([`crate::topology`]): a reader for every
//! topic the stage reads under the run's information mode (with its wake-up listener where the
//! topic wakes the stage), a sender for every topic it writes. The stage runner waits on the
//! listeners, gathers the tick's [`Inputs`] (converted to `rfs` types), hands them to the stage
//! logic, which publishes through [`Outputs`] (typed, quiet), and once the tick is done wakes the
//! readers of the outputs. The logic sees no wire type.

use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::Node;

use crate::Reader;
use crate::error::Result;
use crate::error::{StageError, StageResult};
use crate::payload::{AgentState, Component, Control, Header, Measurement, Record, StageId};
use crate::service::retry_open;
use crate::service::{
    Channel, OpenMode, ReaderKind, RunId, Sender, Svc, Topic, open_controls, open_estimates,
    open_mixture, open_scan, open_truth,
};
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

/// What the ports of a stage are sized for, and the dimensions of what they carry.
#[derive(Debug, Clone, Copy)]
pub struct Sizing {
    /// Agents at the start (pre-sizes the shared memory; it grows by powers of two).
    pub initial_agents: usize,
    /// The most one tick of the scenario can put on each buffer.
    pub capacity: rfs::stages::Capacity,
    /// State dimension (truth and estimates).
    pub nx: usize,
    /// Measurement dimension (scans: the positions).
    pub nz: usize,
    /// Control dimension.
    pub nu: usize,
}

/// The data ports of one stage.
pub struct Ports {
    stage: StageId,
    perfect: bool,
    run: u64,
    sizing: Sizing,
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
            run: run.0,
            sizing,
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

/// The inputs of the tick being worked on, as the topology gives them to the stage, converted to
/// `rfs` types. The runner fills them; [`crate::stage::StageLogic::process`] gets them once all
/// of the tick are in.
pub struct Inputs {
    truth: Option<Vec<rfs::stages::Agent>>,
    scan: Option<Vec<Vec<f64>>>,
    mixture: rfs::Mixture,
    have_mixture: bool,
    /// The controls and the tick they are for (the tick minus the input's lag).
    controls: Option<(u64, Vec<f64>)>,
}

impl Inputs {
    /// Empty inputs for a stage whose states have `nx` entries.
    pub fn new(nx: usize) -> rfs::Result<Self> {
        Ok(Self {
            truth: None,
            scan: None,
            mixture: rfs::Mixture::new(nx)?,
            have_mixture: false,
            controls: None,
        })
    }

    /// Forgets the inputs of an abandoned attempt (those read for the tick itself; an input of
    /// an earlier tick stays, it is the same whatever attempt read it).
    pub fn begin(&mut self, io: &Ports) {
        self.truth = None;
        self.scan = None;
        self.have_mixture = false;
        if io.controls_in.as_ref().is_none_or(|c| c.lag == 0) {
            self.controls = None;
        }
    }

    /// After a restore for running `tick` next: nothing of an earlier attempt stays; a lagged
    /// controls input gets the controls the restore carried (those of the tick before).
    pub fn restored(&mut self, io: &Ports, tick: u64, prev_controls: Vec<f64>) {
        self.truth = None;
        self.scan = None;
        self.have_mixture = false;
        self.controls = match &io.controls_in {
            Some(c) if c.lag > 0 && tick >= c.lag => Some((tick - c.lag, prev_controls)),
            _ => None,
        };
    }

    /// Reads what has arrived of tick `k`; true when every input of the tick is in (an input
    /// lagged by `l` ticks is needed from tick `l` on).
    pub fn poll(&mut self, io: &Ports, k: u64) -> Result<bool> {
        use crate::convert::{read_agents, read_controls, read_scan};
        use crate::tick::recv_tick;
        let run = io.run;
        let mut ready = true;
        if let Some(i) = &io.truth_in {
            if self.truth.is_none()
                && let Some(s) = recv_tick(i.reader(), run, k)?
            {
                self.truth = Some(read_agents(s.user_header(), s.payload()));
            }
            ready &= self.truth.is_some();
        }
        if let Some(i) = &io.scan_in {
            if self.scan.is_none()
                && let Some(s) = recv_tick(i.reader(), run, k)?
            {
                self.scan = Some(read_scan(s.user_header(), s.payload()));
            }
            ready &= self.scan.is_some();
        }
        if let Some(i) = &io.mixture_in {
            if !self.have_mixture
                && let Some(s) = recv_tick(i.reader(), run, k)?
            {
                let expect = crate::Expect::tick(run, k);
                let (h, p) = (s.user_header(), s.payload());
                crate::read_mixture_into(i.reader().name(), h, p, &expect, &mut self.mixture)?;
                self.have_mixture = true;
            }
            ready &= self.have_mixture;
        }
        if let Some(i) = &io.controls_in
            && k >= i.lag
        {
            let want = k - i.lag;
            if self.controls.as_ref().is_none_or(|c| c.0 != want)
                && let Some(s) = recv_tick(i.reader(), run, want)?
            {
                self.controls = Some((want, read_controls(s.user_header(), s.payload())));
            }
            ready &= self.controls.as_ref().is_some_and(|c| c.0 == want);
        }
        Ok(ready)
    }

    /// The true agents (empty when the stage reads no truth).
    pub fn truth(&self) -> &[rfs::stages::Agent] {
        self.truth.as_deref().unwrap_or(&[])
    }
    /// The scan (empty when the stage reads no scan).
    pub fn scan(&self) -> &[Vec<f64>] {
        self.scan.as_deref().unwrap_or(&[])
    }
    /// The estimated mixture, when the stage reads it.
    pub fn mixture(&self) -> Option<&rfs::Mixture> {
        self.have_mixture.then_some(&self.mixture)
    }
    /// The controls read (stacked, one row per component; empty when none are read this tick).
    pub fn controls(&self) -> &[f64] {
        self.controls.as_ref().map_or(&[], |c| c.1.as_slice())
    }
}

/// The typed, quiet outputs of a stage: what the logic publishes for a tick. Readers are woken
/// by the runner once the tick's done report is sent ([`Ports::wake`]).
pub struct Outputs<'a> {
    io: &'a Ports,
    recs: Vec<AgentState>,
}

impl<'a> Outputs<'a> {
    /// The outputs of `io`.
    pub fn new(io: &'a Ports) -> Self {
        Self {
            io,
            recs: Vec::new(),
        }
    }

    /// Publishes the true agents of `tick`; `wake`: wake the reader now (the truth of a tick
    /// that was not announced at the end of the tick before).
    pub fn truth(
        &mut self,
        tick: u64,
        agents: &[rfs::stages::Agent],
        wake: bool,
    ) -> StageResult<()> {
        let out = self.io.truth_out()?;
        let states = agents.iter().map(|a| (a.id, a.x.as_slice()));
        let h = crate::convert::states_records(
            out.name(),
            self.io.run,
            tick,
            self.io.sizing.nx,
            states,
            &mut self.recs,
        )?;
        if wake {
            out.publish_slice(h, &self.recs)?;
        } else {
            out.publish_slice_quiet(h, &self.recs)?;
        }
        Ok(())
    }

    /// Publishes the scan of tick `k`.
    pub fn scan(&mut self, k: u64, scan: &[Vec<f64>]) -> StageResult<usize> {
        let out = self.io.scan_out()?;
        let nz = self.io.sizing.nz;
        let recs = crate::convert::scan_records(out.name(), nz, scan)?;
        out.publish_slice_quiet(Header::new(self.io.run, k, nz, recs.len()), &recs)?;
        Ok(recs.len())
    }

    /// Publishes the estimated mixture of tick `k`.
    pub fn mixture(&mut self, k: u64, m: &rfs::Mixture) -> StageResult<()> {
        self.io
            .mixture_out()?
            .publish_mixture_quiet(RunId(self.io.run), k, 0, m)?;
        Ok(())
    }

    /// Publishes the extracted point estimates of tick `k` (their index as id) and, from a
    /// labeled filter, each one's track label and existence.
    pub fn estimates(
        &mut self,
        k: u64,
        points: &[Vec<f64>],
        labeled: Option<(&[[u64; 2]], &[f64])>,
    ) -> StageResult<()> {
        let out = self.io.estimates_out()?;
        let states = points
            .iter()
            .enumerate()
            .map(|(i, p)| (i as u64, p.as_slice()));
        let nx = self.io.sizing.nx;
        let h =
            crate::convert::states_records(out.name(), self.io.run, k, nx, states, &mut self.recs)?;
        if let Some((labels, existence)) = labeled {
            crate::convert::label_records(out.name(), &mut self.recs, labels, existence)?;
        }
        out.publish_slice_quiet(h, &self.recs)?;
        Ok(())
    }

    /// Publishes the controls of tick `k` (stacked, one row per component).
    pub fn controls(&mut self, k: u64, u: &[f64]) -> StageResult<()> {
        let out = self.io.controls_out()?;
        let nu = self.io.sizing.nu;
        let h = crate::convert::controls_header(out.name(), self.io.run, k, nu, u)?;
        out.publish_quiet(h, |i| crate::convert::control_record(u, nu, i))?;
        Ok(())
    }
}
