//! `density` (large swarms): agents per cell at the last tick beside agents minus targets per cell, with their colour bars.

use super::axes::{decimals, equal_chart, fit, tick_label, time_label};
use super::legend::legend_style;
use super::plot_err;
use super::series::agents_at;
use super::{DENSE_AGENTS, DENSITY_PER_CELL, FONT, LEGEND_ROW_H, RunData, W};
use anyhow::{Result, bail};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::collections::BTreeMap;

/// True when some tick has more than [`DENSE_AGENTS`] agents.
pub(super) fn is_dense(d: &RunData) -> bool {
    let mut alive: BTreeMap<u64, usize> = BTreeMap::new();
    let eps = 1e-6 * d.dt;
    for tr in d.tracks.values() {
        for &t in &tr.t {
            *alive.entry((t / d.dt.max(eps)).round() as u64).or_default() += 1;
        }
    }
    alive.values().any(|&n| n > DENSE_AGENTS)
}

/// Points counted per square cell of side `h` over `x` by `y` (row-major, `nx` across).
#[derive(Debug, PartialEq)]
pub(super) struct Counts {
    pub(super) nx: usize,
    pub(super) ny: usize,
    pub(super) counts: Vec<u32>,
}

impl Counts {
    pub(super) fn of(
        pts: impl Iterator<Item = (f64, f64)>,
        x: (f64, f64),
        y: (f64, f64),
        h: f64,
    ) -> Self {
        let nx = (((x.1 - x.0) / h).ceil() as usize).max(1);
        let ny = (((y.1 - y.0) / h).ceil() as usize).max(1);
        let mut counts = vec![0u32; nx * ny];
        for (px, py) in pts {
            let (i, j) = (((px - x.0) / h).floor(), ((py - y.0) / h).floor());
            // Points outside the box (and NaN) are not counted.
            if i >= 0.0 && j >= 0.0 && (i as usize) < nx && (j as usize) < ny {
                counts[j as usize * nx + i as usize] += 1;
            }
        }
        Self { nx, ny, counts }
    }

    pub(super) fn max(&self) -> u32 {
        self.counts.iter().copied().max().unwrap_or(0)
    }
}

/// The colour of a cell holding `c` of at most `max` points: light to dark blue on a logarithmic
/// scale (white for none).
pub(super) fn count_color(c: u32, max: u32) -> RGBColor {
    if c == 0 {
        return WHITE;
    }
    let f = if max <= 1 {
        1.0
    } else {
        (c as f64).ln() / (max as f64).ln()
    };
    let lerp = |a: f64, b: f64| (a + (b - a) * f.clamp(0.0, 1.0)).round() as u8;
    RGBColor(lerp(198.0, 8.0), lerp(219.0, 48.0), lerp(239.0, 107.0))
}

/// The colour of a cell with `d` more agents than targets, `|d| <= m`: blue for a surplus, red
/// for a deficit, linearly from white; a balanced cell is light grey, so the footprint shows.
pub(super) fn excess_color(d: i64, m: i64) -> RGBColor {
    if d == 0 {
        return BALANCED;
    }
    let f = (d.unsigned_abs() as f64 / m.max(1) as f64).clamp(0.0, 1.0);
    let lerp = |b: f64| (255.0 + (b - 255.0) * f).round() as u8;
    if d >= 0 {
        RGBColor(lerp(33.0), lerp(102.0), lerp(172.0))
    } else {
        RGBColor(lerp(178.0), lerp(24.0), lerp(43.0))
    }
}

/// A `density` cell with as many agents as targets.
pub(super) const BALANCED: RGBColor = RGBColor(232, 232, 232);

/// The cell side for `n` points over `x` by `y`: about [`DENSITY_PER_CELL`] points per cell of
/// the area they fill (a third of the box, as for a star), 16 to 80 cells across.
pub(super) fn cell_side(n: usize, x: (f64, f64), y: (f64, f64)) -> f64 {
    let across = ((n as f64 / (3.0 * DENSITY_PER_CELL)).sqrt().round() as usize).clamp(16, 80);
    (x.1 - x.0).max(y.1 - y.0) / across as f64
}

/// At the last tick: agents per cell, and agents minus targets per cell.
pub(super) fn density<DB: DrawingBackend>(
    d: &RunData,
    root: &DrawingArea<DB, Shift>,
) -> Result<()> {
    let Some((&k, &t)) = d.tick_time.iter().next_back() else {
        bail!("the run has no ticks");
    };
    let agents = agents_at(d, t);
    let targets: Vec<(f64, f64)> = d
        .targets
        .get(&k)
        .or_else(|| d.targets.values().next_back())
        .map(|v| v.iter().map(|p| (p[0], p[1])).collect())
        .unwrap_or_default();
    let xr = fit(agents.iter().chain(&targets).map(|p| p.0), 0.05);
    let yr = fit(agents.iter().chain(&targets).map(|p| p.1), 0.05);
    let h = cell_side(agents.len().max(targets.len()), xr, yr);
    let ca = Counts::of(agents.iter().copied(), xr, yr, h);
    let ct = Counts::of(targets.iter().copied(), xr, yr, h);
    let excess: Vec<i64> = ca
        .counts
        .iter()
        .zip(&ct.counts)
        .map(|(&a, &t)| i64::from(a) - i64::from(t))
        .collect();
    let (max, m) = (
        ca.max().max(1),
        excess.iter().map(|e| e.abs()).max().unwrap_or(0).max(1),
    );
    let body = root
        .titled(
            &format!(
                "{}: agents per {} m cell at t = {} s",
                d.name,
                tick_label(h, decimals(h / 10.0)),
                time_label(d, t)
            ),
            (FONT, 24),
        )
        .map_err(plot_err)?;
    let (legend_area, grid) = body.split_vertically(LEGEND_ROW_H);
    let (left_bar, right_bar) = legend_area.split_horizontally(W as i32 / 2);
    color_bar(
        &left_bar,
        ("1", &format!("{max} (log)")),
        &(0..8)
            .map(|s| {
                count_color(
                    ((max as f64).powf(s as f64 / 7.0).round() as u32).max(1),
                    max,
                )
            })
            .collect::<Vec<_>>(),
    )?;
    color_bar(
        &right_bar,
        (&format!("-{m} (deficit)"), &format!("+{m} (surplus)")),
        &(0..9)
            .map(|s| excess_color((s - 4) * m / 4, m))
            .collect::<Vec<_>>(),
    )?;
    let (xdesc, ydesc) = (d.model.position(0), d.model.position(1));
    let panels = grid.split_evenly((1, 2));
    let titles = [
        format!("{} agents", agents.len()),
        format!("agents - targets ({} targets)", targets.len()),
    ];
    for (i, (panel, title)) in panels.iter().zip(&titles).enumerate() {
        let panel = panel.titled(title, (FONT, 18)).map_err(plot_err)?;
        let mut chart = equal_chart(
            &panel,
            xr,
            yr,
            (&xdesc, if i == 0 { &ydesc } else { "" }),
            8,
        )?;
        let cells = (0..ca.ny).flat_map(|j| (0..ca.nx).map(move |i| (i, j)));
        chart
            .draw_series(cells.filter_map(|(ci, cj)| {
                let at = cj * ca.nx + ci;
                let color = match i {
                    0 => (ca.counts[at] > 0).then(|| count_color(ca.counts[at], max)),
                    _ => (ca.counts[at] + ct.counts[at] > 0).then(|| excess_color(excess[at], m)),
                }?;
                let (x0, y0) = (xr.0 + ci as f64 * h, yr.0 + cj as f64 * h);
                Some(Rectangle::new([(x0, y0), (x0 + h, y0 + h)], color.filled()))
            }))
            .map_err(plot_err)?;
    }
    Ok(())
}

/// A colour scale: `swatches` side by side, centred in `area`, labelled at both ends.
pub(super) fn color_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    (lo, hi): (&str, &str),
    swatches: &[RGBColor],
) -> Result<()> {
    let style = legend_style(16);
    let (w, h) = area.dim_in_pixel();
    let sw = 20;
    let n = swatches.len() as i32;
    let x0 = w as i32 / 2 - n * sw / 2;
    let y = h as i32 / 2;
    let lw = area.estimate_text_size(lo, &style).map_err(plot_err)?.0 as i32;
    area.draw(&Text::new(lo.to_string(), (x0 - lw - 8, y), style.clone()))
        .map_err(plot_err)?;
    for (s, c) in swatches.iter().enumerate() {
        let x = x0 + s as i32 * sw;
        area.draw(&Rectangle::new([(x, y - 8), (x + sw, y + 8)], c.filled()))
            .map_err(plot_err)?;
        area.draw(&Rectangle::new(
            [(x, y - 8), (x + sw, y + 8)],
            RGBColor(200, 200, 200).stroke_width(1),
        ))
        .map_err(plot_err)?;
    }
    area.draw(&Text::new(hi.to_string(), (x0 + n * sw + 8, y), style))
        .map_err(plot_err)
}
