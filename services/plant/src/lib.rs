//! The plant stage process: applies the controls of tick `k`, advances to `k + 1` and publishes
//! the truth of `k + 1`, waking its reader only when tick `k + 1` is granted already (otherwise
//! the supervisor's step does). The truth of tick 0, and of a tick restored to, is published on
//! the first step and on the restore.
//!
//! The agents' controls are computed here by the very function the supervisor records them with
//! (`rfs::stages::assign_controls`, which `rfs::run::closed_loop::make_record` applies to the
//! same truth, estimated mixture and component controls), so the plant never waits for the
//! supervisor and both sides agree bit for bit, whatever the assignment rule is.
//!
//! `plant --scenario FILE [--run RUN_ID]`; normally started by `supervisor run`.

use rfs::Mixture;
use rfs::stages::plant::PlantState;
use rfs::stages::{Plant, snapshot};
use wire::stage::{
    Outcome, StageArgs, StageCtx, StageListener, StageLogic, StageResult, stage_main,
};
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
    position_indices: Vec<usize>,
    /// The tick whose truth was published last (at the end of the tick before, or on restore).
    truth_for: Option<u64>,
    /// The estimate of the tick being worked on (reused buffer) and whether it arrived.
    mixture: Mixture,
    have_mixture: bool,
    controls: Option<Vec<f64>>,
    recs: Vec<AgentState>,
}

impl StageLogic for PlantLogic {
    type Io = Io;

    fn listeners(io: &Io) -> Vec<&StageListener<Svc>> {
        vec![io.controls.listener()]
    }

    fn begin(&mut self, _k: u64) {
        self.have_mixture = false;
        self.controls = None;
    }

    fn poll(&mut self, io: &Io, k: u64) -> StageResult<Option<Outcome>> {
        if self.plant.tick() != k {
            return Err(format!(
                "asked for tick {k}, the plant is at tick {}",
                self.plant.tick()
            ));
        }
        if self.truth_for != Some(k) {
            // Tick 0 (or a tick not announced at the end of the previous one): wake the
            // truth's reader now.
            self.publish_truth(io, true)?;
        }
        let n = self.plant.agents().len() as f64;
        if k >= self.steps {
            return Ok(Some(Outcome {
                values: [n, 0.0, 0.0, 0.0],
                ..Outcome::default()
            }));
        }
        if !self.have_mixture
            && let Some(s) = recv_tick(&io.mixture, self.run, k).map_err(|e| e.to_string())?
        {
            read_mixture_into(
                io.mixture.name(),
                s.user_header(),
                s.payload(),
                &Expect::tick(self.run, k),
                &mut self.mixture,
            )
            .map_err(|e| e.to_string())?;
            self.have_mixture = true;
        }
        if self.controls.is_none()
            && let Some(s) =
                recv_tick(io.controls.reader(), self.run, k).map_err(|e| e.to_string())?
        {
            self.controls = Some(read_controls(s.user_header(), s.payload()));
        }
        if !self.have_mixture {
            return Ok(None);
        }
        let Some(controls) = self.controls.take() else {
            return Ok(None);
        };
        self.have_mixture = false;
        let mixture = &self.mixture;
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
        // The very rule the recorded tick applies (`make_record` calls it on the same inputs).
        let agent_u = rfs::stages::assign_controls(
            self.plant.agents(),
            mixture,
            &controls,
            self.nu,
            &self.position_indices,
        )
        .map_err(|e| e.to_string())?;
        self.plant.step(k, &agent_u).map_err(|e| e.to_string())?;
        // Announce the truth of tick k + 1 now, quietly: the supervisor's step of k + 1 wakes its
        // reader, so a tick needs no wake-up of the plant before its controls arrive.
        self.publish_truth(io, false)?;
        let snap = snapshot::encode_plant(&self.plant.snapshot());
        Ok(Some(Outcome {
            values: [n, 0.0, 0.0, 0.0],
            iterations: 0,
            snapshot: Some(snap),
        }))
    }

    fn wake(&self, io: &Io, next: bool) -> wire::Result<()> {
        // The plant's done report ends the chain. When the next tick is granted already, the
        // truth announced for it starts that tick now; otherwise the supervisor's step wakes
        // its reader.
        if next && self.truth_for.is_some_and(|t| t <= self.steps) {
            io.truth.notify()?;
        }
        Ok(())
    }

    fn restore(&mut self, io: &Io, tick: u64, blob: &[u8]) -> StageResult<()> {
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
        self.publish_truth(io, false)
    }
}

impl PlantLogic {
    /// Publishes the truth of the plant's current tick (`wake`: notify its reader).
    fn publish_truth(&mut self, io: &Io, wake: bool) -> StageResult<()> {
        let k = self.plant.tick();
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
        if wake {
            io.truth.publish_slice(h, &self.recs)
        } else {
            io.truth.publish_slice_quiet(h, &self.recs)
        }
        .map_err(|e| e.to_string())?;
        self.truth_for = Some(k);
        Ok(())
    }
}

/// The stage process's work: the library entry point that both the standalone binary and
/// `supervisor stage plant` call.
pub fn run(args: StageArgs) -> std::process::ExitCode {
    stage_main::<PlantLogic>(StageId::Plant, args, |s, ctx: &StageCtx| {
        let e = |e: WireError| e.to_string();
        let node = &ctx.node;
        let run = ctx.run;
        let plant = rfs::stages::build::plant(s).map_err(|e| e.to_string())?;
        let truth_ch =
            stage::retry_open("plant", || open_truth(node, run, OpenMode::OpenOnly)).map_err(e)?;
        let mix_ch = stage::retry_open("plant", || open_mixture(node, run, OpenMode::OpenOnly))
            .map_err(e)?;
        let ctl_ch = stage::retry_open("plant", || open_controls(node, run, OpenMode::OpenOnly))
            .map_err(e)?;
        let io = Io {
            truth: truth_ch
                .sender(plant.agents().len().max(16))
                .map_err(e)?
                .with_capacity(ctx.capacity.agents),
            mixture: mix_ch.reader(ReaderKind::Pipeline).map_err(e)?,
            controls: ctl_ch.receiver(ReaderKind::Pipeline).map_err(e)?,
        };
        let logic = PlantLogic {
            run: run.0,
            initial: plant.snapshot(),
            steps: s.spec.steps as u64,
            nu: s.model.nu(),
            nx: s.model.nx(),
            position_indices: s.model.position_indices.clone(),
            plant,
            truth_for: None,
            mixture: Mixture::new(s.model.nx()).map_err(|e| e.to_string())?,
            have_mixture: false,
            controls: None,
            recs: Vec::new(),
        };
        Ok((io, logic))
    })
}
