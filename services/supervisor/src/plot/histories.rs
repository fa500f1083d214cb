//! Time histories: `positions`, `controls` (zero-order-hold staircases), `cardinality` and `ospa`.

use super::axes::{Axis, chart, fit, time_axis};
use super::column;
use super::legend::{Entry, Mark, entry, legend_column, legend_row, split_legend_right};
use super::plot_err;
use super::series::{color, count_phrase, moving_targets, polylines, shown, steps_post, zoh};
use super::{AGENTS, FONT, LEGEND_ROW_H, MAX_CONTROLS, MAX_DRAWN, Model, RunData, TICKS, Track};
use crate::run_columns as cols;
use anyhow::{Result, bail};
use plotters::coord::Shift;
use plotters::prelude::*;

pub(super) fn positions<DB: DrawingBackend>(
    d: &RunData,
    root: &DrawingArea<DB, Shift>,
) -> Result<()> {
    let shown = shown(d, MAX_DRAWN);
    let body = root
        .titled(
            &format!(
                "{}: positions of {}",
                d.name,
                count_phrase(shown.len(), d.tracks.len())
            ),
            (FONT, 24),
        )
        .map_err(plot_err)?;
    let (main, side) = split_legend_right(&body);
    let panels = main.split_evenly((d.dims, 1));
    let tx = time_axis(d);
    // Fixed targets are drawn as their distinct coordinate values.
    let levels = |a: usize| -> Vec<f64> {
        if moving_targets(d) {
            return vec![];
        }
        let mut v: Vec<f64> = d
            .targets
            .values()
            .last()
            .into_iter()
            .flatten()
            .map(|p| p[a])
            .filter(|v| v.is_finite())
            .collect();
        v.sort_by(f64::total_cmp);
        v.dedup_by(|x, y| (*x - *y).abs() < 1e-9);
        v
    };
    let mut entries = Vec::new();
    for (a, panel) in panels.iter().enumerate() {
        let lv = levels(a);
        let vals = shown
            .iter()
            .flat_map(|(_, t)| t.p.iter().map(move |p| p[a]))
            .chain(lv.iter().copied());
        let ya = Axis::new(fit(vals, 0.05), 6);
        let last = a + 1 == panels.len();
        let mut chart = chart(
            panel,
            &tx,
            &ya,
            if last { "time [s]" } else { "" },
            &d.model.position(a),
        )?;
        for (i, (id, tr)) in shown.iter().enumerate() {
            let c = color(i);
            chart
                .draw_series(LineSeries::new(
                    tr.t.iter().zip(&tr.p).map(|(t, p)| (*t, p[a])),
                    c.stroke_width(2),
                ))
                .map_err(plot_err)?;
            if a == 0 {
                entries.push(entry(format!("agent {id}"), Mark::Line(c)));
            }
        }
        for v in &lv {
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(tx.lo, *v), (tx.hi, *v)],
                    6,
                    4,
                    BLACK.stroke_width(1),
                ))
                .map_err(plot_err)?;
        }
        if a == 0 && !lv.is_empty() {
            entries.push(entry("target values", Mark::Dashed(BLACK)));
        }
    }
    legend_column(&side, &entries)
}

/// Control components any of `shown` has a value of.
pub(super) fn control_axes(shown: &[(&u64, &Track)]) -> Vec<usize> {
    (0..3)
        .filter(|&a| {
            shown
                .iter()
                .any(|(_, t)| t.u.iter().any(|u| u[a].is_finite()))
        })
        .collect()
}

/// Scale and unit for accelerations of largest magnitude `max` [m/s²].
pub(super) fn accel_unit(max: f64) -> (f64, &'static str) {
    if !(max.is_finite() && max > 0.0) || max >= 0.1 {
        (1.0, "m/s²")
    } else if max >= 1e-4 {
        (1e3, "mm/s²")
    } else {
        (1e6, "µm/s²")
    }
}

pub(super) fn controls<DB: DrawingBackend>(
    d: &RunData,
    root: &DrawingArea<DB, Shift>,
) -> Result<()> {
    let shown = shown(d, MAX_CONTROLS);
    let axes = control_axes(&shown);
    if axes.is_empty() {
        bail!("{AGENTS} has no control values");
    }
    let max = shown
        .iter()
        .flat_map(|(_, t)| t.u.iter().flat_map(|u| u.iter().copied()))
        .filter(|v| v.is_finite())
        .fold(0.0f64, |m, v| m.max(v.abs()));
    let (scale, unit) = match d.model {
        Model::Other => (1.0, ""),
        _ => accel_unit(max),
    };
    let body = root
        .titled(
            &format!(
                "{}: control inputs of {} (zero-order hold)",
                d.name,
                count_phrase(shown.len(), d.tracks.len())
            ),
            (FONT, 24),
        )
        .map_err(plot_err)?;
    let (main, side) = split_legend_right(&body);
    let panels = main.split_evenly((axes.len(), 1));
    let tx = time_axis(d);
    for (j, (&a, panel)) in axes.iter().zip(&panels).enumerate() {
        let series: Vec<Vec<Vec<(f64, f64)>>> = shown
            .iter()
            .map(|(_, tr)| {
                let u: Vec<f64> = tr.u.iter().map(|u| u[a] * scale).collect();
                zoh(&tr.t, &u, d.dt, d.t_end)
            })
            .collect();
        let vals = series.iter().flatten().flatten().map(|p| p.1);
        let ya = Axis::new(fit(vals, 0.05), 6);
        let last = j + 1 == axes.len();
        let mut chart = chart(
            panel,
            &tx,
            &ya,
            if last { "time [s]" } else { "" },
            &d.model.control(a, unit),
        )?;
        for (i, segs) in series.into_iter().enumerate() {
            let c = color(i);
            for seg in segs {
                chart
                    .draw_series(LineSeries::new(seg, c.stroke_width(2)))
                    .map_err(plot_err)?;
            }
        }
    }
    let entries: Vec<Entry> = shown
        .iter()
        .enumerate()
        .map(|(i, (id, _))| entry(format!("agent {id}"), Mark::Line(color(i))))
        .collect();
    legend_column(&side, &entries)
}

pub(super) fn cardinality<DB: DrawingBackend>(
    d: &RunData,
    root: &DrawingArea<DB, Shift>,
) -> Result<()> {
    let t = column(&d.ticks, TICKS, cols::T)?;
    let blue = RGBColor(40, 90, 200);
    let red = RGBColor(200, 40, 40);
    // (column, label, colour, line width, drawn as a staircase)
    let spec = [
        (cols::TRUE_COUNT, "true", BLACK, 3, true),
        (cols::EXTRACTED_COUNT, "extracted estimates", blue, 2, true),
        (
            cols::EXPECTED_COUNT,
            "expected (sum of weights)",
            red,
            2,
            false,
        ),
    ];
    let data: Vec<_> = spec
        .iter()
        .filter_map(|&(c, label, col, w, stairs)| {
            d.ticks.column(c).ok().map(|v| (label, v, col, w, stairs))
        })
        .collect();
    if data.is_empty() {
        bail!(
            "{TICKS} has none of the columns `{}`, `{}`, `{}`",
            cols::TRUE_COUNT,
            cols::EXPECTED_COUNT,
            cols::EXTRACTED_COUNT
        );
    }
    let body = root
        .titled(
            &format!("{}: true and estimated number of agents", d.name),
            (FONT, 24),
        )
        .map_err(plot_err)?;
    let (legend_area, plot) = body.split_vertically(LEGEND_ROW_H);
    let entries: Vec<Entry> = data
        .iter()
        .map(|(label, _, c, _, _)| entry(*label, Mark::Line(*c)))
        .collect();
    legend_row(&legend_area, &entries)?;
    let ya = Axis::counts(data.iter().flat_map(|(_, v, ..)| v.iter().copied()));
    let mut chart = chart(&plot, &time_axis(d), &ya, "time [s]", "number of agents")?;
    for (_, v, c, w, stairs) in &data {
        let segs = if *stairs {
            steps_post(&t, v)
        } else {
            polylines(&t, v)
        };
        for seg in segs {
            chart
                .draw_series(LineSeries::new(seg, c.stroke_width(*w)))
                .map_err(plot_err)?;
        }
    }
    Ok(())
}

/// "c = 1 m, p = 1", or a note that the run did not record them.
pub(super) fn ospa_params(d: &RunData) -> String {
    match d.ospa {
        Some((c, p)) => format!("c = {c} m, p = {p}"),
        None => "c and p not recorded".into(),
    }
}

pub(super) fn ospa<DB: DrawingBackend>(d: &RunData, root: &DrawingArea<DB, Shift>) -> Result<()> {
    let t = column(&d.ticks, TICKS, cols::T)?;
    let v = column(&d.ticks, TICKS, cols::OSPA)?;
    let body = root
        .titled(
            &format!("{}: OSPA of the estimates ({})", d.name, ospa_params(d)),
            (FONT, 24),
        )
        .map_err(plot_err)?;
    let max = v
        .iter()
        .copied()
        .filter(|x| x.is_finite())
        .fold(0.0f64, f64::max);
    let top = if max > 0.0 { 1.05 * max } else { 1.0 };
    let ya = Axis::new((0.0, top), 6);
    let mut chart = chart(&body, &time_axis(d), &ya, "time [s]", "OSPA [m]")?;
    // Ticks without an OSPA value (NaN) break the line.
    for seg in polylines(&t, &v) {
        chart
            .draw_series(LineSeries::new(seg, RGBColor(40, 90, 200).stroke_width(2)))
            .map_err(plot_err)?;
    }
    Ok(())
}
