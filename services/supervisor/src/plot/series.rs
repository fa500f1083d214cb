//! What the run figures draw from the tables: zero-order-hold and step series, polylines split at gaps, colours, which agents and ticks are shown.

use super::{RunData, Track};
use crate::run_columns as cols;
use plotters::prelude::*;

// ---------------------------------------------------------------------------------------------
// Series helpers.

/// Zero-order hold: sample `u[i]` held over `[t[i], t[i] + dt)`, clipped at `t_end` (the last
/// tick, whose control is never applied). Consecutive samples join with a vertical riser; missing
/// samples (NaN) and gaps in time break the staircase into separate polylines.
pub(super) fn zoh(t: &[f64], u: &[f64], dt: f64, t_end: f64) -> Vec<Vec<(f64, f64)>> {
    let eps = 1e-6 * dt.abs().max(1e-300);
    let mut out: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut cur: Vec<(f64, f64)> = Vec::new();
    for (&ti, &ui) in t.iter().zip(u) {
        if !(ti.is_finite() && ui.is_finite()) || ti >= t_end - eps {
            if !cur.is_empty() {
                out.push(std::mem::take(&mut cur));
            }
            continue;
        }
        let joins = cur.last().is_some_and(|p| (p.0 - ti).abs() <= eps);
        if !joins && !cur.is_empty() {
            out.push(std::mem::take(&mut cur));
        }
        cur.push((ti, ui));
        cur.push(((ti + dt).min(t_end), ui));
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

/// A staircase through samples `(t[i], v[i])`: each value holds until the next sample, where the
/// line steps; the last value is a point at the last time. NaN samples break the line.
pub(super) fn steps_post(t: &[f64], v: &[f64]) -> Vec<Vec<(f64, f64)>> {
    let mut out: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut cur: Vec<(f64, f64)> = Vec::new();
    for (&ti, &vi) in t.iter().zip(v) {
        if !(ti.is_finite() && vi.is_finite()) {
            if !cur.is_empty() {
                out.push(std::mem::take(&mut cur));
            }
            continue;
        }
        if let Some(&(_, prev)) = cur.last() {
            cur.push((ti, prev));
        }
        cur.push((ti, vi));
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

/// The samples `(t[i], v[i])` as polylines, broken at NaN samples.
pub(super) fn polylines(t: &[f64], v: &[f64]) -> Vec<Vec<(f64, f64)>> {
    let mut out: Vec<Vec<(f64, f64)>> = vec![vec![]];
    for (&ti, &vi) in t.iter().zip(v) {
        if ti.is_finite() && vi.is_finite() {
            out.last_mut().expect("never empty").push((ti, vi));
        } else if out.last().is_some_and(|s| !s.is_empty()) {
            out.push(vec![]);
        }
    }
    out.retain(|s| !s.is_empty());
    out
}

/// The tab10 palette, then two more: distinct colours for up to 12 agents.
pub(super) const PALETTE: [RGBColor; 12] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
    RGBColor(0, 0, 128),
    RGBColor(128, 128, 0),
];

pub(super) fn color(i: usize) -> RGBColor {
    PALETTE.get(i).copied().unwrap_or_else(|| {
        let c = Palette99::pick(i).to_rgba();
        RGBColor(c.0, c.1, c.2)
    })
}

/// "4 agents", or "12 of 82 agents" when only some are drawn.
pub(super) fn count_phrase(drawn: usize, total: usize) -> String {
    let noun = if total == 1 { "agent" } else { "agents" };
    if drawn == total {
        format!("{total} {noun}")
    } else {
        format!("{drawn} of {total} {noun}")
    }
}

/// The first `n` agents by id.
pub(super) fn shown(d: &RunData, n: usize) -> Vec<(&u64, &Track)> {
    d.tracks.iter().take(n).collect()
}

/// True when the targets move during the run (a rotating formation).
pub(super) fn moving_targets(d: &RunData) -> bool {
    match (d.targets.values().next(), d.targets.values().last()) {
        (Some(a), Some(b)) => a != b,
        _ => false,
    }
}

pub(super) fn has_ospa(d: &RunData) -> bool {
    d.ticks
        .column(cols::OSPA)
        .map(|v| v.iter().any(|x| x.is_finite()))
        .unwrap_or(false)
}

/// Up to `n` ticks evenly spaced over the run, first and last included.
pub(super) fn snapshot_ticks(d: &RunData, n: usize) -> Vec<u64> {
    let ks: Vec<u64> = d.tick_time.keys().copied().collect();
    if ks.is_empty() || n == 0 {
        return vec![];
    }
    let mut out: Vec<u64> = (0..n)
        .map(|s| ks[s * (ks.len() - 1) / (n - 1).max(1)])
        .collect();
    out.dedup();
    out
}

/// Positions (x-y) of the agents alive at time `t`.
pub(super) fn agents_at(d: &RunData, t: f64) -> Vec<(f64, f64)> {
    let eps = 1e-6 * d.dt;
    d.tracks
        .values()
        .filter_map(|tr| {
            tr.t.iter()
                .position(|&v| (v - t).abs() <= eps)
                .map(|i| (tr.p[i][0], tr.p[i][1]))
        })
        .collect()
}
