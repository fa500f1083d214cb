//! The sensor stage process: turns the truth of tick `k` into the scan of tick `k` (stateless).
//! A scenario without a `[sensor]` section publishes empty scans. Under perfect information it is
//! not stepped (nothing reads its scans) and has no truth input.
//!
//! `sensor --scenario FILE [--run RUN_ID]`; normally started by `supervisor run`.

use rfs::stages::SensorConfig;
use wire::stage::{Inputs, Outcome, Outputs, StageArgs, StageLogic, StageResult, stage_main};
use wire::{StageId, StageReport};

struct SensorLogic {
    sensor: Option<SensorConfig>,
}

impl StageLogic for SensorLogic {
    fn process(&mut self, k: u64, input: &Inputs, out: &mut Outputs) -> StageResult<Outcome> {
        let scan = match &self.sensor {
            Some(sn) => sn.scan(k, input.truth()),
            None => vec![],
        };
        let n = out.scan(k, &scan)?;
        Ok(Outcome {
            report: StageReport::Sensor {
                measurements: n as u64,
            },
            snapshot: None,
        })
    }

    fn restore(&mut self, _tick: u64, _state: &[u8], _out: &mut Outputs) -> StageResult<()> {
        Ok(())
    }
}

/// The stage process's work: the library entry point that both the standalone binary and
/// `supervisor stage sensor` call.
pub fn run(args: StageArgs) -> std::process::ExitCode {
    stage_main(StageId::Sensor, args, |s| {
        Ok(SensorLogic {
            sensor: rfs::stages::build::sensor(s)?,
        })
    })
}
