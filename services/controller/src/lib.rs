//! The controller stage process: the controls of tick `k` from the mixture of tick `k` (QN-MPC or
//! iLQR); at the last tick the distance only and zero controls, exactly as the in-process loop.
//! Publishes its state (the plan in force) whenever the plan changed.
//!
//! `controller --scenario FILE [--run RUN_ID]`; normally started by `supervisor run`.

use rfs::Mixture;
use rfs::stages::controller::ControllerState;
use rfs::stages::{ControllerStage, snapshot};
use wire::stage::{
    Outcome, StageArgs, StageCtx, StageListener, StageLogic, StageResult, stage_main,
};
use wire::tick::{control_record, controls_header, recv_tick};
use wire::*;

struct Io {
    mixture: Receiver<[Component], Header>,
    controls: Sender<[Control], Header>,
}

struct ControllerLogic {
    run: u64,
    ctrl: ControllerStage,
    nu: usize,
    mix: Mixture,
    /// The plan tick of the state last published (`None`: nothing published yet).
    published: Option<Option<u64>>,
}

fn plan_key(s: &ControllerState) -> Option<u64> {
    s.plan.as_ref().map(|p| p.0)
}

impl StageLogic for ControllerLogic {
    type Io = Io;

    fn listeners(io: &Io) -> Vec<&StageListener<Svc>> {
        vec![io.mixture.listener()]
    }

    fn begin(&mut self, _k: u64) {}

    fn poll(&mut self, io: &Io, k: u64) -> StageResult<Option<Outcome>> {
        let err = |e: WireError| e.to_string();
        let Some(s) = recv_tick(io.mixture.reader(), self.run, k).map_err(err)? else {
            return Ok(None);
        };
        read_mixture_into(
            io.mixture.name(),
            s.user_header(),
            s.payload(),
            &Expect::tick(self.run, k),
            &mut self.mix,
        )
        .map_err(err)?;
        drop(s);
        let step = self.ctrl.step(k, &self.mix).map_err(|e| e.to_string())?;
        let h = controls_header(io.controls.name(), self.run, k, self.nu, &step.controls)
            .map_err(err)?;
        let nu = self.nu;
        io.controls
            .publish_quiet(h, |i| control_record(&step.controls, nu, i))
            .map_err(err)?;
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

    fn wake(&self, io: &Io, _next: bool) -> wire::Result<()> {
        io.controls.notify()
    }

    fn restore(&mut self, _io: &Io, _tick: u64, blob: &[u8]) -> StageResult<()> {
        let (_, state) = wire::tick::decode_restore(blob)?;
        let s = if state.is_empty() {
            ControllerState::default()
        } else {
            snapshot::decode_controller(state).map_err(|e| e.to_string())?
        };
        self.published = Some(plan_key(&s));
        self.ctrl.restore(s);
        Ok(())
    }
}

/// The stage process's work: the library entry point that both the standalone binary and
/// `supervisor stage controller` call.
pub fn run(args: StageArgs) -> std::process::ExitCode {
    stage_main::<ControllerLogic>(StageId::Controller, args, |s, ctx: &StageCtx| {
        let e = |e: WireError| e.to_string();
        let (node, run) = (&ctx.node, ctx.run);
        let ctrl = rfs::stages::build::controller(s).map_err(|e| e.to_string())?;
        let mix_ch =
            stage::retry_open("controller", || open_mixture(node, run, OpenMode::OpenOnly))
                .map_err(e)?;
        let ctl_ch = stage::retry_open("controller", || {
            open_controls(node, run, OpenMode::OpenOnly)
        })
        .map_err(e)?;
        let io = Io {
            mixture: mix_ch.receiver(ReaderKind::Pipeline).map_err(e)?,
            controls: ctl_ch
                .sender(s.initial.len().max(16) * 4)
                .map_err(e)?
                .with_capacity(ctx.capacity.components),
        };
        let logic = ControllerLogic {
            run: run.0,
            ctrl,
            nu: s.model.nu(),
            mix: Mixture::new(s.model.nx()).map_err(|e| e.to_string())?,
            published: None,
        };
        Ok((io, logic))
    })
}
