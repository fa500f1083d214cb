//! The sensor stage process: turns the truth of tick `k` into the scan of tick `k` (stateless).
//! A scenario without a `[sensor]` section publishes empty scans.
//!
//! `sensor --scenario FILE [--run RUN_ID]`; normally started by `supervisor run`.

use rfs::stages::SensorConfig;
use wire::stage::{
    Outcome, StageArgs, StageCtx, StageListener, StageLogic, StageResult, stage_main,
};
use wire::tick::{read_agents, recv_tick, scan_records};
use wire::*;

struct Io {
    /// None under perfect information: the filter reads the truth itself, nobody reads scans and
    /// the supervisor does not step the sensor.
    truth: Option<Receiver<[AgentState], Header>>,
    scan: Sender<[Measurement], Header>,
}

struct SensorLogic {
    run: u64,
    sensor: Option<SensorConfig>,
    nz: usize,
}

impl StageLogic for SensorLogic {
    type Io = Io;

    fn listeners(io: &Io) -> Vec<&StageListener<Svc>> {
        io.truth.iter().map(|t| t.listener()).collect()
    }

    fn begin(&mut self, _k: u64) {}

    fn poll(&mut self, io: &Io, k: u64) -> StageResult<Option<Outcome>> {
        let Some(truth) = &io.truth else {
            return Err("stepped under perfect information (nothing reads its scans)".into());
        };
        let Some(s) = recv_tick(truth.reader(), self.run, k).map_err(|e| e.to_string())? else {
            return Ok(None);
        };
        let agents = read_agents(s.user_header(), s.payload());
        drop(s);
        let scan = match &self.sensor {
            Some(sn) => sn.scan(k, &agents),
            None => vec![],
        };
        let recs = scan_records(io.scan.name(), self.nz, &scan).map_err(|e| e.to_string())?;
        io.scan
            .publish_slice_quiet(Header::new(self.run, k, self.nz, recs.len()), &recs)
            .map_err(|e| e.to_string())?;
        Ok(Some(Outcome {
            values: [recs.len() as f64, 0.0, 0.0, 0.0],
            ..Outcome::default()
        }))
    }

    fn wake(&self, io: &Io, _next: bool) -> wire::Result<()> {
        io.scan.notify()
    }

    fn restore(&mut self, _io: &Io, _tick: u64, _blob: &[u8]) -> StageResult<()> {
        Ok(())
    }
}

/// The stage process's work: the library entry point that both the standalone binary and
/// `supervisor stage sensor` call.
pub fn run(args: StageArgs) -> std::process::ExitCode {
    stage_main::<SensorLogic>(StageId::Sensor, args, |s, ctx: &StageCtx| {
        let e = |e: WireError| e.to_string();
        let (node, run) = (&ctx.node, ctx.run);
        let sensor = rfs::stages::build::sensor(s).map_err(|e| e.to_string())?;
        let truth_ch =
            stage::retry_open("sensor", || open_truth(node, run, OpenMode::OpenOnly)).map_err(e)?;
        let scan_ch =
            stage::retry_open("sensor", || open_scan(node, run, OpenMode::OpenOnly)).map_err(e)?;
        let perfect = rfs::stages::build::estimator(s)
            .map_err(|e| e.to_string())?
            .is_perfect();
        let io = Io {
            truth: if perfect {
                None
            } else {
                Some(truth_ch.receiver(ReaderKind::Pipeline).map_err(e)?)
            },
            scan: scan_ch
                .sender(64)
                .map_err(e)?
                .with_capacity(ctx.capacity.measurements),
        };
        Ok((
            io,
            SensorLogic {
                run: run.0,
                sensor,
                nz: s.model.position_indices.len(),
            },
        ))
    })
}
