//! `supervisor plot DIR`: figures of a run directory, as PNG and SVG in `DIR/figures/`.
//!
//! - `trajectories`: agent paths in the x-y plane at equal scale on both axes, with snapshots and the
//!   targets; rotating targets are drawn at the snapshot times. Runs of more than 12 agents get six
//!   snapshot panels of agents, estimates and targets instead.
//! - `positions`: position time histories of up to 12 agents, with the fixed target values dashed.
//! - `controls`: the control inputs of up to five agents as zero-order-hold staircases (runs with
//!   controls only).
//! - `cardinality`: true, expected and extracted number of agents over time, on an integer axis fitted
//!   to the data.
//! - `ospa`: OSPA between true and estimated positions over time, with its cut-off c and order p
//!   (tracking runs only).
//! - `separation`: the closest pair of true agents at each tick and during each step, against the
//!   safety radius ([`separation`]).
//! - `tracks`: runs of the labeled filter only: the estimated tracks in the x-y plane, one colour
//!   per label, with the final targets ([`tracks`]).
//! - `density`: large swarms only (more than [`DENSE_AGENTS`] agents): at the last tick, agents
//!   counted per cell (logarithmic scale) beside agents minus targets per cell (blue a surplus,
//!   red a deficit, grey balanced). The snapshot panels of such runs draw agents as small dots
//!   over the targets, so uncovered targets show green.
//!
//! Axes are named after the model: radial x, along-track y and cross-track z (LVLH) for
//! Clohessy-Wiltshire runs, plain x, y, z otherwise. Legends sit beside or above the plot area, never
//! on the data.

mod separation;
mod tracks;

use crate::table::Table;
use anyhow::{Context, Result, bail};
use plotters::coord::Shift;
use plotters::coord::ranged1d::{KeyPointHint, NoDefaultFormatting, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

const W: u32 = 1000;
const H: u32 = 800;
const FONT: &str = "sans-serif";
/// Agents drawn one by one in `trajectories` (more get the snapshot panels) and in `positions`.
const MAX_DRAWN: usize = 12;
/// Agents whose controls are drawn.
const MAX_CONTROLS: usize = 5;
/// Width of the legend strip right of the plots.
const LEGEND_W: i32 = 200;
/// Height of the legend row above the plots.
const LEGEND_ROW_H: i32 = 34;
/// Agents in a snapshot panel above which they are drawn as small dots over the targets (so an
/// uncovered target shows green), and the run gets the `density` figure.
const DENSE_AGENTS: usize = 400;
/// Points per occupied cell the `density` figure aims at (its cells are a few point spacings wide).
const DENSITY_PER_CELL: f64 = 3.0;
/// OSPA settings the run uses when `[filter]` gives none (`rfs::run::OspaSettings::of`).
const OSPA_DEFAULT: (f64, f64) = (100.0, 1.0);

const AGENTS: &str = "agents.csv";
const TICKS: &str = "ticks.csv";
const TARGETS: &str = "targets.csv";
const ESTIMATES: &str = "estimates.csv";

use crate::run_columns as cols;

/// Index of column `name` of `file`, or an error naming both.
fn need(t: &Table, file: &str, name: &str) -> Result<usize> {
    t.col(name)
        .with_context(|| format!("{file} has no column `{name}`"))
}

/// Column `name` of `file` as a vector, or an error naming both.
fn column(t: &Table, file: &str, name: &str) -> Result<Vec<f64>> {
    let c = need(t, file, name)?;
    Ok(t.rows.iter().map(|r| r[c]).collect())
}

/// The model of the run, which names the axes.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Model {
    /// Clohessy-Wiltshire: LVLH positions, thrust accelerations.
    Cw,
    /// Double integrator: x-y(-z) positions, accelerations.
    DoubleIntegrator,
    /// Anything else: x-y(-z) positions, controls of unknown unit.
    Other,
}

impl Model {
    fn of(name: &str) -> Self {
        match name {
            "clohessy_wiltshire" => Self::Cw,
            "double_integrator" => Self::DoubleIntegrator,
            _ => Self::Other,
        }
    }

    /// Label of position axis `a`, with its unit.
    fn position(self, a: usize) -> String {
        let names = match self {
            Self::Cw => ["radial x", "along-track y", "cross-track z"],
            _ => ["x", "y", "z"],
        };
        format!("{} [m]", names.get(a).unwrap_or(&"?"))
    }

    /// Label of control axis `a` with `unit` (accelerations; unknown models get plain `u_a`).
    fn control(self, a: usize, unit: &str) -> String {
        let names = match self {
            Self::Cw => ["radial a_x", "along-track a_y", "cross-track a_z"],
            Self::DoubleIntegrator => ["a_x", "a_y", "a_z"],
            Self::Other => return format!("u_{a}"),
        };
        format!("{} [{unit}]", names.get(a).unwrap_or(&"?"))
    }
}

/// Per-agent time series read from agents.csv.
struct Track {
    t: Vec<f64>,
    p: Vec<[f64; 3]>,
    u: Vec<[f64; 3]>,
}

struct RunData {
    name: String,
    model: Model,
    dims: usize,
    /// Tick length [s]: a control is held for this long.
    dt: f64,
    /// Time of the last tick [s]; its control is never applied.
    t_end: f64,
    tracks: BTreeMap<u64, Track>,
    /// Target positions per tick (z = 0 in 2-D runs).
    targets: BTreeMap<u64, Vec<[f64; 3]>>,
    ticks: Table,
    /// Time of every tick.
    tick_time: BTreeMap<u64, f64>,
    /// Extracted estimates per tick (x-y), when the run had a filter.
    estimates: BTreeMap<u64, Vec<[f64; 2]>>,
    /// The labeled filter's estimates by track label (x-y, in tick order); empty for other runs.
    labeled: BTreeMap<[u64; 2], Vec<[f64; 2]>>,
    /// True when the estimates came from a filter (summary.json has `tracking`); under perfect
    /// information they are the true agents again.
    filtered: bool,
    /// OSPA cut-off c [m] and order p, when known.
    ospa: Option<(f64, f64)>,
    /// The safety radius [m] and the enforced minimum separation, if any (summary.json's
    /// `safety`; 0.5 m and none when it has no such section).
    safety: (f64, Option<f64>),
}

fn load(dir: &Path) -> Result<RunData> {
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("summary.json")).with_context(|| {
            format!("{} is not a run directory (no summary.json)", dir.display())
        })?,
    )
    .context("summary.json is not JSON")?;
    let name = summary["scenario"].as_str().unwrap_or("run").to_string();
    let model = Model::of(summary["model"]["name"].as_str().unwrap_or(""));
    let pos_idx: Vec<usize> = summary["model"]["position_indices"]
        .as_array()
        .context("summary.json has no model.position_indices")?
        .iter()
        .filter_map(|v| v.as_u64().map(|v| v as usize))
        .collect();
    if !(2..=3).contains(&pos_idx.len()) {
        bail!(
            "summary.json: model.position_indices has {} entries; the figures need 2 or 3",
            pos_idx.len()
        );
    }

    let names = cols::Names::of(&summary);
    let agents = Table::read(&dir.join(AGENTS))?;
    let (ct, cid) = (
        need(&agents, AGENTS, cols::T)?,
        need(&agents, AGENTS, cols::ID)?,
    );
    let xcols: Vec<usize> = pos_idx
        .iter()
        .map(|&i| need(&agents, AGENTS, &names.state(i)))
        .collect::<Result<_>>()?;
    let ucols: Vec<Option<usize>> = (0..3)
        .map(|i| names.control(i).and_then(|c| agents.col(&c)))
        .collect();
    let mut tracks: BTreeMap<u64, Track> = BTreeMap::new();
    for r in &agents.rows {
        let tr = tracks.entry(r[cid] as u64).or_insert_with(|| Track {
            t: vec![],
            p: vec![],
            u: vec![],
        });
        tr.t.push(r[ct]);
        let mut p = [0.0; 3];
        for (a, &c) in xcols.iter().enumerate() {
            p[a] = r[c];
        }
        tr.p.push(p);
        let mut u = [f64::NAN; 3];
        for (a, c) in ucols.iter().enumerate() {
            if let Some(c) = c {
                u[a] = r[*c];
            }
        }
        tr.u.push(u);
    }

    let mut targets: BTreeMap<u64, Vec<[f64; 3]>> = BTreeMap::new();
    if let Ok(tt) = Table::read(&dir.join(TARGETS)) {
        let k = need(&tt, TARGETS, cols::K)?;
        let pc = [
            Some(need(&tt, TARGETS, &names.target(0, pos_idx[0]))?),
            Some(need(&tt, TARGETS, &names.target(1, pos_idx[1]))?),
            pos_idx.get(2).and_then(|&i| tt.col(&names.target(2, i))),
        ];
        for r in &tt.rows {
            let p = pc.map(|c| c.map_or(0.0, |c| r[c]));
            targets.entry(r[k] as u64).or_default().push(p);
        }
    }

    let ticks = Table::read(&dir.join(TICKS))?;
    let tick_time: BTreeMap<u64, f64> = column(&ticks, TICKS, cols::K)?
        .into_iter()
        .zip(column(&ticks, TICKS, cols::T)?)
        .filter(|(k, t)| k.is_finite() && t.is_finite())
        .map(|(k, t)| (k as u64, t))
        .collect();
    let t_end = tick_time
        .values()
        .copied()
        .fold(f64::NEG_INFINITY, f64::max);
    let first_step = {
        let mut ts = tick_time.values();
        match (ts.next(), ts.next()) {
            (Some(a), Some(b)) => Some(b - a),
            _ => None,
        }
    };
    let dt = summary["dt"]
        .as_f64()
        .or(first_step)
        .filter(|v| v.is_finite() && *v > 0.0)
        .unwrap_or(1.0);

    let mut estimates: BTreeMap<u64, Vec<[f64; 2]>> = BTreeMap::new();
    let mut labeled: BTreeMap<[u64; 2], Vec<[f64; 2]>> = BTreeMap::new();
    if let Ok(et) = Table::read(&dir.join(ESTIMATES))
        && let (Some(k), Some(a), Some(b)) = (
            et.col(cols::K),
            et.col(&names.state(pos_idx[0])),
            et.col(&names.state(pos_idx[1])),
        )
    {
        let label = et.col(cols::LABEL_BIRTH).zip(et.col(cols::LABEL_INDEX));
        for r in &et.rows {
            estimates.entry(r[k] as u64).or_default().push([r[a], r[b]]);
            if let Some((lb, li)) = label
                && r[lb].is_finite()
                && r[li].is_finite()
            {
                labeled
                    .entry([r[lb] as u64, r[li] as u64])
                    .or_default()
                    .push([r[a], r[b]]);
            }
        }
    }

    Ok(RunData {
        name,
        model,
        dims: pos_idx.len(),
        dt,
        t_end,
        tracks,
        targets,
        ticks,
        tick_time,
        estimates,
        labeled,
        ospa: ospa_settings(dir, &summary),
        safety: (
            summary["safety"]["radius"].as_f64().unwrap_or(0.5),
            summary["safety"]["min_separation_enforced"].as_f64(),
        ),
        filtered: summary.get("tracking").is_some_and(|t| t.is_object()),
    })
}

/// OSPA c and p of the run: from summary.json's `tracking`, else from scenario.toml's `[filter]`
/// (with the run's defaults for what it leaves out); `None` when neither file says.
fn ospa_settings(dir: &Path, summary: &serde_json::Value) -> Option<(f64, f64)> {
    let tr = &summary["tracking"];
    if let (Some(c), Some(p)) = (tr["ospa_c"].as_f64(), tr["ospa_p"].as_f64()) {
        return Some((c, p));
    }
    let text = std::fs::read_to_string(dir.join("scenario.toml")).ok()?;
    let doc: toml::Table = text.parse().ok()?;
    let filter = doc.get("filter");
    let num = |key: &str| {
        let v = filter?.get(key)?;
        v.as_float().or_else(|| v.as_integer().map(|i| i as f64))
    };
    Some((
        num("ospa_cutoff").unwrap_or(OSPA_DEFAULT.0),
        num("ospa_order").unwrap_or(OSPA_DEFAULT.1),
    ))
}

/// Writes every figure of `dir` as PNG and SVG; returns the files written.
pub fn plot_run(dir: &Path) -> Result<Vec<PathBuf>> {
    let data = load(dir)?;
    let out = dir.join("figures");
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let mut files = Vec::new();
    macro_rules! both {
        ($name:expr, $draw:ident) => {{
            let p = out.join(format!("{}.png", $name));
            {
                let root = BitMapBackend::new(&p, (W, H)).into_drawing_area();
                root.fill(&WHITE).map_err(plot_err)?;
                $draw(&data, &root).with_context(|| format!("drawing {}", p.display()))?;
                root.present().map_err(plot_err)?;
            }
            files.push(p);
            let p = out.join(format!("{}.svg", $name));
            {
                let root = SVGBackend::new(&p, (W, H)).into_drawing_area();
                root.fill(&WHITE).map_err(plot_err)?;
                $draw(&data, &root).with_context(|| format!("drawing {}", p.display()))?;
                root.present().map_err(plot_err)?;
            }
            files.push(p);
        }};
    }
    both!("trajectories", trajectories);
    both!("positions", positions);
    if !control_axes(&shown(&data, MAX_CONTROLS)).is_empty() {
        both!("controls", controls);
    }
    both!("cardinality", cardinality);
    if has_ospa(&data) {
        both!("ospa", ospa);
    }
    if separation::has_separation(&data) {
        use separation::separation;
        both!("separation", separation);
    }
    if !data.labeled.is_empty() {
        use tracks::tracks;
        both!("tracks", tracks);
    }
    if is_dense(&data) {
        both!("density", density);
    }
    Ok(files)
}

fn plot_err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow::anyhow!("drawing failed: {e:?}")
}

// ---------------------------------------------------------------------------------------------
// Axes: ranges, ticks and labels.

/// A 1-2-5 step giving at most about `n` intervals over `span`.
fn nice_step(span: f64, n: usize) -> f64 {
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
fn multiples(lo: f64, hi: f64, step: f64) -> Vec<f64> {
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
fn decimals(step: f64) -> usize {
    if !(step.is_finite() && step > 0.0) {
        return 0;
    }
    (-step.log10() - 1e-9).ceil().max(0.0) as usize
}

/// `v` with `dec` decimals, and no "-0".
fn tick_label(v: f64, dec: usize) -> String {
    let s = format!("{v:.dec$}");
    match s.strip_prefix('-') {
        Some(rest) if rest.chars().all(|c| c == '0' || c == '.') => rest.to_string(),
        _ => s,
    }
}

/// The finite range of `vals` widened by `pad` of its span on each side; a constant widens to a
/// visible band, no data gives -1..1.
fn fit(vals: impl Iterator<Item = f64>, pad: f64) -> (f64, f64) {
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
fn int_range(vals: impl Iterator<Item = f64>) -> (f64, f64) {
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
fn equal_aspect(x: (f64, f64), y: (f64, f64), px: (u32, u32)) -> ((f64, f64), (f64, f64)) {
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
struct Axis {
    lo: f64,
    hi: f64,
    ticks: Vec<f64>,
    minor: Vec<f64>,
    decimals: usize,
}

impl Axis {
    /// `lo..hi` with at most about `n` intervals between ticks at a 1-2-5 step.
    fn new((lo, hi): (f64, f64), n: usize) -> Self {
        Self::with_step((lo, hi), nice_step(hi - lo, n))
    }

    /// `lo..hi` with ticks at the multiples of `step`.
    fn with_step((lo, hi): (f64, f64), step: f64) -> Self {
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
    fn counts(vals: impl Iterator<Item = f64>) -> Self {
        let (lo, hi) = int_range(vals);
        let step = nice_step(hi - lo, 10).max(1.0).round();
        let mut a = Self::with_step((lo, hi), step);
        a.decimals = 0;
        if step > 1.0 && hi - lo <= 100.0 {
            a.minor = multiples(lo, hi, 1.0);
        }
        a
    }

    fn label(&self, v: f64) -> String {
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

type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<Axis, Axis>>;

fn builder<'a, 'b, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
) -> ChartBuilder<'a, 'b, DB> {
    let mut b = ChartBuilder::on(area);
    b.margin(12).x_label_area_size(50).y_label_area_size(80);
    b
}

/// A chart on `area` with axes `x` and `y` (grid, ticks and axis names drawn).
fn chart<'a, DB: DrawingBackend>(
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
fn equal_chart<'a, DB: DrawingBackend>(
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
fn time_axis(d: &RunData) -> Axis {
    let t0 = d.tick_time.values().next().copied().unwrap_or(0.0);
    Axis::new(fit([t0, d.t_end].into_iter(), 0.0), 10)
}

/// Time `t` [s] with as many decimals as the tick length needs.
fn time_label(d: &RunData, t: f64) -> String {
    tick_label(t, decimals(d.dt))
}

// ---------------------------------------------------------------------------------------------
// Legends, drawn outside the plot areas.

/// How a legend entry is drawn.
#[derive(Clone, Copy)]
enum Mark {
    Line(RGBColor),
    Dashed(RGBColor),
    Dot(RGBColor),
    Ring(RGBColor),
    Cross(RGBColor),
}

struct Entry {
    label: String,
    mark: Mark,
}

fn entry(label: impl Into<String>, mark: Mark) -> Entry {
    Entry {
        label: label.into(),
        mark,
    }
}

/// Width of a legend entry's sample.
const MARK_W: i32 = 28;

fn draw_mark<DB: DrawingBackend>(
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

fn legend_style(size: i32) -> TextStyle<'static> {
    TextStyle::from((FONT, size).into_font()).pos(Pos::new(HPos::Left, VPos::Center))
}

/// Splits `area` into the plots (left) and a legend strip (right).
fn split_legend_right<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
) -> (DrawingArea<DB, Shift>, DrawingArea<DB, Shift>) {
    let w = area.dim_in_pixel().0 as i32;
    area.split_horizontally((w - LEGEND_W).max(w / 2))
}

/// Draws `entries` as a column down a legend strip; rows shrink to fit many entries.
fn legend_column<DB: DrawingBackend>(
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
fn legend_row<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, entries: &[Entry]) -> Result<()> {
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

// ---------------------------------------------------------------------------------------------
// Series helpers.

/// Zero-order hold: sample `u[i]` held over `[t[i], t[i] + dt)`, clipped at `t_end` (the last
/// tick, whose control is never applied). Consecutive samples join with a vertical riser; missing
/// samples (NaN) and gaps in time break the staircase into separate polylines.
fn zoh(t: &[f64], u: &[f64], dt: f64, t_end: f64) -> Vec<Vec<(f64, f64)>> {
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
fn steps_post(t: &[f64], v: &[f64]) -> Vec<Vec<(f64, f64)>> {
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
fn polylines(t: &[f64], v: &[f64]) -> Vec<Vec<(f64, f64)>> {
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
const PALETTE: [RGBColor; 12] = [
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

fn color(i: usize) -> RGBColor {
    PALETTE.get(i).copied().unwrap_or_else(|| {
        let c = Palette99::pick(i).to_rgba();
        RGBColor(c.0, c.1, c.2)
    })
}

/// "4 agents", or "12 of 82 agents" when only some are drawn.
fn count_phrase(drawn: usize, total: usize) -> String {
    let noun = if total == 1 { "agent" } else { "agents" };
    if drawn == total {
        format!("{total} {noun}")
    } else {
        format!("{drawn} of {total} {noun}")
    }
}

/// The first `n` agents by id.
fn shown(d: &RunData, n: usize) -> Vec<(&u64, &Track)> {
    d.tracks.iter().take(n).collect()
}

/// True when the targets move during the run (a rotating formation).
fn moving_targets(d: &RunData) -> bool {
    match (d.targets.values().next(), d.targets.values().last()) {
        (Some(a), Some(b)) => a != b,
        _ => false,
    }
}

fn has_ospa(d: &RunData) -> bool {
    d.ticks
        .column(cols::OSPA)
        .map(|v| v.iter().any(|x| x.is_finite()))
        .unwrap_or(false)
}

/// Up to `n` ticks evenly spaced over the run, first and last included.
fn snapshot_ticks(d: &RunData, n: usize) -> Vec<u64> {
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
fn agents_at(d: &RunData, t: f64) -> Vec<(f64, f64)> {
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

// ---------------------------------------------------------------------------------------------
// Figures.

fn trajectories<DB: DrawingBackend>(d: &RunData, root: &DrawingArea<DB, Shift>) -> Result<()> {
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
fn snapshots<DB: DrawingBackend>(d: &RunData, root: &DrawingArea<DB, Shift>) -> Result<()> {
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

/// True when some tick has more than [`DENSE_AGENTS`] agents.
fn is_dense(d: &RunData) -> bool {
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
struct Counts {
    nx: usize,
    ny: usize,
    counts: Vec<u32>,
}

impl Counts {
    fn of(pts: impl Iterator<Item = (f64, f64)>, x: (f64, f64), y: (f64, f64), h: f64) -> Self {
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

    fn max(&self) -> u32 {
        self.counts.iter().copied().max().unwrap_or(0)
    }
}

/// The colour of a cell holding `c` of at most `max` points: light to dark blue on a logarithmic
/// scale (white for none).
fn count_color(c: u32, max: u32) -> RGBColor {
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
fn excess_color(d: i64, m: i64) -> RGBColor {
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
const BALANCED: RGBColor = RGBColor(232, 232, 232);

/// The cell side for `n` points over `x` by `y`: about [`DENSITY_PER_CELL`] points per cell of
/// the area they fill (a third of the box, as for a star), 16 to 80 cells across.
fn cell_side(n: usize, x: (f64, f64), y: (f64, f64)) -> f64 {
    let across = ((n as f64 / (3.0 * DENSITY_PER_CELL)).sqrt().round() as usize).clamp(16, 80);
    (x.1 - x.0).max(y.1 - y.0) / across as f64
}

/// At the last tick: agents per cell, and agents minus targets per cell.
fn density<DB: DrawingBackend>(d: &RunData, root: &DrawingArea<DB, Shift>) -> Result<()> {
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
fn color_bar<DB: DrawingBackend>(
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

fn positions<DB: DrawingBackend>(d: &RunData, root: &DrawingArea<DB, Shift>) -> Result<()> {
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
fn control_axes(shown: &[(&u64, &Track)]) -> Vec<usize> {
    (0..3)
        .filter(|&a| {
            shown
                .iter()
                .any(|(_, t)| t.u.iter().any(|u| u[a].is_finite()))
        })
        .collect()
}

/// Scale and unit for accelerations of largest magnitude `max` [m/s²].
fn accel_unit(max: f64) -> (f64, &'static str) {
    if !(max.is_finite() && max > 0.0) || max >= 0.1 {
        (1.0, "m/s²")
    } else if max >= 1e-4 {
        (1e3, "mm/s²")
    } else {
        (1e6, "µm/s²")
    }
}

fn controls<DB: DrawingBackend>(d: &RunData, root: &DrawingArea<DB, Shift>) -> Result<()> {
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

fn cardinality<DB: DrawingBackend>(d: &RunData, root: &DrawingArea<DB, Shift>) -> Result<()> {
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
fn ospa_params(d: &RunData) -> String {
    match d.ospa {
        Some((c, p)) => format!("c = {c} m, p = {p}"),
        None => "c and p not recorded".into(),
    }
}

fn ospa<DB: DrawingBackend>(d: &RunData, root: &DrawingArea<DB, Shift>) -> Result<()> {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_bin_points_into_cells_and_skip_those_outside() {
        let pts = [
            (0.1, 0.1),
            (0.2, 0.3),
            (1.5, 0.5),
            (1.9, 1.9),
            (5.0, 0.0),
            (f64::NAN, 0.0),
        ];
        let c = Counts::of(pts.into_iter(), (0.0, 2.0), (0.0, 2.0), 1.0);
        assert_eq!((c.nx, c.ny), (2, 2));
        assert_eq!(c.counts, vec![2, 1, 0, 1]);
        assert_eq!(c.max(), 2);
    }

    #[test]
    fn count_colors_darken_with_the_count() {
        let (a, b) = (count_color(1, 100), count_color(100, 100));
        assert!(a.0 > count_color(10, 100).0 && count_color(10, 100).0 > b.0);
        assert_eq!(b, RGBColor(8, 48, 107));
        assert_eq!(count_color(1, 1), b);
        assert_eq!(count_color(0, 100), WHITE);
    }

    #[test]
    fn excess_colors_are_white_when_balanced_and_saturate_at_the_largest() {
        assert_eq!(excess_color(0, 5), BALANCED);
        assert_eq!(excess_color(5, 5), RGBColor(33, 102, 172));
        assert_eq!(excess_color(-5, 5), RGBColor(178, 24, 43));
        assert_eq!(excess_color(-9, 5), excess_color(-5, 5));
    }

    #[test]
    fn density_cells_hold_a_few_points_each() {
        let box_ = ((0.0, 100.0), (0.0, 50.0));
        // 10,000 points: about 33 cells across; few points: at least 16, many: at most 80.
        assert!((cell_side(10_000, box_.0, box_.1) - 100.0 / 33.0).abs() < 1e-12);
        assert_eq!(cell_side(3, box_.0, box_.1), 100.0 / 16.0);
        assert_eq!(cell_side(10_000_000, box_.0, box_.1), 100.0 / 80.0);
    }

    #[test]
    fn zoh_holds_each_control_for_one_tick_and_drops_the_last() {
        let t = [0.0, 1.0, 2.0, 3.0];
        let u = [1.0, -2.0, 3.0, 99.0];
        let segs = zoh(&t, &u, 1.0, 3.0);
        assert_eq!(
            segs,
            vec![vec![
                (0.0, 1.0),
                (1.0, 1.0),
                (1.0, -2.0),
                (2.0, -2.0),
                (2.0, 3.0),
                (3.0, 3.0)
            ]]
        );
    }

    #[test]
    fn zoh_breaks_at_missing_samples_and_gaps() {
        let t = [0.0, 1.0, 2.0, 5.0];
        let u = [1.0, f64::NAN, 2.0, 4.0];
        let segs = zoh(&t, &u, 1.0, 10.0);
        assert_eq!(
            segs,
            vec![
                vec![(0.0, 1.0), (1.0, 1.0)],
                vec![(2.0, 2.0), (3.0, 2.0)],
                vec![(5.0, 4.0), (6.0, 4.0)],
            ]
        );
    }

    #[test]
    fn steps_post_holds_until_the_next_sample() {
        let segs = steps_post(&[0.0, 1.0, 2.0], &[4.0, 5.0, 3.0]);
        assert_eq!(
            segs,
            vec![vec![
                (0.0, 4.0),
                (1.0, 4.0),
                (1.0, 5.0),
                (2.0, 5.0),
                (2.0, 3.0)
            ]]
        );
    }

    #[test]
    fn count_axis_fits_the_data_with_integer_ticks() {
        let a = Axis::counts([77.0, 80.0, 71.0, 81.6].into_iter());
        assert_eq!((a.lo, a.hi), (70.0, 83.0));
        assert!(a.ticks.iter().all(|v| v.fract() == 0.0), "{:?}", a.ticks);
        assert!(a.ticks.len() >= 4, "{:?}", a.ticks);
        assert_eq!(a.label(72.0), "72");
        let flat = Axis::counts([4.0, 4.0].into_iter());
        assert_eq!((flat.lo, flat.hi), (3.0, 5.0));
        assert_eq!(flat.ticks, vec![3.0, 4.0, 5.0]);
        assert_eq!(int_range([0.0, 2.0].into_iter()), (0.0, 3.0));
    }

    #[test]
    fn ticks_are_nice_and_labels_tidy() {
        assert_eq!(nice_step(20.0, 6), 5.0);
        assert_eq!(nice_step(0.4, 10), 0.05);
        assert_eq!(
            multiples(-10.0, 10.0, 5.0),
            vec![-10.0, -5.0, 0.0, 5.0, 10.0]
        );
        assert_eq!(tick_label(500.0, decimals(100.0)), "500");
        assert_eq!(tick_label(0.1 + 0.2, decimals(0.05)), "0.30");
        assert_eq!(tick_label(-1e-17, decimals(0.1)), "0.0");
    }

    #[test]
    fn equal_aspect_gives_both_axes_the_same_metres_per_pixel() {
        let (x, y) = equal_aspect((0.0, 10.0), (0.0, 1.0), (100, 50));
        assert_eq!(x, (0.0, 10.0));
        assert_eq!(y, (-2.0, 3.0));
        let (x, y) = equal_aspect((-1.0, 1.0), (-4.0, 4.0), (300, 400));
        assert!(((x.1 - x.0) / 300.0 - (y.1 - y.0) / 400.0).abs() < 1e-12);
        assert!(x.0 <= -1.0 && x.1 >= 1.0 && y.0 <= -4.0 && y.1 >= 4.0);
    }

    /// A small two-agent Clohessy-Wiltshire run directory in a fresh temporary directory.
    /// A run directory as the writer makes it (`named`: columns named after the model, as now)
    /// or as run directories written before the columns were named (`x<i>`, `u<i>`, `p<a>`).
    fn fake_run(tag: &str, agents_header: &str, named: bool) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("rfs-plot-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let w = |f: &str, s: &str| std::fs::write(dir.join(f), s).unwrap();
        let columns = if named {
            r#","state_columns":["x","y","z","vx","vy","vz"],"control_columns":["ax","ay","az"]"#
        } else {
            ""
        };
        w(
            "summary.json",
            &format!(
                r#"{{"scenario":"fake","dt":10.0,"model":{{"name":"clohessy_wiltshire","position_indices":[0,1,2]{columns}}}}}"#
            ),
        );
        w("scenario.toml", "[filter]\nospa_cutoff = 2.5\n");
        let mut a = format!("{agents_header}\n");
        let mut tk = if named {
            "k,t,true_count,expected_count,extracted_count,ospa,min_separation,min_separation_between\n"
        } else {
            "k,t,true_count,expected_count,extracted_count,ospa\n"
        }
        .to_string();
        let mut tg = if named {
            "k,t,index,x,y,z\n"
        } else {
            "k,t,index,p0,p1,p2\n"
        }
        .to_string();
        for k in 0..5 {
            let t = 10.0 * k as f64;
            for id in 0..2 {
                let s = if id == 0 { 1.0 } else { -1.0 };
                let x = s * (1.0 + 0.1 * k as f64);
                a += &format!("{k},{t},{id},1,{x},{x},0.01,0,0,0,{},0.0002,0\n", 1e-3 * s);
                tg += &format!("{k},{t},{id},{s},{s},0\n");
            }
            tk += &format!("{k},{t},2,{},{},0.{k}", 2.0 - 0.1 * k as f64, 2 - k % 2);
            if named {
                // The two agents 2 (1 + 0.1 k) sqrt 2 apart; a closer approach at tick 1.
                let sep = 2.0 * (1.0 + 0.1 * k as f64) * 2f64.sqrt();
                let between = if k == 1 { 0.3 } else { sep };
                tk += &format!(",{sep},{between}");
            }
            tk += "\n";
        }
        w(AGENTS, &a);
        w(TICKS, &tk);
        w(TARGETS, &tg);
        dir
    }

    /// The contents of an SVG's text elements.
    fn texts(svg: &str) -> Vec<String> {
        svg.split("<text")
            .skip(1)
            .filter_map(|s| {
                let body = &s[s.find('>')? + 1..];
                Some(body[..body.find("</text>")?].trim().to_string())
            })
            .collect()
    }

    #[test]
    fn plots_a_run_with_named_axes_and_stated_settings() {
        // A run directory written before the columns were named still plots.
        let old = fake_run("old", "k,t,id,alive,x0,x1,x2,x3,x4,x5,u0,u1,u2", false);
        plot_run(&old).unwrap();
        assert!(
            !old.join("figures").join("separation.svg").exists(),
            "no separation columns, no figure"
        );
        std::fs::remove_dir_all(&old).unwrap();
        let dir = fake_run("ok", "k,t,id,alive,x,y,z,vx,vy,vz,ax,ay,az", true);
        let files = plot_run(&dir).unwrap();
        for name in [
            "trajectories",
            "positions",
            "controls",
            "cardinality",
            "ospa",
            "separation",
        ] {
            for ext in ["png", "svg"] {
                let p = dir.join("figures").join(format!("{name}.{ext}"));
                assert!(files.contains(&p), "{} not written", p.display());
            }
        }
        let svg = |n: &str| std::fs::read_to_string(dir.join("figures").join(n)).unwrap();
        let traj = svg("trajectories.svg");
        assert!(traj.contains("radial x [m]") && traj.contains("along-track y [m]"));
        let pos = svg("positions.svg");
        assert!(pos.contains("cross-track z [m]") && pos.contains("positions of 2 agents"));
        let ctl = svg("controls.svg");
        assert!(ctl.contains("control inputs of 2 agents"), "controls title");
        assert!(ctl.contains("radial a_x [mm/s²]"), "controls unit");
        // OSPA c from scenario.toml, p from the default.
        assert!(svg("ospa.svg").contains("c = 2.5 m, p = 1"));
        // The closest pair against the default radius (no safety section in summary.json).
        let sep = texts(&svg("separation.svg"));
        assert!(
            sep.iter().any(|t| t == "radius 0.5 m (0 ticks below)"),
            "{sep:?}"
        );
        assert!(
            sep.iter().any(|t| t == "fake: closest pair of agents"),
            "{sep:?}"
        );

        let numbers: Vec<String> = texts(&svg("cardinality.svg"))
            .into_iter()
            .filter(|t| t.parse::<f64>().is_ok())
            .collect();
        assert!(numbers.contains(&"2".to_string()), "{numbers:?}");
        assert!(
            numbers.iter().all(|t| !t.contains('.')),
            "integer count labels: {numbers:?}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_missing_column_is_named() {
        let dir = fake_run("bad", "k,t,id,alive,x,yy,z,vx,vy,vz,ax,ay,az", true);
        let e = format!("{:#}", plot_run(&dir).unwrap_err());
        assert!(e.contains("agents.csv") && e.contains("`y`"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
