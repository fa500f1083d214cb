//! The filter stage process: the estimator of tick `k` (the truth as a mixture under perfect
//! information; the GM-PHD filter on the scan of tick `k` and the controls of tick `k - 1`
//! otherwise). Publishes the mixture, the extracted estimates and (GM-PHD) its state.
//!
//! `filter --scenario FILE [--run RUN_ID]`; normally started by `supervisor run`.

use rfs::stages::estimator::EstimatorState;
use rfs::stages::{Estimator, snapshot};
use wire::stage::{Inputs, Outcome, Outputs, StageArgs, StageLogic, StageResult, stage_main};
use wire::{StageId, StageReport};

struct FilterLogic {
    est: Estimator,
    initial: EstimatorState,
}

impl StageLogic for FilterLogic {
    fn process(&mut self, k: u64, input: &Inputs, out: &mut Outputs) -> StageResult<Outcome> {
        // Perfect information reads the truth, the GM-PHD filter the scan and the controls of
        // the tick before (none at tick 0): the topology gives exactly those inputs.
        let est = self
            .est
            .step(k, input.truth(), input.scan(), input.controls())?;
        out.mixture(k, &est.mixture)?;
        let labels: Option<Vec<[u64; 2]>> = est.labeled.as_ref().map(|l| {
            l.labels
                .iter()
                .map(|l| [l.birth, u64::from(l.index)])
                .collect()
        });
        out.estimates(
            k,
            &est.points,
            labels
                .as_deref()
                .zip(est.labeled.as_ref().map(|l| l.existence.as_slice())),
        )?;
        let snap =
            (!self.est.is_perfect()).then(|| snapshot::encode_estimator(&self.est.snapshot()));
        Ok(Outcome {
            report: StageReport::Filter {
                expected_count: est.expected_count,
                components: est.mixture.len() as u64,
                count_variance: est.labeled.as_ref().map_or(0.0, |l| l.variance),
            },
            snapshot: snap,
        })
    }

    fn restore(&mut self, _tick: u64, state: &[u8], _out: &mut Outputs) -> StageResult<()> {
        let s = if state.is_empty() {
            self.initial.clone()
        } else {
            snapshot::decode_estimator(state)?
        };
        self.est.restore(s)?;
        Ok(())
    }
}

/// The stage process's work: the library entry point that both the standalone binary and
/// `supervisor stage filter` call.
pub fn run(args: StageArgs) -> std::process::ExitCode {
    stage_main(StageId::Filter, args, |s| {
        let est = rfs::stages::build::estimator(s)?;
        Ok(FilterLogic {
            initial: est.snapshot(),
            est,
        })
    })
}
