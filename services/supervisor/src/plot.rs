//! `supervisor plot DIR`: figures of a run directory, as PNG and SVG in `DIR/figures/`.
//!
//! - `trajectories`: agent paths in the x-y plane with snapshots and the targets (like the paper's
//!   trajectory-snapshot figures); rotating targets are drawn at the snapshot times.
//! - `positions`: position time histories of every agent (up to 12) with the final targets dashed.
//! - `controls`: the control input of five agents over time.
//! - `cardinality`: true, expected and extracted number of agents over time.
//! - `ospa`: OSPA between true and estimated positions over time (tracking runs only).

use crate::table::Table;
use anyhow::{Context, Result};
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

const W: u32 = 1000;
const H: u32 = 800;

/// Per-agent time series read from agents.csv.
struct Track {
    t: Vec<f64>,
    p: Vec<[f64; 3]>,
    u: Vec<[f64; 3]>,
}

struct RunData {
    name: String,
    tracks: BTreeMap<u64, Track>,
    targets: BTreeMap<u64, Vec<[f64; 2]>>,
    ticks: Table,
    dims: usize,
    /// Extracted estimates per tick (x-y), when the run had a filter.
    estimates: BTreeMap<u64, Vec<[f64; 2]>>,
}

fn load(dir: &Path) -> Result<RunData> {
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("summary.json")).with_context(|| {
            format!("{} is not a run directory (no summary.json)", dir.display())
        })?,
    )
    .context("summary.json is not JSON")?;
    let name = summary["scenario"].as_str().unwrap_or("run").to_string();
    let pos_idx: Vec<usize> = summary["model"]["position_indices"]
        .as_array()
        .context("summary.json: model.position_indices missing")?
        .iter()
        .filter_map(|v| v.as_u64().map(|v| v as usize))
        .collect();
    let agents = Table::read(&dir.join("agents.csv"))?;
    let (ct, cid) = (
        agents.col("t").context("agents.csv: no column t")?,
        agents.col("id").context("agents.csv: no column id")?,
    );
    let xcols: Vec<usize> = pos_idx
        .iter()
        .map(|i| agents.col(&format!("x{i}")).context("state column"))
        .collect::<Result<_>>()?;
    let ucols: Vec<Option<usize>> = (0..3).map(|i| agents.col(&format!("u{i}"))).collect();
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
    let mut targets: BTreeMap<u64, Vec<[f64; 2]>> = BTreeMap::new();
    if let Ok(tt) = Table::read(&dir.join("targets.csv")) {
        let (k, p0, p1) = (
            tt.col("k").context("k")?,
            tt.col("p0").context("p0")?,
            tt.col("p1").context("p1")?,
        );
        for r in &tt.rows {
            targets.entry(r[k] as u64).or_default().push([r[p0], r[p1]]);
        }
    }
    let ticks = Table::read(&dir.join("ticks.csv"))?;
    let mut estimates: BTreeMap<u64, Vec<[f64; 2]>> = BTreeMap::new();
    if let Ok(et) = Table::read(&dir.join("estimates.csv"))
        && let (Some(k), Some(a), Some(b)) = (
            et.col("k"),
            et.col(&format!("x{}", pos_idx[0])),
            et.col(&format!("x{}", pos_idx[1])),
        )
    {
        for r in &et.rows {
            estimates.entry(r[k] as u64).or_default().push([r[a], r[b]]);
        }
    }
    Ok(RunData {
        name,
        tracks,
        targets,
        ticks,
        dims: pos_idx.len(),
        estimates,
    })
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
                $draw(&data, &root)?;
                root.present().map_err(plot_err)?;
            }
            files.push(p);
            let p = out.join(format!("{}.svg", $name));
            {
                let root = SVGBackend::new(&p, (W, H)).into_drawing_area();
                root.fill(&WHITE).map_err(plot_err)?;
                $draw(&data, &root)?;
                root.present().map_err(plot_err)?;
            }
            files.push(p);
        }};
    }
    both!("trajectories", trajectories);
    both!("positions", positions);
    both!("controls", controls);
    both!("cardinality", cardinality);
    if has_ospa(&data) {
        both!("ospa", ospa);
    }
    Ok(files)
}

/// The legend box every figure uses.
fn legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    pos: SeriesLabelPosition,
) -> Result<()> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(pos)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(plot_err)
}

fn plot_err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow::anyhow!("drawing failed: {e:?}")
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
        .column("ospa")
        .map(|v| v.iter().any(|x| x.is_finite()))
        .unwrap_or(false)
}

fn range(vals: impl Iterator<Item = f64>, pad: f64) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in vals.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let span = (hi - lo).max(1e-9);
    (lo - pad * span, hi + pad * span)
}

fn color(i: usize) -> RGBColor {
    let c = Palette99::pick(i).to_rgba();
    RGBColor(c.0, c.1, c.2)
}

fn trajectories<DB: DrawingBackend>(d: &RunData, root: &DrawingArea<DB, Shift>) -> Result<()> {
    if d.tracks.len() > 12 {
        return snapshots(d, root);
    }
    let all_x = d.tracks.values().flat_map(|t| t.p.iter().map(|p| p[0]));
    let all_y = d.tracks.values().flat_map(|t| t.p.iter().map(|p| p[1]));
    let tx = d.targets.values().flatten().map(|p| p[0]);
    let ty = d.targets.values().flatten().map(|p| p[1]);
    let (x0, x1) = range(all_x.chain(tx), 0.05);
    let (y0, y1) = range(all_y.chain(ty), 0.05);
    // Equal aspect: widen the narrower axis.
    let (cx, cy, half) = (
        (x0 + x1) / 2.0,
        (y0 + y1) / 2.0,
        ((x1 - x0).max(y1 - y0)) / 2.0,
    );
    let mut chart = ChartBuilder::on(root)
        .caption(
            format!("{}: trajectories and targets", d.name),
            ("sans-serif", 26),
        )
        .margin(15)
        .x_label_area_size(50)
        .y_label_area_size(60)
        .build_cartesian_2d(cx - half..cx + half, cy - half..cy + half)
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc("x [m]")
        .y_desc("y [m]")
        .draw()
        .map_err(plot_err)?;
    let many = d.tracks.len() > 12;
    for (i, (id, tr)) in d.tracks.iter().enumerate() {
        let c = if many {
            RGBColor(120, 120, 200)
        } else {
            color(i)
        };
        let s = chart
            .draw_series(LineSeries::new(
                tr.p.iter().map(|p| (p[0], p[1])),
                c.stroke_width(1),
            ))
            .map_err(plot_err)?;
        if !many {
            s.label(format!("agent {id}")).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
            });
        }
    }
    // Snapshots: five evenly spaced ticks, agents as circles (darker later), targets as crosses.
    let ticks: Vec<u64> = d.targets.keys().copied().collect();
    let snap_ks: Vec<u64> = if ticks.is_empty() {
        vec![]
    } else {
        (0..5).map(|s| ticks[(s * (ticks.len() - 1)) / 4]).collect()
    };
    let kt = d.ticks.column("k").unwrap_or_default();
    let tt = d.ticks.column("t").unwrap_or_default();
    let time_of = |k: u64| {
        kt.iter()
            .position(|&v| v as u64 == k)
            .map(|i| tt[i])
            .unwrap_or(f64::NAN)
    };
    for (s, &k) in snap_ks.iter().enumerate() {
        let shade = (200 - 40 * s as i32).max(0) as u8;
        let c = RGBColor(shade, shade, shade);
        let t = time_of(k);
        let pts: Vec<(f64, f64)> = d
            .tracks
            .values()
            .filter_map(|tr| {
                tr.t.iter()
                    .position(|&v| (v - t).abs() < 1e-12)
                    .map(|i| (tr.p[i][0], tr.p[i][1]))
            })
            .collect();
        chart
            .draw_series(pts.iter().map(|&p| Circle::new(p, 4, c.filled())))
            .map_err(plot_err)?
            .label(format!("agents at t = {t:.3} s"))
            .legend(move |(x, y)| Circle::new((x + 10, y), 4, c.filled()));
        if moving_targets(d)
            && s < snap_ks.len() - 1
            && let Some(tp) = d.targets.get(&k)
        {
            chart
                .draw_series(
                    tp.iter()
                        .map(|p| Cross::new((p[0], p[1]), 4, c.stroke_width(1))),
                )
                .map_err(plot_err)?;
        }
    }
    if let Some(last) = d.targets.values().last() {
        chart
            .draw_series(
                last.iter()
                    .map(|p| Cross::new((p[0], p[1]), 7, BLACK.stroke_width(2))),
            )
            .map_err(plot_err)?
            .label("targets (final)")
            .legend(|(x, y)| Cross::new((x + 10, y), 6, BLACK.stroke_width(2)));
    }
    legend(&mut chart, SeriesLabelPosition::UpperRight)?;
    Ok(())
}

/// Six snapshot panels (large swarms): agents, estimates and targets at evenly spaced ticks, on the
/// same axes, like the paper's star snapshots.
fn snapshots<DB: DrawingBackend>(d: &RunData, root: &DrawingArea<DB, Shift>) -> Result<()> {
    let all = d
        .tracks
        .values()
        .flat_map(|t| t.p.iter().map(|p| [p[0], p[1]]))
        .chain(d.targets.values().flatten().copied());
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for p in all.filter(|p| p[0].is_finite() && p[1].is_finite()) {
        lo = lo.min(p[0].min(p[1]));
        hi = hi.max(p[0].max(p[1]));
    }
    let half = (hi.abs().max(lo.abs()) * 1.05).max(1.0);
    let ks: Vec<u64> = d.targets.keys().copied().collect();
    let title = root
        .titled(
            &format!("{}: snapshots of agents, estimates and targets", d.name),
            ("sans-serif", 24),
        )
        .map_err(plot_err)?;
    let panels = title.split_evenly((2, 3));
    let kt = d.ticks.column("k").unwrap_or_default();
    let tt = d.ticks.column("t").unwrap_or_default();
    for (i, panel) in panels.iter().enumerate() {
        let Some(&k) = ks.get(i * (ks.len().max(1) - 1) / 5) else {
            continue;
        };
        let t = kt
            .iter()
            .position(|&v| v as u64 == k)
            .map_or(f64::NAN, |j| tt[j]);
        let mut chart = ChartBuilder::on(panel)
            .caption(format!("t = {:.0} s", t), ("sans-serif", 18))
            .margin(8)
            .x_label_area_size(35)
            .y_label_area_size(45)
            .build_cartesian_2d(-half..half, -half..half)
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc("x [m]")
            .y_desc("y [m]")
            .max_light_lines(0)
            .draw()
            .map_err(plot_err)?;
        let green = RGBColor(0, 150, 60);
        if let Some(tp) = d.targets.get(&k) {
            let s = chart
                .draw_series(
                    tp.iter()
                        .map(|p| Cross::new((p[0], p[1]), 4, green.stroke_width(2))),
                )
                .map_err(plot_err)?;
            if i == 0 {
                s.label("targets")
                    .legend(move |(x, y)| Cross::new((x + 10, y), 4, green.stroke_width(2)));
            }
        }
        let agents: Vec<(f64, f64)> = d
            .tracks
            .values()
            .filter_map(|tr| {
                tr.t.iter()
                    .position(|&v| (v - t).abs() < 1e-9)
                    .map(|j| (tr.p[j][0], tr.p[j][1]))
            })
            .collect();
        let s = chart
            .draw_series(
                agents
                    .iter()
                    .map(|&p| Circle::new(p, 4, BLACK.stroke_width(1))),
            )
            .map_err(plot_err)?;
        if i == 0 {
            s.label("true agents")
                .legend(|(x, y)| Circle::new((x + 10, y), 4, BLACK.stroke_width(1)));
        }
        if let Some(es) = d.estimates.get(&k) {
            let red = RGBColor(200, 30, 30);
            let s = chart
                .draw_series(
                    es.iter()
                        .map(|p| Circle::new((p[0], p[1]), 2, red.filled())),
                )
                .map_err(plot_err)?;
            if i == 0 {
                s.label("estimates")
                    .legend(move |(x, y)| Circle::new((x + 10, y), 2, red.filled()));
            }
        }
        if i == 0 {
            legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
        }
    }
    Ok(())
}

fn positions<DB: DrawingBackend>(d: &RunData, root: &DrawingArea<DB, Shift>) -> Result<()> {
    let axes = ["x", "y", "z"];
    let panels = root.split_evenly((d.dims.min(3), 1));
    let shown: Vec<(&u64, &Track)> = d.tracks.iter().take(12).collect();
    let (t0, t1) = range(shown.iter().flat_map(|(_, t)| t.t.iter().copied()), 0.0);
    for (a, panel) in panels.iter().enumerate() {
        let vals = shown
            .iter()
            .flat_map(|(_, t)| t.p.iter().map(move |p| p[a]));
        let tv = d
            .targets
            .values()
            .last()
            .into_iter()
            .flatten()
            .filter_map(|p| p.get(a).copied());
        let (y0, y1) = range(vals.chain(tv), 0.05);
        let mut chart = ChartBuilder::on(panel)
            .caption(
                if a == 0 {
                    format!("{}: position time histories", d.name)
                } else {
                    String::new()
                },
                ("sans-serif", 22),
            )
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(t0..t1, y0..y1)
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc("time [s]")
            .y_desc(format!("{} [m]", axes[a]))
            .draw()
            .map_err(plot_err)?;
        for (i, (id, tr)) in shown.iter().enumerate() {
            let c = color(i);
            let s = chart
                .draw_series(LineSeries::new(
                    tr.t.iter().zip(&tr.p).map(|(t, p)| (*t, p[a])),
                    c.stroke_width(2),
                ))
                .map_err(plot_err)?;
            if a == 0 {
                s.label(format!("agent {id}")).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
            }
        }
        if !moving_targets(d)
            && d.tracks.len() <= 12
            && let Some(last) = d.targets.values().last()
        {
            {
                let mut levels: Vec<f64> = last.iter().filter_map(|p| p.get(a).copied()).collect();
                levels.sort_by(f64::total_cmp);
                levels.dedup_by(|x, y| (*x - *y).abs() < 1e-9);
                for (j, v) in levels.iter().enumerate() {
                    let s = chart
                        .draw_series(DashedLineSeries::new(
                            vec![(t0, *v), (t1, *v)],
                            6,
                            4,
                            BLACK.stroke_width(1),
                        ))
                        .map_err(plot_err)?;
                    if a == 0 && j == 0 {
                        s.label("target values")
                            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
                    }
                }
            }
        }
        if a == 0 {
            legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
        }
    }
    Ok(())
}

fn controls<DB: DrawingBackend>(d: &RunData, root: &DrawingArea<DB, Shift>) -> Result<()> {
    let shown: Vec<(&u64, &Track)> = d.tracks.iter().take(5).collect();
    let nu = (0..3)
        .filter(|&a| {
            shown
                .iter()
                .any(|(_, t)| t.u.iter().any(|u| u[a].is_finite()))
        })
        .count()
        .max(1);
    let axes = ["a_x", "a_y", "a_z"];
    let panels = root.split_evenly((nu, 1));
    let (t0, t1) = range(shown.iter().flat_map(|(_, t)| t.t.iter().copied()), 0.0);
    for (a, panel) in panels.iter().enumerate() {
        let (y0, y1) = range(
            shown
                .iter()
                .flat_map(|(_, t)| t.u.iter().map(move |u| u[a])),
            0.05,
        );
        let mut chart = ChartBuilder::on(panel)
            .caption(
                if a == 0 {
                    format!("{}: control input of five agents", d.name)
                } else {
                    String::new()
                },
                ("sans-serif", 22),
            )
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(80)
            .build_cartesian_2d(t0..t1, y0..y1)
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc("time [s]")
            .y_desc(format!("{} [m/s^2]", axes[a]))
            .draw()
            .map_err(plot_err)?;
        for (i, (id, tr)) in shown.iter().enumerate() {
            let c = color(i);
            let pts: Vec<(f64, f64)> =
                tr.t.iter()
                    .zip(&tr.u)
                    .filter(|(_, u)| u[a].is_finite())
                    .map(|(t, u)| (*t, u[a]))
                    .collect();
            let s = chart
                .draw_series(LineSeries::new(pts, c.stroke_width(2)))
                .map_err(plot_err)?;
            if a == 0 {
                s.label(format!("agent {id}")).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
            }
        }
        if a == 0 {
            legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
        }
    }
    Ok(())
}

fn series<DB: DrawingBackend>(
    d: &RunData,
    root: &DrawingArea<DB, Shift>,
    title: &str,
    ylabel: &str,
    cols: &[(&str, &str, RGBColor)],
) -> Result<()> {
    let t = d.ticks.column("t")?;
    let data: Vec<(String, Vec<f64>, RGBColor)> = cols
        .iter()
        .filter_map(|(c, label, col)| d.ticks.column(c).ok().map(|v| (label.to_string(), v, *col)))
        .collect();
    let (t0, t1) = range(t.iter().copied(), 0.0);
    let (y0, y1) = range(
        data.iter()
            .flat_map(|(_, v, _)| v.iter().copied())
            .chain([0.0]),
        0.05,
    );
    let mut chart = ChartBuilder::on(root)
        .caption(format!("{}: {title}", d.name), ("sans-serif", 24))
        .margin(15)
        .x_label_area_size(50)
        .y_label_area_size(60)
        .build_cartesian_2d(t0..t1, y0..y1)
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc("time [s]")
        .y_desc(ylabel)
        .draw()
        .map_err(plot_err)?;
    for (label, v, c) in data {
        let c2 = c;
        chart
            .draw_series(LineSeries::new(
                t.iter()
                    .zip(&v)
                    .filter(|(_, y)| y.is_finite())
                    .map(|(a, b)| (*a, *b)),
                c.stroke_width(2),
            ))
            .map_err(plot_err)?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c2.stroke_width(2)));
    }
    legend(&mut chart, SeriesLabelPosition::LowerRight)?;
    Ok(())
}

fn cardinality<DB: DrawingBackend>(d: &RunData, root: &DrawingArea<DB, Shift>) -> Result<()> {
    series(
        d,
        root,
        "true vs estimated number of agents",
        "number of agents",
        &[
            ("true_count", "true", BLACK),
            (
                "expected_count",
                "expected (sum of weights)",
                RGBColor(200, 40, 40),
            ),
            (
                "extracted_count",
                "extracted estimates",
                RGBColor(40, 90, 200),
            ),
        ],
    )
}

fn ospa<DB: DrawingBackend>(d: &RunData, root: &DrawingArea<DB, Shift>) -> Result<()> {
    series(
        d,
        root,
        "OSPA between true and estimated positions",
        "OSPA [m]",
        &[("ospa", "OSPA", RGBColor(40, 90, 200))],
    )
}
