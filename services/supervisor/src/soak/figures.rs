//! Figures.

use super::*;

pub(super) const W: u32 = 1000;
pub(super) const H: u32 = 700;
pub(super) const FONT: &str = "sans-serif";
pub(super) const COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(127, 127, 127),
];

pub(super) use crate::plot::plot_err;

/// The soak's data for its figures.
pub(super) struct SoakData {
    name: String,
    /// The window of ticks_per_s [s].
    window: f64,
    table: crate::table::Table,
    /// Time column in `unit`s.
    t: Vec<f64>,
    unit: &'static str,
}

impl SoakData {
    fn col(&self, name: &str) -> Vec<f64> {
        self.table
            .column(name)
            .unwrap_or_else(|_| vec![f64::NAN; self.t.len()])
    }
}

/// Writes the figures of soak directory `dir` (holding soak.csv) to `dir/figures/`: `rss`,
/// `rate` and `shm_fds`, as PNG and SVG. Returns the files written.
pub fn plot_soak(dir: &Path) -> Result<Vec<PathBuf>> {
    let table = crate::table::Table::read(&dir.join("soak.csv"))?;
    let secs = table.column("t_s")?;
    let end = secs
        .iter()
        .copied()
        .filter(|x| x.is_finite())
        .fold(0.0, f64::max);
    let (scale, unit) = if end > 3.0 * 3600.0 {
        (3600.0, "h")
    } else if end > 180.0 {
        (60.0, "min")
    } else {
        (1.0, "s")
    };
    let json = std::fs::read_to_string(dir.join("soak.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .unwrap_or_default();
    let name = json["scenario"]
        .as_str()
        .map(str::to_string)
        .unwrap_or_else(|| dir.display().to_string());
    let window = json["sample_every_s"]
        .as_f64()
        .unwrap_or(0.0)
        .max(RATE_WINDOW.as_secs_f64());
    let d = SoakData {
        name,
        window,
        t: secs.iter().map(|s| s / scale).collect(),
        table,
        unit,
    };
    let out = dir.join("figures");
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let mut files = Vec::new();
    macro_rules! both {
        ($fig:expr, $draw:ident) => {
            crate::plot::png_and_svg!(files, out, (W, H), $fig, $draw, &d)
        };
    }
    both!("rss", rss_figure);
    both!("rate", rate_figure);
    both!("shm_fds", shm_fds_figure);
    Ok(files)
}

/// Upper end of a 0-based axis showing `vals`.
pub(super) fn top(vals: &[&[f64]]) -> f64 {
    let m = vals
        .iter()
        .flat_map(|v| v.iter())
        .copied()
        .filter(|x| x.is_finite())
        .fold(0.0, f64::max);
    if m > 0.0 { m * 1.1 } else { 1.0 }
}

/// The samples `(t[i], v[i])` as polylines, broken where a value is missing.
pub(super) fn segments(t: &[f64], v: &[f64]) -> Vec<Vec<(f64, f64)>> {
    let mut out: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
    for (&ti, &vi) in t.iter().zip(v) {
        if ti.is_finite() && vi.is_finite() {
            if let Some(s) = out.last_mut() {
                s.push((ti, vi));
            }
        } else if out.last().is_some_and(|s| !s.is_empty()) {
            out.push(Vec::new());
        }
    }
    out.retain(|s| !s.is_empty());
    out
}

/// A line chart of `series` (label, values, colour) on `area`, legend in a row above.
pub(super) fn line_chart<DB: DrawingBackend>(
    d: &SoakData,
    area: &DrawingArea<DB, Shift>,
    title: &str,
    ydesc: &str,
    series: &[(String, Vec<f64>, RGBColor)],
    marks: &[(String, Vec<f64>, RGBColor)],
) -> Result<()> {
    let body = area.titled(title, (FONT, 22)).map_err(plot_err)?;
    let (legend, plot) = body.split_vertically(30);
    let style = TextStyle::from((FONT, 15).into_font());
    let mut x = 20;
    for (label, _, c) in series.iter().chain(marks) {
        legend
            .draw(&PathElement::new(
                vec![(x, 15), (x + 24, 15)],
                c.stroke_width(3),
            ))
            .map_err(plot_err)?;
        legend
            .draw(&Text::new(label.clone(), (x + 30, 7), style.clone()))
            .map_err(plot_err)?;
        x += 30 + 9 * label.len() as i32 + 24;
    }
    let xmax =
        d.t.iter()
            .copied()
            .filter(|x| x.is_finite())
            .fold(0.0, f64::max)
            .max(1e-9);
    let vals: Vec<&[f64]> = series.iter().map(|s| s.1.as_slice()).collect();
    let ymax = top(&vals);
    let mut chart = ChartBuilder::on(&plot)
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(80)
        .build_cartesian_2d(0.0..xmax, 0.0..ymax)
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc(format!("time [{}]", d.unit))
        .y_desc(ydesc)
        .x_label_formatter(&|v| short_number(*v))
        .y_label_formatter(&|v| short_number(*v))
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 16))
        .bold_line_style(RGBColor(210, 210, 210))
        .light_line_style(RGBColor(238, 238, 238))
        .draw()
        .map_err(plot_err)?;
    for (_, v, c) in series {
        for seg in segments(&d.t, v) {
            chart
                .draw_series(LineSeries::new(seg, c.stroke_width(2)))
                .map_err(plot_err)?;
        }
    }
    // Events where their cumulative count rises: kills as lines across the chart, restarts as
    // ticks along its top edge (they mostly coincide).
    for (i, (_, v, c)) in marks.iter().enumerate() {
        let from = if i == 0 { 0.0 } else { 0.92 * ymax };
        let mut prev = 0.0;
        for (&t, &k) in d.t.iter().zip(v) {
            if k.is_finite() && k > prev {
                chart
                    .draw_series(LineSeries::new(
                        [(t, from), (t, ymax)],
                        c.mix(0.6).stroke_width(if i == 0 { 1 } else { 3 }),
                    ))
                    .map_err(plot_err)?;
                prev = k;
            }
        }
    }
    Ok(())
}

/// `v` with at most three decimals and no trailing zeros: 20, 2.5, 0.125.
pub(super) fn short_number(v: f64) -> String {
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.into() }
}

/// Kill and restart markers, if any happened.
pub(super) fn event_marks(d: &SoakData) -> Vec<(String, Vec<f64>, RGBColor)> {
    let mut m = Vec::new();
    for (col, label, c) in [
        ("kills", "stage killed", RGBColor(200, 0, 0)),
        ("restarts", "stage restarted", RGBColor(0, 150, 150)),
    ] {
        let v = d.col(col);
        if v.iter().any(|x| x.is_finite() && *x > 0.0) {
            m.push((label.to_string(), v, c));
        }
    }
    m
}

pub(super) fn rss_figure<DB: DrawingBackend>(
    d: &SoakData,
    area: &DrawingArea<DB, Shift>,
) -> Result<()> {
    let roles = [
        "soak",
        "supervisor",
        "plant",
        "sensor",
        "filter",
        "controller",
    ];
    let series: Vec<_> = roles
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let v = d
                .col(&format!("rss_kb_{r}"))
                .iter()
                .map(|k| k / 1024.0)
                .collect();
            (r.to_string(), v, COLORS[i % COLORS.len()])
        })
        .collect();
    line_chart(
        d,
        area,
        &format!("{}: resident memory per process", d.name),
        "resident memory [MiB]",
        &series,
        &[],
    )
}

pub(super) fn rate_figure<DB: DrawingBackend>(
    d: &SoakData,
    area: &DrawingArea<DB, Shift>,
) -> Result<()> {
    let series = [(
        "ticks per second".to_string(),
        d.col("ticks_per_s"),
        COLORS[0],
    )];
    line_chart(
        d,
        area,
        &format!(
            "{}: throughput (ticks/s over the last {} s)",
            d.name,
            short_number(d.window)
        ),
        "ticks per second",
        &series,
        &event_marks(d),
    )
}

pub(super) fn shm_fds_figure<DB: DrawingBackend>(
    d: &SoakData,
    area: &DrawingArea<DB, Shift>,
) -> Result<()> {
    let (upper, lower) = area.split_vertically(H / 2);
    let counts = [
        ("shm files".to_string(), d.col("shm_files"), COLORS[0]),
        (
            "fds supervisor".to_string(),
            d.col("fds_supervisor"),
            COLORS[1],
        ),
        ("fds stages".to_string(), d.col("fds_stages"), COLORS[2]),
        ("fds soak".to_string(), d.col("fds_soak"), COLORS[5]),
    ];
    line_chart(
        d,
        &upper,
        &format!("{}: /dev/shm files and open file descriptors", d.name),
        "count",
        &counts,
        &event_marks(d),
    )?;
    let mib: Vec<f64> = d.col("shm_bytes").iter().map(|b| b / 1048576.0).collect();
    line_chart(
        d,
        &lower,
        &format!("{}: /dev/shm allocated", d.name),
        "MiB",
        &[("shm allocated".to_string(), mib, COLORS[3])],
        &[],
    )
}
