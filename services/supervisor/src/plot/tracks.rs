//! The `tracks` figure of a labeled filter's run: each track's estimates joined in tick order, one
//! colour per label, over the final targets. A label that persists is one line however close its
//! neighbours fly; a switch shows as a line that ends where another begins.

use super::axes::{equal_chart, fit};
use super::legend::{Mark, entry, legend_column, split_legend_right};
use super::series::color;
use super::{FONT, Result, RunData, Shift, plot_err};
use plotters::prelude::*;

/// Tracks named one by one in the legend.
const NAMED: usize = 12;

/// Draws the figure.
pub(super) fn tracks<DB: DrawingBackend>(d: &RunData, root: &DrawingArea<DB, Shift>) -> Result<()> {
    let n = d.labeled.len();
    let body = root
        .titled(
            &format!("{}: {n} estimated tracks, one colour per label", d.name),
            (FONT, 26),
        )
        .map_err(plot_err)?;
    let (main, side) = split_legend_right(&body);
    let xs = d.labeled.values().flatten().map(|p| p[0]);
    let ys = d.labeled.values().flatten().map(|p| p[1]);
    let last = d.targets.values().last();
    let tx = last.into_iter().flatten().map(|p| p[0]);
    let ty = last.into_iter().flatten().map(|p| p[1]);
    let mut chart = equal_chart(
        &main,
        fit(xs.chain(tx), 0.05),
        fit(ys.chain(ty), 0.05),
        (&d.model.position(0), &d.model.position(1)),
        10,
    )?;
    let width = if n <= 50 { 2 } else { 1 };
    let mut entries = Vec::new();
    for (i, (label, pts)) in d.labeled.iter().enumerate() {
        let c = color(i);
        chart
            .draw_series(LineSeries::new(
                pts.iter().map(|p| (p[0], p[1])),
                c.stroke_width(width),
            ))
            .map_err(plot_err)?;
        if let Some(p) = pts.first() {
            chart
                .draw_series(std::iter::once(Circle::new((p[0], p[1]), 3, c.filled())))
                .map_err(plot_err)?;
        }
        if i < NAMED {
            entries.push(entry(
                format!("track {}.{}", label[0], label[1]),
                Mark::Line(c),
            ));
        }
    }
    if n > NAMED {
        entries.push(entry(
            format!("... {} more (dots: starts)", n - NAMED),
            Mark::Dot(RGBColor(128, 128, 128)),
        ));
    }
    if let Some(last) = last {
        chart
            .draw_series(
                last.iter()
                    .map(|p| Cross::new((p[0], p[1]), 5, BLACK.stroke_width(1))),
            )
            .map_err(plot_err)?;
        entries.push(entry("targets (final)", Mark::Cross(BLACK)));
    }
    legend_column(&side, &entries)
}
