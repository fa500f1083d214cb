//! Legends of the run figures, drawn outside the plot areas.

use super::{FONT, LEGEND_W, plot_err};
use anyhow::Result;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

// ---------------------------------------------------------------------------------------------
// Legends, drawn outside the plot areas.

/// How a legend entry is drawn.
#[derive(Clone, Copy)]
pub(super) enum Mark {
    Line(RGBColor),
    Dashed(RGBColor),
    Dot(RGBColor),
    Ring(RGBColor),
    Cross(RGBColor),
}

pub(super) struct Entry {
    pub(super) label: String,
    pub(super) mark: Mark,
}

pub(super) fn entry(label: impl Into<String>, mark: Mark) -> Entry {
    Entry {
        label: label.into(),
        mark,
    }
}

/// Width of a legend entry's sample.
pub(super) const MARK_W: i32 = 28;

pub(super) fn draw_mark<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    mark: Mark,
    (x, y): (i32, i32),
) -> Result<()> {
    let mid = (x + MARK_W / 2, y);
    match mark {
        Mark::Line(c) => area.draw(&PathElement::new(
            vec![(x, y), (x + MARK_W, y)],
            c.stroke_width(3),
        )),
        Mark::Dashed(c) => {
            area.draw(&PathElement::new(
                vec![(x, y), (x + 10, y)],
                c.stroke_width(1),
            ))
            .map_err(plot_err)?;
            area.draw(&PathElement::new(
                vec![(x + 16, y), (x + 26, y)],
                c.stroke_width(1),
            ))
        }
        Mark::Dot(c) => area.draw(&Circle::new(mid, 4, c.filled())),
        Mark::Ring(c) => area.draw(&Circle::new(mid, 4, c.stroke_width(1))),
        Mark::Cross(c) => area.draw(&Cross::new(mid, 5, c.stroke_width(2))),
    }
    .map_err(plot_err)
}

pub(super) fn legend_style(size: i32) -> TextStyle<'static> {
    TextStyle::from((FONT, size).into_font()).pos(Pos::new(HPos::Left, VPos::Center))
}

/// Splits `area` into the plots (left) and a legend strip (right).
pub(super) fn split_legend_right<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
) -> (DrawingArea<DB, Shift>, DrawingArea<DB, Shift>) {
    let w = area.dim_in_pixel().0 as i32;
    area.split_horizontally((w - LEGEND_W).max(w / 2))
}

/// Draws `entries` as a column down a legend strip; rows shrink to fit many entries.
pub(super) fn legend_column<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[Entry],
) -> Result<()> {
    let h = area.dim_in_pixel().1 as i32;
    let top = 16;
    let row = ((h - 2 * top) / entries.len().max(1) as i32).clamp(8, 24);
    let style = legend_style((row - 6).clamp(8, 16));
    for (i, e) in entries.iter().enumerate() {
        let y = top + i as i32 * row + row / 2;
        draw_mark(area, e.mark, (6, y))?;
        area.draw(&Text::new(
            e.label.clone(),
            (6 + MARK_W + 8, y),
            style.clone(),
        ))
        .map_err(plot_err)?;
    }
    Ok(())
}

/// Draws `entries` in one centred row across a legend row.
pub(super) fn legend_row<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[Entry],
) -> Result<()> {
    let style = legend_style(16);
    let gap = 28;
    let widths: Vec<i32> = entries
        .iter()
        .map(|e| {
            area.estimate_text_size(&e.label, &style)
                .map(|(w, _)| MARK_W + 8 + w as i32 + gap)
        })
        .collect::<std::result::Result<_, _>>()
        .map_err(plot_err)?;
    let (w, h) = area.dim_in_pixel();
    let total: i32 = widths.iter().sum::<i32>() - gap;
    let mut x = ((w as i32 - total) / 2).max(4);
    let y = h as i32 / 2;
    for (e, wd) in entries.iter().zip(widths) {
        draw_mark(area, e.mark, (x, y))?;
        area.draw(&Text::new(
            e.label.clone(),
            (x + MARK_W + 8, y),
            style.clone(),
        ))
        .map_err(plot_err)?;
        x += wd;
    }
    Ok(())
}
