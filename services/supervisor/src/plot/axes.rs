//! Axes of the run figures: ranges, 1-2-5 ticks and their labels, equal aspect, the chart builders.

use super::{FONT, RunData, plot_err};
use anyhow::Result;
use plotters::coord::Shift;
use plotters::coord::ranged1d::KeyPointHint;
use plotters::coord::ranged1d::NoDefaultFormatting;
use plotters::coord::ranged1d::ValueFormatter;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

// ---------------------------------------------------------------------------------------------
// Axes: ranges, ticks and labels.

/// A 1-2-5 step giving at most about `n` intervals over `span`.
pub(super) fn nice_step(span: f64, n: usize) -> f64 {
    let raw = (span / n.max(1) as f64).abs();
    if !(raw.is_finite() && raw > 0.0) {
        return 1.0;
    }
    let mag = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * mag)
        .find(|&s| s >= raw * (1.0 - 1e-9))
        .unwrap_or(10.0 * mag)
}

/// The multiples of `step` in `lo..=hi`.
pub(super) fn multiples(lo: f64, hi: f64, step: f64) -> Vec<f64> {
    if !(step > 0.0 && lo.is_finite() && hi.is_finite()) || (hi - lo) / step > 1000.0 {
        return vec![];
    }
    let (i0, i1) = (
        (lo / step - 1e-9).ceil() as i64,
        (hi / step + 1e-9).floor() as i64,
    );
    (i0..=i1).map(|i| i as f64 * step).collect()
}

/// Decimals a label needs to show multiples of `step`.
pub(super) fn decimals(step: f64) -> usize {
    if !(step.is_finite() && step > 0.0) {
        return 0;
    }
    (-step.log10() - 1e-9).ceil().max(0.0) as usize
}

/// `v` with `dec` decimals, and no "-0".
pub(super) fn tick_label(v: f64, dec: usize) -> String {
    let s = format!("{v:.dec$}");
    match s.strip_prefix('-') {
        Some(rest) if rest.chars().all(|c| c == '0' || c == '.') => rest.to_string(),
        _ => s,
    }
}

/// The finite range of `vals` widened by `pad` of its span on each side; a constant widens to a
/// visible band, no data gives -1..1.
pub(super) fn fit(vals: impl Iterator<Item = f64>, pad: f64) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in vals.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let span = hi - lo;
    if span <= 1e-12 * lo.abs().max(hi.abs()).max(1e-300) {
        let half = if lo == 0.0 { 1.0 } else { 0.1 * lo.abs() };
        return (lo - half, hi + half);
    }
    (lo - pad * span, hi + pad * span)
}

/// The integer range of counts `vals` with a margin of 5 % of the span (at least 1) on each side,
/// never below 0; no data gives 0..1.
pub(super) fn int_range(vals: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in vals.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let (lo, hi) = (lo.floor(), hi.ceil());
    let m = (0.05 * (hi - lo)).ceil().max(1.0);
    ((lo - m).max(0.0), hi + m)
}

/// Equal scale on both axes: widens the range of `x` or `y` so that a metre has as many pixels
/// horizontally as vertically in a plot area of `px` pixels.
pub(super) fn equal_aspect(
    x: (f64, f64),
    y: (f64, f64),
    px: (u32, u32),
) -> ((f64, f64), (f64, f64)) {
    let (w, h) = (px.0.max(1) as f64, px.1.max(1) as f64);
    let s = ((x.1 - x.0) / w).max((y.1 - y.0) / h);
    let (cx, cy) = ((x.0 + x.1) / 2.0, (y.0 + y.1) / 2.0);
    (
        (cx - s * w / 2.0, cx + s * w / 2.0),
        (cy - s * h / 2.0, cy + s * h / 2.0),
    )
}

/// One axis: its range, the ticks that carry labels, the minor grid lines and the label decimals.
#[derive(Clone, Debug)]
pub(super) struct Axis {
    pub(super) lo: f64,
    pub(super) hi: f64,
    pub(super) ticks: Vec<f64>,
    pub(super) minor: Vec<f64>,
    pub(super) decimals: usize,
}

impl Axis {
    /// `lo..hi` with at most about `n` intervals between ticks at a 1-2-5 step.
    pub(super) fn new((lo, hi): (f64, f64), n: usize) -> Self {
        Self::with_step((lo, hi), nice_step(hi - lo, n))
    }

    /// `lo..hi` with ticks at the multiples of `step`.
    pub(super) fn with_step((lo, hi): (f64, f64), step: f64) -> Self {
        Self {
            lo,
            hi,
            ticks: multiples(lo, hi, step),
            minor: vec![],
            decimals: decimals(step),
        }
    }

    /// An integer axis fitted to counts `vals`: integer ticks, and a minor line at every integer
    /// when the ticks skip some.
    pub(super) fn counts(vals: impl Iterator<Item = f64>) -> Self {
        let (lo, hi) = int_range(vals);
        let step = nice_step(hi - lo, 10).max(1.0).round();
        let mut a = Self::with_step((lo, hi), step);
        a.decimals = 0;
        if step > 1.0 && hi - lo <= 100.0 {
            a.minor = multiples(lo, hi, 1.0);
        }
        a
    }

    pub(super) fn label(&self, v: f64) -> String {
        tick_label(v, self.decimals)
    }
}

/// Plotters draws an [`Axis`] with its own ticks (bold grid lines), minor lines and labels.
impl Ranged for Axis {
    type FormatOption = NoDefaultFormatting;
    type ValueType = f64;

    fn map(&self, v: &f64, limit: (i32, i32)) -> i32 {
        RangedCoordf64::from(self.lo..self.hi).map(v, limit)
    }

    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            self.minor.clone()
        } else {
            self.ticks.clone()
        }
    }

    fn range(&self) -> std::ops::Range<f64> {
        self.lo..self.hi
    }
}

impl ValueFormatter<f64> for Axis {
    fn format(v: &f64) -> String {
        format!("{v}")
    }

    fn format_ext(&self, v: &f64) -> String {
        self.label(*v)
    }
}

pub(super) type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<Axis, Axis>>;

pub(super) fn builder<'a, 'b, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
) -> ChartBuilder<'a, 'b, DB> {
    let mut b = ChartBuilder::on(area);
    b.margin(12).x_label_area_size(50).y_label_area_size(80);
    b
}

/// A chart on `area` with axes `x` and `y` (grid, ticks and axis names drawn).
pub(super) fn chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    x: &Axis,
    y: &Axis,
    xdesc: &str,
    ydesc: &str,
) -> Result<Chart<'a, DB>> {
    let mut c = builder(area)
        .build_cartesian_2d(x.clone(), y.clone())
        .map_err(plot_err)?;
    c.configure_mesh()
        .x_desc(xdesc)
        .y_desc(ydesc)
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 17))
        .bold_line_style(RGBColor(210, 210, 210))
        .light_line_style(RGBColor(238, 238, 238))
        .draw()
        .map_err(plot_err)?;
    Ok(c)
}

/// A chart on `area` showing at least `x` by `y` (metres) at equal scale on both axes, with the
/// same tick step on both.
pub(super) fn equal_chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    x: (f64, f64),
    y: (f64, f64),
    desc: (&str, &str),
    n: usize,
) -> Result<Chart<'a, DB>> {
    // Building draws nothing without a caption: this only measures the plot area.
    let px = builder(area)
        .build_cartesian_2d(0.0..1.0, 0.0..1.0)
        .map_err(plot_err)?
        .plotting_area()
        .dim_in_pixel();
    let (x, y) = equal_aspect(x, y, px);
    let step = nice_step((x.1 - x.0).max(y.1 - y.0), n);
    chart(
        area,
        &Axis::with_step(x, step),
        &Axis::with_step(y, step),
        desc.0,
        desc.1,
    )
}

/// Time axis of the run, from the first tick to the last.
pub(super) fn time_axis(d: &RunData) -> Axis {
    let t0 = d.tick_time.values().next().copied().unwrap_or(0.0);
    Axis::new(fit([t0, d.t_end].into_iter(), 0.0), 10)
}

/// Time `t` [s] with as many decimals as the tick length needs.
pub(super) fn time_label(d: &RunData, t: f64) -> String {
    tick_label(t, decimals(d.dt))
}
