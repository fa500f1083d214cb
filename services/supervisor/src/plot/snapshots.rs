//! `trajectories`: agent paths in the x-y plane with the targets, or (more than 12 agents) six snapshot panels of agents, estimates and targets.

use super::axes::{equal_chart, fit, time_label};
use super::density::is_dense;
use super::legend::{Mark, entry, legend_column, legend_row, split_legend_right};
use super::plot_err;
use super::series::{agents_at, color, count_phrase, moving_targets, snapshot_ticks};
use super::{FONT, LEGEND_ROW_H, MAX_DRAWN, RunData};
use anyhow::Result;
use plotters::coord::Shift;
use plotters::prelude::*;

// ---------------------------------------------------------------------------------------------
// Figures.

pub(super) fn trajectories<DB: DrawingBackend>(
    d: &RunData,
    root: &DrawingArea<DB, Shift>,
) -> Result<()> {
    if d.tracks.len() > MAX_DRAWN {
        return snapshots(d, root);
    }
    let body = root
        .titled(
            &format!(
                "{}: trajectories of {} and targets",
                d.name,
                count_phrase(d.tracks.len(), d.tracks.len())
            ),
            (FONT, 26),
        )
        .map_err(plot_err)?;
    let (main, side) = split_legend_right(&body);
    let all_x = d.tracks.values().flat_map(|t| t.p.iter().map(|p| p[0]));
    let all_y = d.tracks.values().flat_map(|t| t.p.iter().map(|p| p[1]));
    let tx = d.targets.values().flatten().map(|p| p[0]);
    let ty = d.targets.values().flatten().map(|p| p[1]);
    let mut chart = equal_chart(
        &main,
        fit(all_x.chain(tx), 0.05),
        fit(all_y.chain(ty), 0.05),
        (&d.model.position(0), &d.model.position(1)),
        10,
    )?;
    let mut entries = Vec::new();
    for (i, (id, tr)) in d.tracks.iter().enumerate() {
        let c = color(i);
        chart
            .draw_series(LineSeries::new(
                tr.p.iter().map(|p| (p[0], p[1])),
                c.stroke_width(2),
            ))
            .map_err(plot_err)?;
        entries.push(entry(format!("agent {id}"), Mark::Line(c)));
    }
    // Snapshots: five evenly spaced ticks, agents as discs (darker later), moving targets as crosses.
    let snaps = snapshot_ticks(d, 5);
    let mut moving_drawn = false;
    for (s, &k) in snaps.iter().enumerate() {
        let shade = (200 - 40 * s as i32).max(0) as u8;
        let c = RGBColor(shade, shade, shade);
        let t = d.tick_time.get(&k).copied().unwrap_or(f64::NAN);
        chart
            .draw_series(
                agents_at(d, t)
                    .into_iter()
                    .map(|p| Circle::new(p, 4, c.filled())),
            )
            .map_err(plot_err)?;
        entries.push(entry(
            format!("agents at t = {} s", time_label(d, t)),
            Mark::Dot(c),
        ));
        if moving_targets(d)
            && s + 1 < snaps.len()
            && let Some(tp) = d.targets.get(&k)
        {
            chart
                .draw_series(
                    tp.iter()
                        .map(|p| Cross::new((p[0], p[1]), 4, c.stroke_width(1))),
                )
                .map_err(plot_err)?;
            moving_drawn = true;
        }
    }
    if moving_drawn {
        entries.push(entry(
            "targets at the snapshots",
            Mark::Cross(RGBColor(128, 128, 128)),
        ));
    }
    if let Some(last) = d.targets.values().last() {
        chart
            .draw_series(
                last.iter()
                    .map(|p| Cross::new((p[0], p[1]), 7, BLACK.stroke_width(2))),
            )
            .map_err(plot_err)?;
        entries.push(entry("targets (final)", Mark::Cross(BLACK)));
    }
    legend_column(&side, &entries)
}

/// Six snapshot panels (large swarms): agents, estimates and targets at evenly spaced ticks, on the
/// same axes, like the paper's star snapshots.
pub(super) fn snapshots<DB: DrawingBackend>(
    d: &RunData,
    root: &DrawingArea<DB, Shift>,
) -> Result<()> {
    let ticks = snapshot_ticks(d, 6);
    let dense = is_dense(d);
    // Thousands of estimates equal to the agents would only hide them.
    let show_estimates = !d.estimates.is_empty() && (d.filtered || !dense);
    let times = match ticks.len() {
        1 => "one time".to_string(),
        n => format!("{n} times"),
    };
    let body = root
        .titled(
            &format!(
                "{}: {} and targets at {times}",
                d.name,
                if show_estimates {
                    "agents, estimates"
                } else {
                    "agents"
                }
            ),
            (FONT, 24),
        )
        .map_err(plot_err)?;
    let (legend_area, grid) = body.split_vertically(LEGEND_ROW_H);
    let green = RGBColor(0, 150, 60);
    let red = RGBColor(200, 30, 30);
    let mut entries = if dense {
        vec![
            entry("targets", Mark::Dot(green)),
            entry("true agents", Mark::Dot(BLACK)),
        ]
    } else {
        vec![
            entry("targets", Mark::Cross(green)),
            entry("true agents", Mark::Ring(BLACK)),
        ]
    };
    if show_estimates {
        entries.push(entry("estimates", Mark::Dot(red)));
    }
    legend_row(&legend_area, &entries)?;
    let xr = fit(
        d.tracks
            .values()
            .flat_map(|t| t.p.iter().map(|p| p[0]))
            .chain(d.targets.values().flatten().map(|p| p[0])),
        0.05,
    );
    let yr = fit(
        d.tracks
            .values()
            .flat_map(|t| t.p.iter().map(|p| p[1]))
            .chain(d.targets.values().flatten().map(|p| p[1])),
        0.05,
    );
    let (xdesc, ydesc) = (d.model.position(0), d.model.position(1));
    let panels = grid.split_evenly((2, 3));
    for (i, (panel, &k)) in panels.iter().zip(&ticks).enumerate() {
        let t = d.tick_time.get(&k).copied().unwrap_or(f64::NAN);
        let panel = panel
            .titled(&format!("t = {} s", time_label(d, t)), (FONT, 18))
            .map_err(plot_err)?;
        // Axis names on the outer panels only: bottom row and left column.
        let mut chart = equal_chart(
            &panel,
            xr,
            yr,
            (
                if i >= 3 { &xdesc } else { "" },
                if i % 3 == 0 { &ydesc } else { "" },
            ),
            5,
        )?;
        let agents = agents_at(d, t);
        let targets = d.targets.get(&k).map(Vec::as_slice).unwrap_or(&[]);
        let estimates = match d.estimates.get(&k) {
            Some(e) if show_estimates => e.as_slice(),
            _ => &[],
        };
        if dense {
            // Thousands of agents: targets first, agents as small dots over them (a target left
            // green is uncovered), estimates as red dots on top.
            chart
                .draw_series(
                    targets
                        .iter()
                        .map(|p| Circle::new((p[0], p[1]), 2, green.filled())),
                )
                .map_err(plot_err)?;
            chart
                .draw_series(agents.iter().map(|&p| Circle::new(p, 1, BLACK.filled())))
                .map_err(plot_err)?;
            chart
                .draw_series(estimates.iter().map(|p| Pixel::new((p[0], p[1]), red)))
                .map_err(plot_err)?;
        } else {
            chart
                .draw_series(
                    targets
                        .iter()
                        .map(|p| Cross::new((p[0], p[1]), 4, green.stroke_width(2))),
                )
                .map_err(plot_err)?;
            chart
                .draw_series(
                    agents
                        .iter()
                        .map(|&p| Circle::new(p, 4, BLACK.stroke_width(1))),
                )
                .map_err(plot_err)?;
            chart
                .draw_series(
                    estimates
                        .iter()
                        .map(|p| Circle::new((p[0], p[1]), 2, red.filled())),
                )
                .map_err(plot_err)?;
        }
    }
    Ok(())
}
