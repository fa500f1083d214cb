//! The filter stage process: the estimator of tick `k` (the truth as a mixture under perfect
//! information; the GM-PHD filter on the scan of tick `k` and the controls of tick `k - 1`
//! otherwise). Publishes the mixture, the extracted estimates and (GM-PHD) its state.
//!
//! `filter --scenario FILE [--run RUN_ID]`; normally started by `supervisor run`.

use rfs::Mixture;
use rfs::stages::estimator::EstimatorState;
use rfs::stages::{Agent, Estimator, snapshot};
use wire::stage::{
    Outcome, StageArgs, StageCtx, StageListener, StageLogic, StageResult, stage_main,
};
use wire::tick::{
    decode_restore, read_agents, read_controls, read_scan, recv_tick, states_records,
};
use wire::*;

struct Io {
    /// Perfect information only.
    truth: Option<Receiver<[AgentState], Header>>,
    /// GM-PHD only.
    scan: Option<Receiver<[Measurement], Header>>,
    /// GM-PHD only: the previous tick's controls (read without a wake-up: they were sent before
    /// the supervisor stepped this tick).
    controls: Option<Reader<[Control], Header>>,
    mixture: Sender<[Component], Header>,
    estimates: Sender<[AgentState], Header>,
}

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
    type Io = Io;

    fn listeners(io: &Io) -> Vec<&StageListener<Svc>> {
        let mut v = Vec::new();
        if let Some(r) = &io.truth {
            v.push(r.listener());
        }
        if let Some(r) = &io.scan {
            v.push(r.listener());
        }
        v
    }

    fn begin(&mut self, _k: u64) {
        self.truth = None;
        self.scan = None;
    }

    fn poll(&mut self, io: &Io, k: u64) -> StageResult<Option<Outcome>> {
        let err = |e: WireError| e.to_string();
        let perfect = self.est.is_perfect();
        if let Some(r) = &io.truth
            && self.truth.is_none()
            && let Some(s) = recv_tick(r.reader(), self.run, k).map_err(err)?
        {
            self.truth = Some(read_agents(s.user_header(), s.payload()));
        }
        if let Some(r) = &io.scan
            && self.scan.is_none()
            && let Some(s) = recv_tick(r.reader(), self.run, k).map_err(err)?
        {
            self.scan = Some(read_scan(s.user_header(), s.payload()));
        }
        let need_prev = !perfect && k > 0;
        if need_prev
            && self.prev.as_ref().is_none_or(|p| p.0 + 1 != k)
            && let Some(r) = &io.controls
            && let Some(s) = recv_tick(r, self.run, k - 1).map_err(err)?
        {
            self.prev = Some((k - 1, read_controls(s.user_header(), s.payload())));
        }
        let ready = if perfect {
            self.truth.is_some()
        } else {
            self.scan.is_some() && (!need_prev || self.prev.as_ref().is_some_and(|p| p.0 + 1 == k))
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
        let est = self
            .est
            .step(k, truth, scan, prev)
            .map_err(|e| e.to_string())?;
        io.mixture
            .publish_mixture_quiet(RunId(self.run), k, 0, &est.mixture)
            .map_err(err)?;
        let h = states_records(
            io.estimates.name(),
            self.run,
            k,
            self.nx,
            est.points
                .iter()
                .enumerate()
                .map(|(i, p)| (i as u64, p.as_slice())),
            &mut self.recs,
        )
        .map_err(err)?;
        io.estimates
            .publish_slice_quiet(h, &self.recs)
            .map_err(err)?;
        let snap = (!perfect).then(|| snapshot::encode_estimator(&self.est.snapshot()));
        Ok(Some(Outcome {
            values: [est.expected_count, est.mixture.len() as f64, 0.0, 0.0],
            iterations: 0,
            snapshot: snap,
        }))
    }

    fn wake(&self, io: &Io, _next: bool) -> wire::Result<()> {
        // Nobody wakes on the estimates (the supervisor reads them after the done reports).
        io.mixture.notify()
    }

    fn restore(&mut self, _io: &Io, tick: u64, blob: &[u8]) -> StageResult<()> {
        let (prev, state) = decode_restore(blob)?;
        let s = if state.is_empty() {
            self.initial.clone()
        } else {
            snapshot::decode_estimator(state).map_err(|e| e.to_string())?
        };
        self.est.restore(s).map_err(|e| e.to_string())?;
        self.prev = (tick > 0).then(|| (tick - 1, prev));
        self.begin(tick);
        Ok(())
    }
}

/// The stage process's work: the library entry point that both the standalone binary and
/// `supervisor stage filter` call.
pub fn run(args: StageArgs) -> std::process::ExitCode {
    stage_main::<FilterLogic>(StageId::Filter, args, |s, ctx: &StageCtx| {
        let e = |e: WireError| e.to_string();
        let (node, run) = (&ctx.node, ctx.run);
        let est = rfs::stages::build::estimator(s).map_err(|e| e.to_string())?;
        let perfect = est.is_perfect();
        let mix_ch = stage::retry_open("filter", || open_mixture(node, run, OpenMode::OpenOnly))
            .map_err(e)?;
        let est_ch = stage::retry_open("filter", || open_estimates(node, run, OpenMode::OpenOnly))
            .map_err(e)?;
        let truth = if perfect {
            let ch = stage::retry_open("filter", || open_truth(node, run, OpenMode::OpenOnly))
                .map_err(e)?;
            Some(ch.receiver(ReaderKind::Pipeline).map_err(e)?)
        } else {
            None
        };
        let (scan, controls) = if perfect {
            (None, None)
        } else {
            let sc = stage::retry_open("filter", || open_scan(node, run, OpenMode::OpenOnly))
                .map_err(e)?;
            let cc = stage::retry_open("filter", || open_controls(node, run, OpenMode::OpenOnly))
                .map_err(e)?;
            (
                Some(sc.receiver(ReaderKind::Pipeline).map_err(e)?),
                Some(cc.reader(ReaderKind::Pipeline).map_err(e)?),
            )
        };
        let n0 = s.initial.len().max(16);
        let io = Io {
            truth,
            scan,
            controls,
            mixture: mix_ch
                .sender(n0 * 4)
                .map_err(e)?
                .with_capacity(ctx.capacity.components),
            // Extraction gives round(w) estimates per component: at most the components plus the
            // expected cardinality, which the measurements bound.
            estimates: est_ch.sender(n0).map_err(e)?.with_capacity(
                ctx.capacity.components + ctx.capacity.measurements + ctx.capacity.agents,
            ),
        };
        let _ = Mixture::new(s.model.nx()).map_err(|e| e.to_string())?;
        let logic = FilterLogic {
            run: run.0,
            initial: est.snapshot(),
            nx: s.model.nx(),
            est,
            truth: None,
            scan: None,
            prev: None,
            recs: Vec::new(),
        };
        Ok((io, logic))
    })
}
