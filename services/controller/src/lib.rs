//! The controller stage process: the controls of tick `k` from the mixture of tick `k` (QN-MPC or
//! iLQR); at the last tick the distance only and zero controls, exactly as the in-process loop.
//! Publishes its state (the plan in force) whenever the plan changed.
//!
//! `controller --scenario FILE [--run RUN_ID]`; normally started by `supervisor run`.

use rfs::stages::controller::ControllerState;
use rfs::stages::{ControllerStage, snapshot};
use wire::stage::{
    Inputs, Outcome, Outputs, StageArgs, StageError, StageLogic, StageResult, stage_main,
};
use wire::{StageId, StageReport};

struct ControllerLogic {
    ctrl: ControllerStage,
    /// The plan tick of the state last published (`None`: nothing published yet).
    published: Option<Option<u64>>,
}

impl StageLogic for ControllerLogic {
    fn process(&mut self, k: u64, input: &Inputs, out: &mut Outputs) -> StageResult<Outcome> {
        let mixture = input
            .mixture()
            .ok_or_else(|| StageError::Mismatch("no mixture input".into()))?;
        let step = self.ctrl.step(k, mixture)?;
        out.controls(k, &step.controls)?;
        let key = self.ctrl.plan_tick();
        let snap = (self.published != Some(key)).then(|| {
            self.published = Some(key);
            snapshot::encode_controller(&self.ctrl.snapshot())
        });
        Ok(Outcome {
            report: StageReport::Controller {
                distance: step.distance,
                effort: step.effort,
                objective: step.objective,
                braked: step.braked,
                iterations: step.iterations,
            },
            snapshot: snap,
        })
    }

    fn restore(&mut self, _tick: u64, state: &[u8], _out: &mut Outputs) -> StageResult<()> {
        let s = if state.is_empty() {
            ControllerState::default()
        } else {
            snapshot::decode_controller(state)?
        };
        self.ctrl.restore(s);
        self.published = Some(self.ctrl.plan_tick());
        Ok(())
    }
}

/// The stage process's work: the library entry point that both the standalone binary and
/// `supervisor stage controller` call.
pub fn run(args: StageArgs) -> std::process::ExitCode {
    stage_main(StageId::Controller, args, |s| {
        Ok(ControllerLogic {
            ctrl: rfs::stages::build::controller(s)?,
            published: None,
        })
    })
}
