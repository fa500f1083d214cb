//! The controller stage process: the controls of tick `k` from the mixture of tick `k` (QN-MPC or
//! iLQR); at the last tick the distance only and zero controls, exactly as the in-process loop.
//! Publishes its state (the plan in force) whenever the plan changed.
//!
//! `controller --scenario FILE [--run RUN_ID]`; normally started by `supervisor run`.

use rfs::Mixture;
use rfs::stages::controller::ControllerState;
use rfs::stages::{ControllerStage, snapshot};
use wire::stage::{Outcome, Ports, StageArgs, StageLogic, StageResult, stage_main};
use wire::tick::{control_record, controls_header, recv_tick};
use wire::*;

struct ControllerLogic {
    run: u64,
    ctrl: ControllerStage,
    nu: usize,
    mix: Mixture,
    /// The plan tick of the state last published (`None`: nothing published yet).
    published: Option<Option<u64>>,
}

impl StageLogic for ControllerLogic {
    fn poll(&mut self, io: &Ports, k: u64) -> StageResult<Option<Outcome>> {
        let input = io.mixture_in()?.reader();
        let Some(s) = recv_tick(input, self.run, k)? else {
            return Ok(None);
        };
        let expect = Expect::tick(self.run, k);
        read_mixture_into(
            input.name(),
            s.user_header(),
            s.payload(),
            &expect,
            &mut self.mix,
        )?;
        drop(s);
        let step = self.ctrl.step(k, &self.mix)?;
        let out = io.controls_out()?;
        let h = controls_header(out.name(), self.run, k, self.nu, &step.controls)?;
        let nu = self.nu;
        out.publish_quiet(h, |i| control_record(&step.controls, nu, i))?;
        let key = self.ctrl.plan_tick();
        let snap = (self.published != Some(key)).then(|| {
            self.published = Some(key);
            snapshot::encode_controller(&self.ctrl.snapshot())
        });
        Ok(Some(Outcome {
            values: [step.distance, step.effort, step.objective, 0.0],
            iterations: step.iterations,
            snapshot: snap,
        }))
    }

    fn restore(&mut self, _io: &Ports, _tick: u64, blob: &[u8]) -> StageResult<()> {
        let (_, state) = wire::tick::decode_restore(blob)?;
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
    stage_main(StageId::Controller, args, |s, run| {
        Ok(ControllerLogic {
            run: run.0,
            ctrl: ControllerStage::from_scenario(s)?,
            nu: s.model.nu(),
            mix: Mixture::new(s.model.nx())?,
            published: None,
        })
    })
}
