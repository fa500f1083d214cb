//! The plant stage process: applies the controls of tick `k`, advances to `k + 1` and publishes
//! the truth of `k + 1`, waking its reader only when tick `k + 1` is granted already (otherwise
//! the supervisor's step does). The truth of tick 0, and of a tick restored to, is published on
//! the first step and on the restore.
//!
//! The agents' controls are computed here by the very function the supervisor records them with
//! (`rfs::stages::assign_controls_by`, which `rfs::stages::TickOutputs::collected` applies to the
//! same truth, estimated mixture and component controls), so the plant never waits for the
//! supervisor and both sides agree bit for bit, whatever the assignment rule is.
//!
//! `plant --scenario FILE [--run RUN_ID]`; normally started by `supervisor run`.

use rfs::stages::plant::PlantState;
use rfs::stages::{Plant, snapshot};
use wire::stage::{
    Inputs, Outcome, Outputs, StageArgs, StageError, StageLogic, StageResult, stage_main,
};
use wire::{StageId, StageReport};

struct PlantLogic {
    plant: Plant,
    initial: PlantState,
    steps: u64,
    nu: usize,
    position_indices: Vec<usize>,
    /// How the controls reach the agents (one to one for the labeled filter's tracks).
    rule: rfs::stages::ControlRule,
    /// The tick whose truth was published last (at the end of the tick before, or on restore).
    truth_for: Option<u64>,
}

impl StageLogic for PlantLogic {
    fn start(&mut self, k: u64, out: &mut Outputs) -> StageResult<()> {
        if self.plant.tick() != k {
            return Err(StageError::Mismatch(format!(
                "asked for tick {k}, the plant is at tick {}",
                self.plant.tick()
            )));
        }
        if self.truth_for != Some(k) {
            // Tick 0 (or a tick not announced at the end of the previous one): wake the
            // truth's reader now.
            self.publish_truth(out, true)?;
        }
        Ok(())
    }

    fn process(&mut self, k: u64, input: &Inputs, out: &mut Outputs) -> StageResult<Outcome> {
        let report = StageReport::Plant {
            agents: self.plant.agents().len() as u64,
        };
        if k >= self.steps {
            return Ok(Outcome {
                report,
                snapshot: None,
            });
        }
        let (Some(mixture), controls) = (input.mixture(), input.controls()) else {
            return Err(StageError::Mismatch("no mixture input".into()));
        };
        if controls.len() != mixture.len() * self.nu {
            return Err(StageError::Mismatch(format!(
                "controls: {} controls for the {} components of the mixture (expected {} of \
                 dimension {})",
                controls.len() / self.nu.max(1),
                mixture.len(),
                mixture.len(),
                self.nu
            )));
        }
        // The very rule the recorded tick applies (`TickOutputs::collected` applies it to the same inputs).
        let agent_u = rfs::stages::assign_controls_by(
            self.rule,
            self.plant.agents(),
            mixture,
            controls,
            self.nu,
            &self.position_indices,
        )?;
        self.plant.step(k, &agent_u)?;
        // Announce the truth of tick k + 1 now, quietly: the supervisor's step of k + 1 (or the
        // runner, if that step is granted already) wakes its reader.
        self.publish_truth(out, false)?;
        Ok(Outcome {
            report,
            snapshot: Some(snapshot::encode_plant(&self.plant.snapshot())),
        })
    }

    fn restore(&mut self, tick: u64, state: &[u8], out: &mut Outputs) -> StageResult<()> {
        let s = if state.is_empty() {
            self.initial.clone()
        } else {
            snapshot::decode_plant(state)?
        };
        if s.k != tick {
            return Err(StageError::Mismatch(format!(
                "snapshot is for tick {}, the restore for tick {tick}",
                s.k
            )));
        }
        self.plant.restore(s);
        self.publish_truth(out, false)
    }
}

impl PlantLogic {
    /// Publishes the truth of the plant's current tick (`wake`: notify its reader).
    fn publish_truth(&mut self, out: &mut Outputs, wake: bool) -> StageResult<()> {
        let k = self.plant.tick();
        out.truth(k, self.plant.agents(), wake)?;
        self.truth_for = Some(k);
        Ok(())
    }
}

/// The stage process's work: the library entry point that both the standalone binary and
/// `supervisor stage plant` call.
pub fn run(args: StageArgs) -> std::process::ExitCode {
    stage_main(StageId::Plant, args, |s| {
        let plant = rfs::stages::build::plant(s)?;
        Ok(PlantLogic {
            initial: plant.snapshot(),
            steps: s.spec.steps as u64,
            nu: s.model.nu(),
            position_indices: s.model.position_indices.clone(),
            rule: rfs::stages::build::control_rule(s),
            plant,
            truth_for: None,
        })
    })
}
