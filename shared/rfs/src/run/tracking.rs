//! Offline tracking: simulate recorded scans from a scenario (`supervisor scans`) and run the GM-PHD
//! filter over recorded scans (`supervisor track`).
//!
//! `scans` uses the closed loop's own plant and sensor with zero controls, so a scenario's births,
//! deaths, noise and clutter mean the same thing offline and in the loop.

use super::closed_loop::{OspaSettings, build_plant, build_sensor};
use super::summary::median_p99;
use super::writer::AtomicDir;
use crate::error::{Result, RfsError};
use crate::phd::GmPhd;
use crate::phd::io::{EstimateFrame, JsonlWriter, Scan, TruthFrame};
use crate::scenario::Scenario;
use serde_json::json;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Simulated truth and scans for ticks `0..=steps`.
pub fn simulate_scans(s: &Scenario) -> Result<(Vec<Scan>, Vec<TruthFrame>)> {
    let mut plant = build_plant(s)?;
    let sensor = build_sensor(s)?.ok_or_else(|| RfsError::Scenario {
        file: s.file.clone(),
        key: "sensor".into(),
        problem: "missing section: simulating scans needs a [sensor]".into(),
    })?;
    let nu = s.model.nu();
    let mut scans = Vec::new();
    let mut truth = Vec::new();
    for k in 0..=s.spec.steps as u64 {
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
    let dir = AtomicDir::create(out, "scans.jsonl")?;
    crate::phd::io::write_scans(&dir.path().join("scans.jsonl"), &scans)?;
    crate::phd::io::write_truth(&dir.path().join("truth.jsonl"), &truth)?;
    dir.commit()
}

/// Runs the scenario's GM-PHD filter over `scans` (and scores it against `truth` when given);
/// writes `estimates.jsonl` and `summary.json` into `out` (atomically). Returns the summary.
pub fn track(
    s: &Scenario,
    scans: &[Scan],
    truth: Option<&[TruthFrame]>,
    out: &Path,
) -> Result<serde_json::Value> {
    let wall = Instant::now();
    let params = crate::stages::estimator::phd_params(s)?;
    let mut filter = GmPhd::with_prior(params, s.initial.clone())?;
    if let Some(t) = truth
        && (t.len() != scans.len() || t.iter().zip(scans).any(|(a, b)| a.k != b.k))
    {
        return Err(RfsError::invalid(
            "truth",
            "truth frames must match the scans one for one (same k on every line)",
        ));
    }
    let ospa_cfg = OspaSettings::of(s);
    let pos = &s.model.position_indices;
    let dir = AtomicDir::create(out, "summary.json")?;
    let mut w = JsonlWriter::create(&dir.path().join("estimates.jsonl"))?;
    let (mut step_ms, mut ospa, mut gospa, mut card) = (vec![], vec![], vec![], vec![]);
    for (i, scan) in scans.iter().enumerate() {
        let t0 = Instant::now();
        let rep = filter.step(&s.model, None, &scan.z).map_err(|e| {
            RfsError::invalid(
                format!("scan k = {} (line {})", scan.k, i + 1),
                e.to_string(),
            )
        })?;
        step_ms.push(t0.elapsed().as_secs_f64() * 1e3);
        w.write_estimate(&EstimateFrame::from_report(scan.k, scan.t, &rep))?;
        if let Some(t) = truth {
            let x = &t[i].x;
            ospa.push(
                crate::metrics::ospa(x, &rep.estimates, pos, ospa_cfg.c, ospa_cfg.p)?.distance,
            );
            gospa.push(
                crate::metrics::gospa(x, &rep.estimates, pos, ospa_cfg.c, ospa_cfg.p)?.distance,
            );
            card.push((rep.estimates.len() as f64 - x.len() as f64).abs());
        }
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
        "scans": scans.len(),
        "tracking": {
            "ospa_mean": mean(&ospa),
            "gospa_mean": mean(&gospa),
            "cardinality_mae": mean(&card),
            "ospa_c": ospa_cfg.c,
            "ospa_p": ospa_cfg.p,
            "final_expected_cardinality": filter.expected_cardinality(),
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
