//! The `separation` figure: the closest pair of true agents at each tick and the closest approach
//! during each step (ticks.csv's `min_separation` and `min_separation_between`), against the
//! run's safety radius (`summary.json`'s `safety.radius`: the enforced minimum separation if the
//! run had one, else 0.5 m).

use super::axes::{Axis, chart, time_axis};
use super::legend::{Mark, entry, legend_row};
use super::series::polylines;
use super::{FONT, LEGEND_ROW_H, Result, RunData, Shift, TICKS, cols, column, plot_err};
use plotters::prelude::*;

/// Whether the run's ticks.csv has the separation columns.
pub(super) fn has_separation(d: &RunData) -> bool {
    [cols::MIN_SEPARATION, cols::MIN_SEPARATION_BETWEEN]
        .iter()
        .all(|c| d.ticks.col(c).is_some())
}

/// Draws the figure.
pub(super) fn separation<DB: DrawingBackend>(
    d: &RunData,
    root: &DrawingArea<DB, Shift>,
) -> Result<()> {
    let t = column(&d.ticks, TICKS, cols::T)?;
    let at = column(&d.ticks, TICKS, cols::MIN_SEPARATION)?;
    let during = column(&d.ticks, TICKS, cols::MIN_SEPARATION_BETWEEN)?;
    let (radius, enforced) = d.safety;
    let title = match enforced {
        Some(m) => format!(
            "{}: closest pair of agents (minimum separation {m} m enforced)",
            d.name
        ),
        None => format!("{}: closest pair of agents", d.name),
    };
    let body = root.titled(&title, (FONT, 24)).map_err(plot_err)?;
    let (legend_area, plot) = body.split_vertically(LEGEND_ROW_H);
    let max = at
        .iter()
        .chain(&during)
        .copied()
        .filter(|x| x.is_finite())
        .fold(radius, f64::max);
    let ya = Axis::new((0.0, 1.05 * max), 6);
    let xa = time_axis(d);
    let mut chart = chart(&plot, &xa, &ya, "time [s]", "distance [m]")?;
    let (c_at, c_during) = (RGBColor(40, 90, 200), RGBColor(220, 120, 30));
    for (v, c) in [(&at, c_at), (&during, c_during)] {
        for seg in polylines(&t, v) {
            chart
                .draw_series(LineSeries::new(seg, c.stroke_width(2)))
                .map_err(plot_err)?;
        }
    }
    chart
        .draw_series(DashedLineSeries::new(
            vec![(xa.lo, radius), (xa.hi, radius)],
            6,
            4,
            RED.stroke_width(1),
        ))
        .map_err(plot_err)?;
    let below = at.iter().filter(|v| **v < radius).count();
    legend_row(
        &legend_area,
        &[
            entry("at each tick", Mark::Line(c_at)),
            entry("closest during the step", Mark::Line(c_during)),
            entry(
                format!("radius {radius} m ({below} ticks below)"),
                Mark::Dashed(RED),
            ),
        ],
    )
}
