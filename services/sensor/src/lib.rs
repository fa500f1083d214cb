//! The sensor stage process: turns the truth of tick `k` into the scan of tick `k` (stateless).
//! A scenario without a `[sensor]` section publishes empty scans. Under perfect information it is
//! not stepped (nothing reads its scans) and has no truth input.
//!
//! `sensor --scenario FILE [--run RUN_ID]`; normally started by `supervisor run`.

use rfs::stages::SensorConfig;
use wire::stage::{Outcome, Ports, StageArgs, StageLogic, StageResult, stage_main};
use wire::tick::{read_agents, recv_tick, scan_records};
use wire::*;

struct SensorLogic {
    run: u64,
    sensor: Option<SensorConfig>,
    nz: usize,
}

impl StageLogic for SensorLogic {
    fn poll(&mut self, io: &Ports, k: u64) -> StageResult<Option<Outcome>> {
        let Some(s) = recv_tick(io.truth_in()?.reader(), self.run, k)? else {
            return Ok(None);
        };
        let agents = read_agents(s.user_header(), s.payload());
        drop(s);
        let scan = match &self.sensor {
            Some(sn) => sn.scan(k, &agents),
            None => vec![],
        };
        let out = io.scan_out()?;
        let recs = scan_records(out.name(), self.nz, &scan)?;
        out.publish_slice_quiet(Header::new(self.run, k, self.nz, recs.len()), &recs)?;
        Ok(Some(Outcome {
            values: [recs.len() as f64, 0.0, 0.0, 0.0],
            ..Outcome::default()
        }))
    }

    fn restore(&mut self, _io: &Ports, _tick: u64, _blob: &[u8]) -> StageResult<()> {
        Ok(())
    }
}

/// The stage process's work: the library entry point that both the standalone binary and
/// `supervisor stage sensor` call.
pub fn run(args: StageArgs) -> std::process::ExitCode {
    stage_main(StageId::Sensor, args, |s, run| {
        Ok(SensorLogic {
            run: run.0,
            sensor: rfs::run::closed_loop::build_sensor(s)?,
            nz: s.model.position_indices.len(),
        })
    })
}
