//! Offline tracking: simulate recorded scans from a scenario (`supervisor scans`) and run the GM-PHD
//! filter over recorded scans (`supervisor track`).
//!
//! `scans` uses the closed loop's own plant and sensor with zero controls, so a scenario's births,
//! deaths, noise and clutter mean the same thing offline and in the loop.
//!
//! `track` predicts over the time that really elapsed between two scans: a gap of `m` steps of `dt`
//! (from the scans' `t`) is one prediction with the model over `m dt`, the filter's process noise
//! accumulated over the `m` steps and survival `p_S^m` (see [`Scenario::model_over_steps`]); the
//! birth intensity enters once per scan, as after a single step. The elapsed time must be a whole
//! number of steps (within [`STEP_TOLERANCE`] of one). The first scan is one step after the prior.

use super::closed_loop::OspaSettings;
use super::output_dir::{AtomicDir, OutputKind};
use super::summary::median_p99;
use crate::error::{Problem, Result, RfsError, problem};
use crate::lmb::Lmb;
use crate::metrics::tracks::{LabelSwitches, Tracks, ospa2};
use crate::phd::io::{EstimateFrame, JsonlWriter, Recorded, Scan, TruthFrame};
use crate::phd::{GmPhd, PhdParams, PhdState};
use crate::scenario::FilterKind;
use crate::scenario::Scenario;
use serde_json::json;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// How far (as a fraction of `dt`) the time between two scans may be from a whole number of steps.
pub const STEP_TOLERANCE: f64 = 1e-3;

/// The longest gap between two scans, in steps: over a longer one the prediction says nothing
/// of the swarm (and a `k` of 1e15 is a typo, not a recording).
pub const MAX_GAP_STEPS: u64 = 1_000_000;

/// Simulated truth and scans for ticks `0..=steps`.
pub fn simulate_scans(s: &Scenario) -> Result<(Vec<Scan>, Vec<TruthFrame>)> {
    let mut plant = crate::stages::build::plant(s)?;
    let sensor = crate::stages::build::sensor(s)?.ok_or_else(|| RfsError::Scenario {
        file: s.file.clone(),
        key: "sensor".into(),
        problem: "missing section: simulating scans needs a [sensor]".into(),
    })?;
    let nu = s.model.nu();
    let mut scans = Vec::new();
    let mut truth = Vec::new();
    for k in 0..=s.spec.steps as u64 {
        crate::stop::check("scans")?;
        let t = k as f64 * s.spec.dt;
        let agents = plant.agents().to_vec();
        scans.push(Scan {
            k,
            t,
            z: sensor.scan(k, &agents),
        });
        truth.push(TruthFrame {
            k,
            t,
            x: agents.iter().map(|a| a.x.clone()).collect(),
            id: Some(agents.iter().map(|a| a.id).collect()),
        });
        if k < s.spec.steps as u64 {
            plant.step(k, &vec![vec![0.0; nu]; agents.len()])?;
        }
    }
    Ok((scans, truth))
}

/// Writes `scans.jsonl` and `truth.jsonl` of scenario `s` into `out` (atomically).
pub fn write_scans(s: &Scenario, out: &Path) -> Result<PathBuf> {
    let (scans, truth) = simulate_scans(s)?;
    let dir = AtomicDir::create(out, OutputKind::Scans)?;
    crate::phd::io::write_scans(&dir.path().join("scans.jsonl"), &scans)?;
    crate::phd::io::write_truth(&dir.path().join("truth.jsonl"), &truth)?;
    dir.commit()
}

/// Runs the scenario's GM-PHD filter over `scans` (and scores it against `truth` when given);
/// writes `estimates.jsonl` and `summary.json` into `out` (atomically). Returns the summary.
/// Errors name the scans and truth by position (`scans:3` is the third scan); [`track_recorded`]
/// names the files and lines.
pub fn track(
    s: &Scenario,
    scans: &[Scan],
    truth: Option<&[TruthFrame]>,
    out: &Path,
) -> Result<serde_json::Value> {
    let scans = Recorded::in_memory("scans", scans.to_vec());
    let truth = truth.map(|t| Recorded::in_memory("truth", t.to_vec()));
    track_recorded(s, &scans, truth.as_ref(), out)
}

/// The number of steps of `dt` from `t0` to `t1`, or why it is not a whole positive number.
fn steps_between(t0: f64, t1: f64, dt: f64) -> std::result::Result<u64, Problem> {
    let m = (t1 - t0) / dt;
    let whole = m.round();
    if !(whole >= 1.0 && (m - whole).abs() <= STEP_TOLERANCE && whole < 9.0e15) {
        return Err(problem!(
            "t = {t1} is {m} steps of dt = {dt} s after the previous scan (t = {t0}): the filter \
             predicts whole steps, so scans must be a whole number (at least 1) of steps apart"
        ));
    }
    Ok(whole as u64)
}

/// The whole steps of `dt` from a scan at `t0` (step `k0`) to one at `t1`, at most
/// [`MAX_GAP_STEPS`], or why not.
pub fn gap_steps(t0: f64, t1: f64, k0: u64, dt: f64) -> std::result::Result<u64, Problem> {
    let m = steps_between(t0, t1, dt)?;
    if m > MAX_GAP_STEPS {
        return Err(problem!(
            "t = {} is {m} steps of dt = {dt} s after the previous scan (k {k0}, t = {t0}): gaps of more than {MAX_GAP_STEPS} steps are refused (over one the prediction says nothing of the swarm)",
            crate::scenario::num(t1),
        ));
    }
    Ok(m)
}

/// Checks that the truth frames match the scans one for one (same `k`), naming files and lines.
fn check_truth(scans: &Recorded<Scan>, truth: &Recorded<TruthFrame>, dt: f64) -> Result<()> {
    let at = |loc: String, problem: String| RfsError::Io {
        path: loc,
        problem: format!("{problem}: truth frames must match the scans one for one"),
    };
    let (ns, nt) = (scans.records.len(), truth.records.len());
    for i in 0..ns.min(nt) {
        let (a, b) = (&truth.records[i], &scans.records[i]);
        if a.k == b.k && (a.t - b.t).abs() > STEP_TOLERANCE * dt {
            return Err(at(
                truth.location(i),
                format!(
                    "t {} does not match the scan on {} (k {}, t {})",
                    a.t,
                    scans.location(i),
                    b.k,
                    b.t
                ),
            ));
        }
        if a.k != b.k {
            return Err(at(
                truth.location(i),
                format!(
                    "k {} does not match the scan on {} (k {})",
                    a.k,
                    scans.location(i),
                    b.k
                ),
            ));
        }
    }
    if nt > ns {
        return Err(at(
            truth.location(ns),
            format!(
                "k {} has no scan ({} ends after {ns} scans)",
                truth.records[ns].k, scans.name
            ),
        ));
    }
    if ns > nt {
        let last = match truth.lines.last() {
            Some(l) => format!("ends after line {l} ({nt} frames)"),
            None => "is empty".into(),
        };
        return Err(at(
            truth.name.clone(),
            format!(
                "{last}, but the scan on {} (k {}) has no truth frame",
                scans.location(nt),
                scans.records[nt].k
            ),
        ));
    }
    Ok(())
}

/// [`track`] on scans and truth read with [`crate::phd::io::read_scans_recorded`] and
/// [`crate::phd::io::read_truth_recorded`]: errors name the file and line.
pub fn track_recorded(
    s: &Scenario,
    scans: &Recorded<Scan>,
    truth: Option<&Recorded<TruthFrame>>,
    out: &Path,
) -> Result<serde_json::Value> {
    let wall = Instant::now();
    if scans.records.is_empty() {
        return Err(RfsError::Io {
            path: scans.name.clone(),
            problem: "no scans: the scans are empty (nothing to track)".into(),
        });
    }
    if let Some(t) = truth {
        check_truth(scans, t, s.spec.dt)?;
    }
    let mut filter = Tracker::new(s)?;
    let labeled = filter.is_labeled();
    // Elapsed whole steps before each scan (the first scan is one step after the prior).
    let mut gaps = vec![1];
    for (i, w) in scans.records.windows(2).enumerate() {
        let at = |problem: Problem| RfsError::Io {
            path: scans.location(i + 1),
            problem: problem.into(),
        };
        // `t` decides the steps that elapsed (`k` only labels the scan).
        gaps.push(gap_steps(w[0].t, w[1].t, w[0].k, s.spec.dt).map_err(at)?);
    }
    let mut switches = LabelSwitches::default();
    let (mut true_tracks, mut est_tracks) = (Tracks::new(), Tracks::new());
    let mut card_var = Vec::new();
    let mut sampled = 0usize;
    let ospa_cfg = OspaSettings::of(s);
    let pos = &s.model.position_indices;
    let dir = AtomicDir::create(out, OutputKind::Track)?;
    let mut w = JsonlWriter::create(&dir.path().join("estimates.jsonl"))?;
    let (mut step_ms, mut ospa, mut gospa, mut card) = (vec![], vec![], vec![], vec![]);
    for (i, scan) in scans.records.iter().enumerate() {
        crate::stop::check("track")?;
        let t0 = Instant::now();
        let fail = |e: RfsError| RfsError::Io {
            path: scans.location(i),
            problem: format!("scan k = {}: {e}", scan.k),
        };
        let frame = filter.step(gaps[i], scan).map_err(fail)?;
        step_ms.push(t0.elapsed().as_secs_f64() * 1e3);
        w.write_estimate(&frame)?;
        if let Some(t) = truth {
            let x = &t.records[i].x;
            ospa.push(crate::metrics::ospa(x, &frame.x, pos, ospa_cfg.c, ospa_cfg.p)?.distance);
            gospa.push(crate::metrics::gospa(x, &frame.x, pos, ospa_cfg.c, ospa_cfg.p)?.distance);
            card.push((frame.x.len() as f64 - x.len() as f64).abs());
            if let (Some(labels), Some(ids)) = (&frame.label, &t.records[i].id) {
                switches.add(x, ids, &frame.x, labels, pos, ospa_cfg.c)?;
                for (xi, id) in x.iter().zip(ids) {
                    true_tracks
                        .entry([*id, 0])
                        .or_default()
                        .insert(i, xi.clone());
                }
                for (e, l) in frame.x.iter().zip(labels) {
                    est_tracks.entry(*l).or_default().insert(i, e.clone());
                }
            }
        }
        card_var.extend(frame.cardinality_var);
        sampled += frame.sampled_groups.unwrap_or(0);
    }
    w.finish()?;
    let (m, p99) = median_p99(&step_ms);
    let mean = |v: &[f64]| {
        if v.is_empty() {
            serde_json::Value::Null
        } else {
            json!(v.iter().sum::<f64>() / v.len() as f64)
        }
    };
    let summary = json!({
        "scenario": s.name,
        "scans": scans.records.len(),
        // Scans that followed a gap (more than one step after the previous scan), and the steps
        // without a scan in those gaps.
        "gaps": {
            "count": gaps.iter().filter(|&&m| m > 1).count(),
            "missing_steps": gaps.iter().map(|&m| m - 1).sum::<u64>(),
        },
        "tracking": {
            "ospa_mean": mean(&ospa),
            "gospa_mean": mean(&gospa),
            "cardinality_mae": mean(&card),
            "ospa_c": ospa_cfg.c,
            "ospa_p": ospa_cfg.p,
            "final_expected_cardinality": filter.expected_cardinality(),
        },
        "filter": if labeled { "lmb" } else { "phd" },
        // The labeled filter: the count's spread and the tracks' identities against the truth's ids.
        "labeled": if labeled {
            json!({
                "cardinality_var_mean": mean(&card_var),
                // Association groups over `filter.hypotheses`, whose marginals were sampled.
                "sampled_groups": sampled,
                "tracks": est_tracks.len(),
                "label_switches": truth.map(|_| switches.switches),
                "target_scans": truth.map(|_| switches.target_scans),
                "switches_per_100_target_scans": truth.map(|_| switches.per_100()),
                "ospa2": match truth {
                    Some(_) => json!(ospa2(&true_tracks, &est_tracks, pos, ospa_cfg.c, ospa_cfg.p)?),
                    None => serde_json::Value::Null,
                },
            })
        } else {
            serde_json::Value::Null
        },
        "timing": { "filter_step_ms": { "median": m, "p99": p99 }, "wall_s": wall.elapsed().as_secs_f64() },
    });
    std::fs::write(
        dir.path().join("summary.json"),
        serde_json::to_string_pretty(&summary).expect("JSON") + "\n",
    )
    .map_err(|e| RfsError::Io {
        path: out.display().to_string(),
        problem: e.to_string(),
    })?;
    dir.commit()?;
    Ok(summary)
}

/// A scenario's filter stepping over scans one at a time: the GM-PHD, or the labeled filter under
/// `[filter] kind = "lmb"`, from the scenario's `[initial]` (often empty) as its prior. A scan may
/// come any whole number of steps after the previous one: the prediction then uses the model over
/// those steps, the process noise accumulated over them and `p_S^m` (the birth intensity enters
/// once). [`track`] runs one over recorded scans; the Python package steps one.
pub struct Tracker {
    filter: Filter,
    model: crate::dynamics::LinearModel,
    params: PhdParams,
    scenario: Scenario,
    /// The model and the GM-PHD parameters over each gap of more than one step seen so far.
    over_gap: BTreeMap<u64, (crate::dynamics::LinearModel, PhdParams)>,
}

/// The filter a [`Tracker`] steps.
enum Filter {
    Phd(Box<GmPhd>),
    Lmb(Box<Lmb>),
}

impl Tracker {
    /// The filter of scenario `s` (its `[filter]`, `[sensor]` and `[model]`).
    pub fn new(s: &Scenario) -> Result<Self> {
        let params = crate::stages::build::phd_params(s)?;
        let labeled = s.spec.filter.as_ref().map(|f| f.kind) == Some(FilterKind::Lmb);
        let filter = if labeled {
            Filter::Lmb(Box::new(Lmb::with_prior(
                crate::stages::build::lmb_params(s)?,
                &s.initial,
            )?))
        } else {
            Filter::Phd(Box::new(GmPhd::with_prior(
                params.clone(),
                s.initial.clone(),
            )?))
        };
        Ok(Self {
            filter,
            model: s.model.clone(),
            params,
            scenario: s.clone(),
            over_gap: BTreeMap::new(),
        })
    }

    /// Whether this is the labeled filter (its estimates carry track labels).
    pub fn is_labeled(&self) -> bool {
        matches!(self.filter, Filter::Lmb(_))
    }

    /// The model of one step.
    pub fn model(&self) -> &crate::dynamics::LinearModel {
        &self.model
    }

    /// The measurement dimension.
    pub fn nz(&self) -> usize {
        self.params.nz()
    }

    /// One scan, `steps` (at least 1) steps of `dt` after the previous one (or the prior). On
    /// error the filter is unchanged.
    pub fn step(&mut self, steps: u64, scan: &Scan) -> Result<EstimateFrame> {
        if steps == 0 || steps > MAX_GAP_STEPS {
            return Err(RfsError::invalid(
                "steps since the previous scan",
                format!("{steps}: must be 1 to {MAX_GAP_STEPS}"),
            ));
        }
        let gap = if steps == 1 {
            None
        } else {
            Some(match self.over_gap.entry(steps) {
                std::collections::btree_map::Entry::Occupied(e) => &*e.into_mut(),
                std::collections::btree_map::Entry::Vacant(e) => {
                    let (model, q) = self.scenario.model_over_steps(steps, &self.params.q)?;
                    let mut gp = self.params.clone();
                    gp.q = q;
                    gp.p_s = self.params.p_s.powf(steps as f64);
                    &*e.insert((model, gp))
                }
            })
        };
        match (&mut self.filter, gap) {
            (Filter::Phd(f), None) => {
                let rep = f.step(&self.model, None, &scan.z)?;
                EstimateFrame::from_step(scan.k, scan.t, &rep, f)
            }
            // A filter with the gap's parameters continues from this one's state, which then
            // continues from its.
            (Filter::Phd(f), Some((model, gp))) => {
                let mut g = GmPhd::with_prior(gp.clone(), f.posterior().clone())?;
                let rep = g.step(model, None, &scan.z)?;
                let frame = EstimateFrame::from_step(scan.k, scan.t, &rep, &g)?;
                let steps = f.state().steps + 1;
                f.restore(PhdState {
                    steps,
                    posterior: g.posterior().clone(),
                })?;
                Ok(frame)
            }
            (Filter::Lmb(f), None) => {
                let rep = f.step(&self.model, None, &scan.z)?;
                Ok(EstimateFrame::from_lmb(scan.k, scan.t, &rep, f))
            }
            (Filter::Lmb(f), Some((model, gp))) => {
                let mut lp = f.params().clone();
                lp.phd = gp.clone();
                let mut g = Lmb::with_prior(lp, &crate::mixture::Mixture::new(gp.nx())?)?;
                g.restore(f.snapshot())?;
                let rep = g.step(model, None, &scan.z)?;
                let frame = EstimateFrame::from_lmb(scan.k, scan.t, &rep, &g);
                f.restore(g.snapshot())?;
                Ok(frame)
            }
        }
    }

    /// The expected number of targets.
    pub fn expected_cardinality(&self) -> f64 {
        match &self.filter {
            Filter::Phd(f) => f.expected_cardinality(),
            Filter::Lmb(f) => f.expected_cardinality(),
        }
    }

    /// The posterior intensity: the GM-PHD's mixture, or the labeled filter's tracks as one
    /// (each track's components weighted by its existence).
    pub fn intensity(&self) -> std::borrow::Cow<'_, crate::mixture::Mixture> {
        match &self.filter {
            Filter::Phd(f) => std::borrow::Cow::Borrowed(f.posterior()),
            Filter::Lmb(f) => std::borrow::Cow::Owned(f.state().intensity()),
        }
    }
}
