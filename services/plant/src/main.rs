//! The plant stage process: publishes the truth of tick `k`, then applies the controls of tick `k`
//! and advances to `k + 1`.
//!
//! The agents' controls are computed here by the very function the supervisor records them with
//! (`rfs::run::closed_loop::make_record`, which applies `rfs::stages::assign_controls` to the
//! truth, the estimated mixture from the mixture topic and the controls from the controls topic),
//! so the plant never waits for the supervisor and both sides agree bit for bit, whatever the
//! assignment rule is.
//!
//! `plant --scenario FILE [--run RUN_ID]`; normally started by `supervisor run`.

use rfs::Mixture;
use rfs::scenario::Scenario;
use rfs::stages::plant::PlantState;
use rfs::stages::{ControlStep, Estimate, Plant, snapshot};
use wire::stage::{Outcome, StageCtx, StageListener, StageLogic, StageResult, stage_main};
use wire::tick::{decode_restore, read_controls, recv_tick, states_records};
use wire::*;

struct Io {
    truth: Sender<[AgentState], Header>,
    /// Read without a wake-up: mixture(k) is sent before controls(k) can exist.
    mixture: Reader<[Component], Header>,
    controls: Receiver<[Control], Header>,
}

struct PlantLogic {
    run: u64,
    plant: Plant,
    initial: PlantState,
    steps: u64,
    nu: usize,
    nx: usize,
    scenario: Scenario,
    published: bool,
    mixture: Option<Mixture>,
    controls: Option<Vec<f64>>,
    recs: Vec<AgentState>,
}

impl StageLogic for PlantLogic {
    type Io = Io;

    fn listeners(io: &Io) -> Vec<&StageListener<Svc>> {
        vec![io.controls.listener()]
    }

    fn begin(&mut self, _k: u64) {
        self.published = false;
        self.mixture = None;
        self.controls = None;
    }

    fn poll(&mut self, io: &Io, k: u64) -> StageResult<Option<Outcome>> {
        if self.plant.tick() != k {
            return Err(format!(
                "asked for tick {k}, the plant is at tick {}",
                self.plant.tick()
            ));
        }
        if !self.published {
            let agents = self.plant.agents();
            let h = states_records(
                io.truth.name(),
                self.run,
                k,
                self.nx,
                agents.iter().map(|a| (a.id, a.x.as_slice())),
                &mut self.recs,
            )
            .map_err(|e| e.to_string())?;
            io.truth
                .publish_slice(h, &self.recs)
                .map_err(|e| e.to_string())?;
            self.published = true;
        }
        let n = self.plant.agents().len() as f64;
        if k >= self.steps {
            return Ok(Some(Outcome {
                values: [n, 0.0, 0.0, 0.0],
                ..Outcome::default()
            }));
        }
        if self.mixture.is_none()
            && let Some(s) = recv_tick(&io.mixture, self.run, k).map_err(|e| e.to_string())?
        {
            let mut m = Mixture::new(self.nx).map_err(|e| e.to_string())?;
            read_mixture_into(
                io.mixture.name(),
                s.user_header(),
                s.payload(),
                &Expect::tick(self.run, k),
                &mut m,
            )
            .map_err(|e| e.to_string())?;
            self.mixture = Some(m);
        }
        if self.controls.is_none()
            && let Some(s) =
                recv_tick(io.controls.reader(), self.run, k).map_err(|e| e.to_string())?
        {
            self.controls = Some(read_controls(s.user_header(), s.payload()));
        }
        if self.mixture.is_none() || self.controls.is_none() {
            return Ok(None);
        }
        let (Some(mixture), Some(controls)) = (self.mixture.take(), self.controls.take()) else {
            return Ok(None);
        };
        if controls.len() != mixture.len() * self.nu {
            return Err(format!(
                "{}: {} controls for the {} components of {} (expected {} of dimension {})",
                io.controls.name(),
                controls.len() / self.nu.max(1),
                mixture.len(),
                io.mixture.name(),
                mixture.len(),
                self.nu
            ));
        }
        let est = Estimate {
            mixture,
            points: vec![],
            expected_count: 0.0,
        };
        let ctrl = ControlStep {
            controls,
            distance: 0.0,
            effort: 0.0,
            iterations: 0,
            objective: 0.0,
        };
        let (_, agent_u) = rfs::run::closed_loop::make_record(
            &self.scenario,
            k,
            self.plant.agents(),
            &est,
            &ctrl,
            vec![],
            None,
            (0.0, 0.0),
        )
        .map_err(|e| e.to_string())?;
        self.plant.step(k, &agent_u).map_err(|e| e.to_string())?;
        let snap = snapshot::encode_plant(&self.plant.snapshot());
        Ok(Some(Outcome {
            values: [n, 0.0, 0.0, 0.0],
            iterations: 0,
            snapshot: Some(snap),
        }))
    }

    fn wake(&self, _io: &Io) -> wire::Result<()> {
        // The truth woke the sensor (or the filter) when the tick began; the plant's done report
        // ends the chain and wakes the supervisor.
        Ok(())
    }

    fn restore(&mut self, _io: &Io, tick: u64, blob: &[u8]) -> StageResult<()> {
        let (_, state) = decode_restore(blob)?;
        let s = if state.is_empty() {
            self.initial.clone()
        } else {
            snapshot::decode_plant(state).map_err(|e| e.to_string())?
        };
        if s.k != tick {
            return Err(format!(
                "snapshot is for tick {}, the restore for tick {tick}",
                s.k
            ));
        }
        self.plant.restore(s);
        self.begin(tick);
        Ok(())
    }
}

fn main() -> std::process::ExitCode {
    stage_main::<PlantLogic>(StageId::Plant, |s, ctx: &StageCtx| {
        let e = |e: WireError| e.to_string();
        let node = &ctx.node;
        let run = ctx.run;
        let plant = rfs::run::closed_loop::build_plant(s).map_err(|e| e.to_string())?;
        let truth_ch =
            stage::retry_open("plant", || open_truth(node, run, OpenMode::OpenOnly)).map_err(e)?;
        let mix_ch = stage::retry_open("plant", || open_mixture(node, run, OpenMode::OpenOnly))
            .map_err(e)?;
        let ctl_ch = stage::retry_open("plant", || open_controls(node, run, OpenMode::OpenOnly))
            .map_err(e)?;
        let io = Io {
            truth: truth_ch.sender(plant.agents().len().max(16)).map_err(e)?,
            mixture: mix_ch.reader(ReaderKind::Pipeline).map_err(e)?,
            controls: ctl_ch.receiver(ReaderKind::Pipeline).map_err(e)?,
        };
        let logic = PlantLogic {
            run: run.0,
            initial: plant.snapshot(),
            steps: s.spec.steps as u64,
            nu: s.model.nu(),
            nx: s.model.nx(),
            scenario: s.clone(),
            plant,
            published: false,
            mixture: None,
            controls: None,
            recs: Vec::new(),
        };
        Ok((io, logic))
    })
}
