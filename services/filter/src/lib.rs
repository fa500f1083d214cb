//! The filter stage process: the estimator of tick `k` (the truth as a mixture under perfect
//! information; the GM-PHD filter on the scan of tick `k` and the controls of tick `k - 1`
//! otherwise). Publishes the mixture, the extracted estimates and (GM-PHD) its state.
//!
//! `filter --scenario FILE [--run RUN_ID]`; normally started by `supervisor run`.

use rfs::stages::estimator::EstimatorState;
use rfs::stages::{Agent, Estimator, snapshot};
use wire::stage::{Outcome, Ports, StageArgs, StageLogic, StageResult, stage_main};
use wire::tick::{
    decode_restore, read_agents, read_controls, read_scan, recv_tick, states_records,
};
use wire::*;

struct FilterLogic {
    run: u64,
    est: Estimator,
    initial: EstimatorState,
    nx: usize,
    truth: Option<Vec<Agent>>,
    scan: Option<Vec<Vec<f64>>>,
    /// Controls of tick `.0` (the tick before the one being worked on).
    prev: Option<(u64, Vec<f64>)>,
    recs: Vec<AgentState>,
}

impl StageLogic for FilterLogic {
    fn begin(&mut self, _k: u64) {
        self.truth = None;
        self.scan = None;
    }

    fn poll(&mut self, io: &Ports, k: u64) -> StageResult<Option<Outcome>> {
        let perfect = self.est.is_perfect();
        if perfect {
            if self.truth.is_none()
                && let Some(s) = recv_tick(io.truth_in()?.reader(), self.run, k)?
            {
                self.truth = Some(read_agents(s.user_header(), s.payload()));
            }
        } else {
            if self.scan.is_none()
                && let Some(s) = recv_tick(io.scan_in()?.reader(), self.run, k)?
            {
                self.scan = Some(read_scan(s.user_header(), s.payload()));
            }
            // The controls of the tick before (read without a wake-up: they were sent before
            // the supervisor stepped this tick).
            if k > 0
                && self.prev.as_ref().is_none_or(|p| p.0 + 1 != k)
                && let Some(s) = recv_tick(io.controls_in()?.reader(), self.run, k - 1)?
            {
                self.prev = Some((k - 1, read_controls(s.user_header(), s.payload())));
            }
        }
        let ready = if perfect {
            self.truth.is_some()
        } else {
            self.scan.is_some() && (k == 0 || self.prev.as_ref().is_some_and(|p| p.0 + 1 == k))
        };
        if !ready {
            return Ok(None);
        }
        let truth = self.truth.as_deref().unwrap_or(&[]);
        let scan = self.scan.as_deref().unwrap_or(&[]);
        let prev: &[f64] = match &self.prev {
            Some((t, u)) if t + 1 == k => u,
            _ => &[],
        };
        let est = self.est.step(k, truth, scan, prev)?;
        io.mixture_out()?
            .publish_mixture_quiet(RunId(self.run), k, 0, &est.mixture)?;
        let out = io.estimates_out()?;
        let points = est.points.iter().enumerate();
        let h = states_records(
            out.name(),
            self.run,
            k,
            self.nx,
            points.map(|(i, p)| (i as u64, p.as_slice())),
            &mut self.recs,
        )?;
        out.publish_slice_quiet(h, &self.recs)?;
        let snap = (!perfect).then(|| snapshot::encode_estimator(&self.est.snapshot()));
        Ok(Some(Outcome {
            values: [est.expected_count, est.mixture.len() as f64, 0.0, 0.0],
            iterations: 0,
            snapshot: snap,
        }))
    }

    fn restore(&mut self, _io: &Ports, tick: u64, blob: &[u8]) -> StageResult<()> {
        let (prev, state) = decode_restore(blob)?;
        let s = if state.is_empty() {
            self.initial.clone()
        } else {
            snapshot::decode_estimator(state)?
        };
        self.est.restore(s)?;
        self.prev = (tick > 0).then(|| (tick - 1, prev));
        self.begin(tick);
        Ok(())
    }
}

/// The stage process's work: the library entry point that both the standalone binary and
/// `supervisor stage filter` call.
pub fn run(args: StageArgs) -> std::process::ExitCode {
    stage_main(StageId::Filter, args, |s, run| {
        let est = rfs::run::closed_loop::build_estimator(s)?;
        Ok(FilterLogic {
            run: run.0,
            initial: est.snapshot(),
            nx: s.model.nx(),
            est,
            truth: None,
            scan: None,
            prev: None,
            recs: Vec::new(),
        })
    })
}
