//! The closed loop in one process: [`crate::stages::Stages::tick`] (plant -> sensor -> estimator ->
//! controller) tick by tick, recorded.
//!
//! The pipeline runs exactly these stages in separate processes; both feed the same [`TickRecord`]s
//! to the same writer and digest.

use super::record::{AgentRecord, RunDigest, TickRecord};
use super::separation::{SeparationLog, SeparationMeter};
use super::summary::{LogHistogram, StageTimes, nearest_target_error, settling_time};
use super::tables::{Columns, Csv, TableFormat};
use super::writer::RunWriter;
use crate::error::{Result, RfsError};
use crate::mixture::Mixture;
use crate::scenario::Scenario;
use crate::stages::chain::TickOutputs;
use rayon::prelude::*;
use serde_json::{Value, json};
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

/// What a finished run reports.
pub struct RunOutcome {
    /// The summary written to summary.json.
    pub summary: Value,
    /// The digest over every tick.
    pub digest: String,
}

/// Accumulates tick records into the writer, the digest and the end-of-run figures.
pub struct RunRecorder {
    writer: RunWriter,
    digest: RunDigest,
    position_indices: Vec<usize>,
    control_ms: LogHistogram,
    filter_ms: LogHistogram,
    last: Option<TickRecord>,
    ticks: u64,
    tracking: Option<OspaSettings>,
    /// Running sums and count of OSPA, GOSPA and |extracted - true| (constant memory).
    tracking_sums: [f64; 4],
    tracking_n: u64,
    separation: SeparationMeter,
    separation_log: SeparationLog,
    /// With `[desired] keyframes`: each formation's first and last tick, and its coverage.
    keyframes: Vec<KeyframeCoverage>,
    dt: f64,
    observer: Option<Box<dyn TickObserver>>,
}

/// Sees every tick as it is recorded, with what the record leaves out (the Rerun export): the
/// posterior the estimates came from and, where the run has it, the scan.
pub trait TickObserver: Send {
    /// Tick `r` (its separation measured), its posterior and its scan.
    fn observe(
        &mut self,
        r: &TickRecord,
        posterior: &Mixture,
        scan: Option<&[Vec<f64>]>,
    ) -> Result<()>;
    /// The run ended; called before its directory is published.
    fn finish(&mut self) -> Result<()>;
}

/// The share of a formation's target points covered at which it counts as formed.
pub const FORMED_FRACTION: f64 = 0.98;

/// One keyframe's coverage (target points with an agent within 0.25 m) over its ticks.
#[derive(Debug, Clone, Default)]
struct KeyframeCoverage {
    first: u64,
    last: u64,
    targets: usize,
    /// The most covered at any of its ticks, and the first tick with that many.
    best: usize,
    best_k: u64,
    /// The first tick with at least [`FORMED_FRACTION`] of the points covered.
    formed_k: Option<u64>,
    at_end: usize,
}

impl KeyframeCoverage {
    fn json(&self, dt: f64) -> Value {
        json!({
            "k": self.first,
            "until": self.last,
            "targets": self.targets,
            "targets_covered": self.best,
            "targets_covered_first_at_k": self.best_k,
            "targets_covered_at_end": self.at_end,
            "formed_at_k": self.formed_k,
            "time_to_form_s": self.formed_k.map(|k| (k - self.first) as f64 * dt),
        })
    }
}

impl RunRecorder {
    /// Starts recording a run of `s` into `out`.
    /// `tracking`: OSPA settings when the estimate comes from a filter (adds the `tracking.*` fields).
    pub fn new(s: &Scenario, out: &Path, tracking: Option<OspaSettings>) -> Result<Self> {
        Self::new_as(s, out, tracking, Arc::new(Csv))
    }

    /// [`RunRecorder::new`] whose tables are written in `format`.
    pub fn new_as(
        s: &Scenario,
        out: &Path,
        tracking: Option<OspaSettings>,
        format: Arc<dyn TableFormat>,
    ) -> Result<Self> {
        let toml =
            toml::to_string(&s.spec).map_err(|e| RfsError::invalid("scenario", e.to_string()))?;
        let writer = RunWriter::create_as(out, &columns_of(s), &toml, format)?;
        Ok(Self {
            writer,
            digest: RunDigest::default(),
            position_indices: s.model.position_indices.clone(),
            control_ms: LogHistogram::default(),
            filter_ms: LogHistogram::default(),
            last: None,
            ticks: 0,
            tracking,
            tracking_sums: [0.0; 4],
            tracking_n: 0,
            separation: SeparationMeter::of(s)?,
            separation_log: SeparationLog::default(),
            keyframes: s
                .keyframes
                .iter()
                .enumerate()
                .map(|(i, (k, points))| KeyframeCoverage {
                    first: *k,
                    last: s
                        .keyframes
                        .get(i + 1)
                        .map_or(s.spec.steps as u64, |(k1, _)| k1 - 1),
                    targets: points.len(),
                    best_k: *k,
                    ..KeyframeCoverage::default()
                })
                .collect(),
            dt: s.spec.dt,
            observer: None,
        })
    }

    /// Shows every tick recorded from now on to `o`.
    pub fn observe(&mut self, o: Box<dyn TickObserver>) {
        self.observer = Some(o);
    }

    /// [`RunRecorder::record`] that shows the tick, its posterior and its scan to the observer.
    pub fn record_seen(
        &mut self,
        r: TickRecord,
        posterior: &Mixture,
        scan: Option<&[Vec<f64>]>,
    ) -> Result<(f64, f64)> {
        let k = r.k;
        let sep = self.record(r)?;
        if let (Some(o), Some(r)) = (self.observer.as_mut(), self.last.as_ref()) {
            debug_assert_eq!(r.k, k);
            o.observe(r, posterior, scan)?;
        }
        Ok(sep)
    }

    /// Records one tick; returns the closest pair of true agents at the tick and during the step
    /// after it (NaN with fewer than two), which the record did not hold before.
    pub fn record(&mut self, mut r: TickRecord) -> Result<(f64, f64)> {
        self.digest.update(&r);
        let xs: Vec<&[f64]> = r.agents.iter().map(|a| a.x.as_slice()).collect();
        let us: Vec<&[f64]> = r.agents.iter().map(|a| a.u.as_slice()).collect();
        let sep = self.separation.measure(r.k, &xs, &us);
        self.separation_log.add(r.k, sep, r.braked);
        r.min_separation = sep.at_tick;
        r.min_separation_between = sep.between;
        self.writer.write_tick(&r)?;
        if r.iterations > 0 || r.control_ms > 0.0 {
            self.control_ms.add(r.control_ms);
        }
        self.filter_ms.add(r.filter_ms);
        if let Some(o) = self.tracking {
            let xs: Vec<&[f64]> = r.agents.iter().map(|a| a.x.as_slice()).collect();
            let g = crate::metrics::gospa(&xs, &r.estimates, &self.position_indices, o.c, o.p)?
                .distance;
            let card = (r.estimates.len() as f64 - r.agents.len() as f64).abs();
            let var = r.cardinality_var;
            for (sum, v) in self.tracking_sums.iter_mut().zip([r.ospa, g, card, var]) {
                *sum += v;
            }
            self.tracking_n += 1;
        }
        if let Some(i) = self
            .keyframes
            .iter()
            .position(|f| f.first <= r.k && r.k <= f.last)
        {
            let covered = self.covered(&r)?;
            let f = &mut self.keyframes[i];
            if covered > f.best {
                (f.best, f.best_k) = (covered, r.k);
            }
            if f.formed_k.is_none() && covered as f64 >= FORMED_FRACTION * f.targets as f64 {
                f.formed_k = Some(r.k);
            }
            if r.k == f.last {
                f.at_end = covered;
            }
        }
        self.ticks = self.ticks.max(r.k);
        self.last = Some(r);
        Ok((sep.at_tick, sep.between))
    }

    /// The target points of tick `r` with an agent within 0.25 m.
    fn covered(&self, r: &TickRecord) -> Result<usize> {
        let positions: Vec<Vec<f64>> = r
            .agents
            .iter()
            .map(|a| self.position_indices.iter().map(|&i| a.x[i]).collect())
            .collect();
        let all: Vec<usize> = (0..self.position_indices.len()).collect();
        crate::metrics::count_within(&r.targets, &positions, &all, 0.25)
    }

    /// Writes summary.json and publishes the run directory.
    pub fn finish(
        mut self,
        s: &Scenario,
        mode: &str,
        wall_s: f64,
        extra: Value,
    ) -> Result<RunOutcome> {
        if let Some(o) = self.observer.as_mut() {
            o.finish()?;
        }
        let histories = self.writer.agent_histories(&self.position_indices)?;
        let columns = columns_of(s);
        let last = self
            .last
            .clone()
            .ok_or_else(|| RfsError::invalid("run", "no tick was recorded"))?;
        let targets = last.targets.clone();
        let positions: Vec<Vec<f64>> = last
            .agents
            .iter()
            .map(|a| self.position_indices.iter().map(|&i| a.x[i]).collect())
            .collect();
        // Each agent's nearest target, agents in parallel (each result is its own).
        let (err_axis, err_euclid): (Vec<Vec<f64>>, Vec<f64>) = positions
            .par_iter()
            .map(|p| nearest_target_error(p, &targets))
            .unzip();
        let settling: Vec<Value> = last
            .agents
            .iter()
            .map(|a| {
                let (t, p) = &histories[&a.id];
                let per_axis: Vec<Option<f64>> = (0..self.position_indices.len())
                    .map(|ax| settling_time(t, &p.iter().map(|q| q[ax]).collect::<Vec<_>>(), 0.02))
                    .collect();
                if per_axis.iter().any(Option::is_none) {
                    Value::Null
                } else {
                    json!(
                        per_axis
                            .iter()
                            .map(|v| v.unwrap_or(0.0) - t[0])
                            .fold(0.0, f64::max)
                    )
                }
            })
            .collect();
        // Positions are already extracted: the metrics index them in full.
        let all: Vec<usize> = (0..self.position_indices.len()).collect();
        let ae = crate::metrics::assignment_error(&targets, &positions, &all, 0.25)?;
        let (cm, cp) = (
            self.control_ms.quantile(0.5),
            self.control_ms.quantile(0.99),
        );
        let (fm, fp) = (self.filter_ms.quantile(0.5), self.filter_ms.quantile(0.99));
        let digest = self.digest.hex();
        let mut summary = json!({
            "scenario": s.name,
            "file": s.file,
            "mode": mode,
            "ticks": s.spec.steps,
            "dt": s.spec.dt,
            "seed": s.spec.seed,
            "model": {
                "name": s.model.name,
                "position_indices": s.model.position_indices,
                "state_columns": columns.state,
                "control_columns": columns.control,
            },
            "final": {
                "t": last.t,
                "agents": last.agents.len(),
                "ids": last.agents.iter().map(|a| a.id).collect::<Vec<_>>(),
                "positions": positions,
                "targets": targets,
                "error_axis": err_axis,
                "error_euclid": err_euclid,
                "settling_time_s": settling,
                "distance": last.cost,
                "assignment_error_mean": ae.mean_distance,
                "assignment_error_max": ae.max_distance,
                "targets_covered": crate::metrics::count_within(&targets, &positions, &all, 0.25)?,
            },
            "timing": {
                "control_step_ms": { "median": cm, "p99": cp },
                "filter_step_ms": { "median": fm, "p99": fp },
                "wall_s": wall_s,
            },
            "digest": digest,
        });
        if !self.keyframes.is_empty() {
            let dt = self.dt;
            summary["keyframes"] = self.keyframes.iter().map(|f| f.json(dt)).collect();
        }
        if let Some(o) = self.tracking {
            let n = self.tracking_n;
            let sums = self.tracking_sums;
            let mean = |i: usize| if n == 0 { f64::NAN } else { sums[i] / n as f64 };
            merge(
                &mut summary,
                json!({ "tracking": {
                    "ospa_mean": mean(0),
                    "gospa_mean": mean(1),
                    "cardinality_mae": mean(2),
                    // The filter's own spread of the count: Poisson for the GM-PHD (the
                    // expected count), sum r (1 - r) for the labeled filter.
                    "cardinality_var_mean": mean(3),
                    "ospa_c": o.c,
                    "ospa_p": o.p,
                }}),
            );
        }
        merge(
            &mut summary,
            json!({ "safety": self.separation_log.summary(s) }),
        );
        merge(&mut summary, extra);
        self.writer.finish(&summary)?;
        Ok(RunOutcome { summary, digest })
    }
}

fn merge(a: &mut Value, b: Value) {
    match (a, b) {
        (Value::Object(a), Value::Object(b)) => {
            for (k, v) in b {
                merge(a.entry(k).or_insert(Value::Null), v);
            }
        }
        (a, b) => *a = b,
    }
}

/// OSPA settings for tick records (positions; cut-off and order from `[filter]`).
#[derive(Debug, Clone, Copy)]
pub struct OspaSettings {
    /// Cut-off c.
    pub c: f64,
    /// Order p.
    pub p: f64,
}

impl OspaSettings {
    /// The scenario's settings (defaults c = 100, p = 1, Vo's).
    pub fn of(s: &Scenario) -> Self {
        let f = s.spec.filter.as_ref();
        Self {
            c: f.and_then(|f| f.ospa_cutoff).unwrap_or(100.0),
            p: f.and_then(|f| f.ospa_order).unwrap_or(1.0),
        }
    }
}

/// The record of one tick from what its stages produced: [`crate::stages::Stages::tick`]'s
/// outputs in process, [`TickOutputs::collected`] in the pipeline's supervisor. Both loops make
/// their records here, so their records, and hence their digests, are the same.
pub fn record_of(
    s: &Scenario,
    out: &TickOutputs,
    tracking: Option<OspaSettings>,
) -> Result<TickRecord> {
    let (k, truth, est, ctrl) = (out.k, &out.truth, &out.estimate, &out.control);
    let pos_idx = &s.model.position_indices;
    let ospa = match tracking {
        Some(o) => {
            let xs: Vec<&[f64]> = truth.iter().map(|a| a.x.as_slice()).collect();
            crate::metrics::ospa(&xs, &est.points, pos_idx, o.c, o.p)?.distance
        }
        None => f64::NAN,
    };
    Ok(TickRecord {
        k,
        t: k as f64 * s.spec.dt,
        cost: ctrl.distance,
        control_effort: ctrl.effort,
        control_norm: ctrl.controls.iter().map(|v| v * v).sum::<f64>().sqrt(),
        agents: truth
            .iter()
            .zip(&out.agent_controls)
            .map(|(a, u)| AgentRecord {
                id: a.id,
                x: a.x.clone(),
                u: u.clone(),
            })
            .collect(),
        expected_count: est.expected_count,
        estimates: est.points.clone(),
        labels: est.labeled.as_ref().map_or(vec![], |l| {
            l.labels
                .iter()
                .map(|l| [l.birth, u64::from(l.index)])
                .collect()
        }),
        existence: est.labeled.as_ref().map_or(vec![], |l| l.existence.clone()),
        cardinality_var: est
            .labeled
            .as_ref()
            .map_or(est.expected_count, |l| l.variance),
        targets: out.targets.clone(),
        ospa,
        iterations: ctrl.iterations,
        control_ms: out.control_ms,
        filter_ms: out.filter_ms,
        braked: ctrl.braked,
        min_separation: f64::NAN,
        min_separation_between: f64::NAN,
    })
}

/// Runs scenario `s` in one process into the run directory `out`. `on_tick(k, steps)` is called
/// after every tick (progress display).
pub fn run_in_process(
    s: &Scenario,
    out: &Path,
    on_tick: &mut dyn FnMut(u64, u64),
) -> Result<RunOutcome> {
    run_in_process_until(s, out, on_tick, &|| None)
}

/// [`run_in_process`] that asks `stop()` before every tick and before publishing: when it
/// gives a reason (e.g. "stopped by SIGINT"), the run ends with that error, its temporary
/// directory is removed and no run directory is written (an earlier one at `out` stays).
pub fn run_in_process_until(
    s: &Scenario,
    out: &Path,
    on_tick: &mut dyn FnMut(u64, u64),
    stop: &dyn Fn() -> Option<String>,
) -> Result<RunOutcome> {
    run_in_process_as(s, out, Arc::new(Csv), on_tick, stop, None)
}

/// [`run_in_process_until`] whose tables are written in `format` (the digest and summary.json
/// are the same in every format), and every tick shown to `observer` (the Rerun export).
pub fn run_in_process_as(
    s: &Scenario,
    out: &Path,
    format: Arc<dyn TableFormat>,
    on_tick: &mut dyn FnMut(u64, u64),
    stop: &dyn Fn() -> Option<String>,
    observer: Option<Box<dyn TickObserver>>,
) -> Result<RunOutcome> {
    let stopped = |reason: String| RfsError::Invalid {
        what: reason,
        problem: format!(
            "no run directory was written and its temporary directory was removed (an earlier one at {} is untouched)",
            out.display()
        ),
    };
    let wall = Instant::now();
    let mut st = crate::stages::build::stages(s)?;
    let tracking = (!st.estimator.is_perfect()).then(|| OspaSettings::of(s));
    let mut rec = RunRecorder::new_as(s, out, tracking, format)?;
    if let Some(o) = observer {
        rec.observe(o);
    }
    let steps = s.spec.steps as u64;
    let mut times = StageTimes::default();
    for k in 0..=steps {
        if let Some(reason) = stop() {
            return Err(stopped(reason));
        }
        // A stop inside the tick (the solvers ask crate::stop) ends it early with an error.
        let out = match st.tick(k) {
            Ok(out) => out,
            Err(e) => {
                return Err(match stop() {
                    Some(reason) => stopped(reason),
                    None => tick_error(s, k, e),
                });
            }
        };
        times.plant.add(out.plant_ms);
        if st.sensor.is_some() {
            times.sensor.add(out.sensor_ms);
        }
        times.filter.add(out.filter_ms);
        if k < steps {
            times.controller.add(out.control_ms);
        }
        let t = Instant::now();
        let scan = st.sensor.is_some().then_some(out.scan.as_slice());
        rec.record_seen(record_of(s, &out, tracking)?, &out.estimate.mixture, scan)?;
        times.record.add(t.elapsed().as_secs_f64() * 1e3);
        on_tick(k, steps);
    }
    if let Some(reason) = stop() {
        return Err(stopped(reason));
    }
    let extra = json!({ "timing": { "stage_ms": times.json() } });
    rec.finish(s, "in-process", wall.elapsed().as_secs_f64(), extra)
}

/// An error of tick `k`, with the tick and, for a value that overflowed, where to look.
fn tick_error(s: &Scenario, k: u64, e: RfsError) -> RfsError {
    match e {
        RfsError::NotFinite { what } => RfsError::Scenario {
            file: s.file.clone(),
            key: "model".into(),
            problem: format!(
                "tick {k}: {what} is not finite: the state overflowed (check dt, model.transition and model.control, and the initial values)"
            ),
        },
        e @ (RfsError::Scenario { .. } | RfsError::Io { .. } | RfsError::Stopped { .. }) => e,
        e => RfsError::invalid(format!("tick {k}"), e.to_string()),
    }
}

/// The run directory's columns for scenario `s`: its model's, with labels under the labeled filter.
fn columns_of(s: &Scenario) -> Columns {
    let mut c = Columns::of(&s.model);
    c.labeled = s.spec.filter.as_ref().map(|f| f.kind) == Some(crate::scenario::FilterKind::Lmb);
    c
}
