//! The live terminal view (ratatui): the numbers of the current tick and a scatter of targets,
//! estimates and agents. `q`, Esc, Ctrl-C, SIGINT or SIGTERM quit; `r` fits the scatter to the
//! current points.

use std::time::{Duration, Instant};

use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind, KeyModifiers};
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Style};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::{Axis, Block, Chart, Dataset, GraphType, Paragraph};
use wire::{RunInfo, remove_run};

use crate::scatter::{self, Extent};
use crate::{End, RunHold, View, supervisor_alive};

/// How the three sets are drawn, bottom to top: a later set hides an earlier one in a cell.
const TARGET: (char, Color) = ('+', Color::Blue);
const ESTIMATE: (char, Color) = ('x', Color::Red);
/// Agents use ratatui's dot marker, this glyph.
const AGENT: (char, Color) = ('•', Color::Green);

/// What the scatter keeps from frame to frame.
#[derive(Default)]
struct ScatterState {
    /// Grow-only bounds of agents and targets (before the aspect correction).
    view: Option<Extent>,
}

/// Runs the live view until the user quits. When the run ends, the monitor lets go of it at
/// once (drops its ports and node: the supervisor removes the run's shared memory only when no
/// node of the run is left) and keeps showing the last tick until the user quits.
pub fn run(attached: RunHold, view: &mut View, cfg: &wire::iox::Config) -> anyhow::Result<End> {
    let mut term = ratatui::try_init().map_err(|e| {
        anyhow::anyhow!(
            "the live view needs a terminal ({e}); use --json (one line per tick) or --once --json"
        )
    })?;
    let r = watch(&mut term, attached, view, cfg);
    ratatui::restore();
    r
}

fn watch(
    term: &mut ratatui::DefaultTerminal,
    attached: RunHold,
    view: &mut View,
    cfg: &wire::iox::Config,
) -> anyhow::Result<End> {
    let mut attached = Some(attached);
    let mut sc = ScatterState::default();
    let mut last_check = Instant::now();
    let mut finished = false;
    loop {
        if let Some(a) = &attached {
            let polled = a.ports.poll(view);
            let ended = match polled {
                Ok(summaries) => {
                    for s in summaries {
                        view.on_summary(s);
                    }
                    if last_check.elapsed() >= Duration::from_millis(250) {
                        last_check = Instant::now();
                        !supervisor_alive(cfg)
                    } else {
                        false
                    }
                }
                // A run being taken down may fail a read; only a live run's failure is an error.
                Err(e) if supervisor_alive(cfg) => return Err(e.into()),
                Err(_) => true,
            };
            if ended {
                attached = None; // ports, then the node
                let _ = remove_run(cfg); // the last one out removes what is left
                finished = true;
            }
        }
        // The node's signal handling (wire::create_node) catches SIGINT and SIGTERM, so the
        // live view has to look for them itself, also after it let go of the run.
        if wire::signals::stop_signal().is_some() {
            return Ok(End::Quit);
        }
        term.draw(|f| draw(f, view, &mut sc, finished))?;
        if event::poll(Duration::from_millis(100))?
            && let Event::Key(k) = event::read()?
            && k.kind == KeyEventKind::Press
        {
            match k.code {
                KeyCode::Char('q') | KeyCode::Esc => return Ok(End::Quit),
                KeyCode::Char('c') if k.modifiers.contains(KeyModifiers::CONTROL) => {
                    return Ok(End::Quit);
                }
                KeyCode::Char('r') => sc.view = None,
                _ => {}
            }
        }
    }
}

/// Cells of the chart's plotting area inside `inner` (the chart's block interior), laid out as
/// ratatui's `Chart` does: one row of x labels and one of the x axis at the bottom; the y
/// labels (or the part of the first x label left of the y axis), at most a third of the width,
/// and one column of the y axis on the left.
fn plot_cells(inner: Rect, y_label_w: usize, x_label0_w: usize) -> (u16, u16) {
    let left = (y_label_w.max(x_label0_w.saturating_sub(1)) as u16).min(inner.width / 3);
    (
        inner.width.saturating_sub(left + 1),
        inner.height.saturating_sub(2),
    )
}

fn width(l: &[String; 3]) -> usize {
    l.iter().map(|s| s.chars().count()).max().unwrap_or(0)
}

fn glyph((c, col): (char, Color)) -> Span<'static> {
    Span::styled(c.to_string(), Style::default().fg(col))
}

fn draw(f: &mut ratatui::Frame, v: &View, sc: &mut ScatterState, finished: bool) {
    let [head, body] =
        Layout::vertical([Constraint::Length(9), Constraint::Min(6)]).areas(f.area());

    // ---- scatter geometry: grow-only bounds, equal aspect, one point per cell ----
    let data = Extent::of(&[&v.agents, &v.targets]);
    sc.view = scatter::grow(sc.view, data);
    let base = sc.view.unwrap_or(Extent {
        x: [-1.0, 1.0],
        y: [-1.0, 1.0],
    });
    let chart_block = Block::bordered().title("positions (m)");
    let inner = chart_block.inner(body);
    let (mut lw, mut b, mut cells) = ((0, 0), base, (0, 0));
    // The labels' width decides the plot's width, which decides the bounds and the labels.
    for _ in 0..4 {
        cells = plot_cells(inner, lw.0, lw.1);
        b = base.equal_aspect(cells.0, cells.1);
        let next = (
            width(&scatter::labels(b.y)),
            scatter::labels(b.x)[0].chars().count(),
        );
        if next == lw {
            break;
        }
        lw = next;
    }
    let (cols, rows) = cells;
    let (targets, _) = scatter::decimate(&v.targets, &b, cols, rows);
    let (estimates, est_out) = scatter::decimate(&v.estimates, &b, cols, rows);
    let (agents, _) = scatter::decimate(&v.agents, &b, cols, rows);

    // ---- header ----
    let us = |ns: u64| ns as f64 / 1e3;
    let fmt = |x: f64| {
        if x.is_finite() {
            format!("{x:.4}")
        } else {
            "-".into()
        }
    };
    let (name, steps) = match &v.info {
        Some(i) => (RunInfo::read_text(&i.name), i.steps.to_string()),
        None => ("?".into(), "?".into()),
    };
    let mut lines = vec![Line::from(format!(
        "run {}  scenario {name}{}   (q quits, r refits)",
        v.run.env_value(),
        if finished { "  [finished]" } else { "" }
    ))];
    match &v.last {
        None => lines.push(Line::from("waiting for the first tick ...")),
        Some(s) => {
            let rate = if v.rate.is_finite() {
                format!("{:.1}", v.rate)
            } else {
                "-".into()
            };
            lines.push(Line::from(format!(
                "tick {}/{steps}   rate {rate} ticks/s",
                s.tick
            )));
            lines.push(Line::from(format!(
                "agents: true {}  estimated {}  expected {:.2}  components {}",
                s.true_count, s.extracted_count, s.expected_count, s.components
            )));
            lines.push(Line::from(format!(
                "OSPA {}   cost {}   closest pair {} m (during the step {} m)",
                fmt(s.ospa),
                fmt(s.cost),
                fmt(s.min_separation),
                fmt(s.min_separation_between)
            )));
            lines.push(Line::from(format!(
                "latency us: plant {:.1}  sensor {:.1}  filter {:.1}  controller {:.1}   round trip {:.1}",
                us(s.stage_latency_ns[0]),
                us(s.stage_latency_ns[1]),
                us(s.stage_latency_ns[2]),
                us(s.stage_latency_ns[3]),
                us(s.round_trip_ns)
            )));
        }
    }
    let per_col = if cols > 1 {
        b.width() / f64::from(cols - 1)
    } else {
        f64::NAN
    };
    let mut legend = vec![
        Span::raw("scatter, bottom to top: "),
        glyph(TARGET),
        Span::raw(" targets  "),
        glyph(ESTIMATE),
        Span::raw(" estimates  "),
        glyph(AGENT),
        Span::raw(" agents"),
        Span::raw(format!(
            "   cell {:.2} x {:.2} m",
            per_col,
            per_col * scatter::CELL_ASPECT
        )),
    ];
    if est_out > 0 {
        legend.push(Span::raw(format!("   {est_out} estimates off the plot")));
    }
    lines.push(Line::from(legend));
    f.render_widget(
        Paragraph::new(lines).block(Block::bordered().title("rfs-swarm monitor")),
        head,
    );

    // ---- scatter ----
    let set = |name: &'static str, (_, col): (char, Color), marker: Marker, data| {
        Dataset::default()
            .name(name)
            .marker(marker)
            .graph_type(GraphType::Scatter)
            .style(Style::default().fg(col))
            .data(data)
    };
    let ds = vec![
        set("targets", TARGET, Marker::Custom(TARGET.0), &targets),
        set(
            "estimates",
            ESTIMATE,
            Marker::Custom(ESTIMATE.0),
            &estimates,
        ),
        set("agents", AGENT, Marker::Dot, &agents),
    ];
    let lab = |b: [f64; 2]| scatter::labels(b).map(Line::from).to_vec();
    let chart = Chart::new(ds)
        .block(chart_block)
        .legend_position(None)
        .x_axis(Axis::default().title("x (m)").bounds(b.x).labels(lab(b.x)))
        .y_axis(Axis::default().title("y (m)").bounds(b.y).labels(lab(b.y)));
    f.render_widget(chart, body);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plot_cells_follow_the_chart_layout() {
        let inner = Rect::new(0, 0, 100, 30);
        // Labels 5 wide: 5 columns of labels, 1 of axis; 2 rows of labels and axis.
        assert_eq!(plot_cells(inner, 5, 3), (94, 28));
        // A wider first x label pushes the axis right (its last char sits under the axis).
        assert_eq!(plot_cells(inner, 2, 8), (92, 28));
        // Labels take at most a third of the width.
        assert_eq!(plot_cells(inner, 60, 0), (66, 28));
        assert_eq!(plot_cells(Rect::new(0, 0, 1, 1), 3, 3), (0, 0));
    }

    /// The glyphs the legend names are the ones ratatui draws.
    #[test]
    fn legend_glyphs_are_the_drawn_markers() {
        use ratatui::backend::TestBackend;
        let mut view = View::new(wire::RunId(1), true);
        view.targets = vec![[-5.0, 0.0]];
        view.estimates = vec![[5.0, 0.0], [0.0, 1.0]];
        view.agents = vec![[5.0, 0.0]];
        let mut term = ratatui::Terminal::new(TestBackend::new(80, 30)).unwrap();
        let mut sc = ScatterState::default();
        term.draw(|f| draw(f, &view, &mut sc, false)).unwrap();
        let buf = term.backend().buffer().clone();
        let plot: Vec<(String, Color)> = (10..30)
            .flat_map(|y| (0..80).map(move |x| (x, y)))
            .map(|(x, y)| (buf[(x, y)].symbol().to_string(), buf[(x, y)].fg))
            .collect();
        let count = |g: char, c: Color| {
            plot.iter()
                .filter(|(s, col)| *s == g.to_string() && *col == c)
                .count()
        };
        assert_eq!(count(TARGET.0, TARGET.1), 1, "one blue +");
        assert_eq!(count(AGENT.0, AGENT.1), 1, "one green dot");
        // The estimate under the agent is hidden by it; the other one shows.
        assert_eq!(count(ESTIMATE.0, ESTIMATE.1), 1, "one red x");
        let head: String = (0..9)
            .flat_map(|y| (0..80).map(move |x| (x, y)))
            .map(|(x, y)| buf[(x, y)].symbol().to_string())
            .collect();
        assert!(head.contains("+ targets  x estimates  • agents"), "{head}");
    }
}
