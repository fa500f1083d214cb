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

mod axes;
mod density;
mod histories;
mod legend;
mod separation;
mod series;
mod snapshots;
mod tracks;

use density::{density, is_dense};
use histories::{cardinality, control_axes, controls, ospa, positions};
use series::{has_ospa, shown};
use snapshots::trajectories;

use crate::table::Table;
use anyhow::{Context, Result, bail};
use plotters::coord::Shift;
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

/// Draws `$draw(data, &root)` into `$out/$name.png` and `$out/$name.svg` (`$size` pixels, on
/// white) and pushes both paths onto `$files` (the run's and the soak's figures).
macro_rules! png_and_svg {
    ($files:expr, $out:expr, $size:expr, $name:expr, $draw:ident, $data:expr) => {{
        use plotters::prelude::{BitMapBackend, IntoDrawingArea, SVGBackend, WHITE};
        let p = $out.join(format!("{}.png", $name));
        {
            let root = BitMapBackend::new(&p, $size).into_drawing_area();
            root.fill(&WHITE).map_err($crate::plot::plot_err)?;
            anyhow::Context::with_context($draw($data, &root), || {
                format!("drawing {}", p.display())
            })?;
            root.present().map_err($crate::plot::plot_err)?;
        }
        $files.push(p);
        let p = $out.join(format!("{}.svg", $name));
        {
            let root = SVGBackend::new(&p, $size).into_drawing_area();
            root.fill(&WHITE).map_err($crate::plot::plot_err)?;
            anyhow::Context::with_context($draw($data, &root), || {
                format!("drawing {}", p.display())
            })?;
            root.present().map_err($crate::plot::plot_err)?;
        }
        $files.push(p);
    }};
}
pub(crate) use png_and_svg;

/// Writes every figure of `dir` as PNG and SVG; returns the files written.
pub fn plot_run(dir: &Path) -> Result<Vec<PathBuf>> {
    let data = load(dir)?;
    let out = dir.join("figures");
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let mut files = Vec::new();
    macro_rules! both {
        ($name:expr, $draw:ident) => {
            png_and_svg!(files, out, (W, H), $name, $draw, &data)
        };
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

/// A drawing error of plotters as an error of ours.
pub(crate) fn plot_err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow::anyhow!("drawing failed: {e:?}")
}

#[cfg(test)]
mod tests;
