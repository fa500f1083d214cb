//! `monitor`: a read-only view of a running pipeline.
//!
//! ```text
//! monitor [--run NAME] [--once | --json] [--wait SECS]
//! ```
//! - no flag: live terminal view (ratatui): tick and rate, true vs estimated count, OSPA, cost,
//!   per-stage latency, a scatter of agents, estimates and targets. `q` or Esc quits.
//! - `--json`: one JSON line per tick on stdout, until the run ends.
//! - `--once` (or `--once --json`): one JSON snapshot of the current tick, then exit.
//!
//! Runs are found from the iceoryx2 service directory (`wire::list_runs`); `--run` takes a run id
//! (or a unique prefix of it) or a scenario name. The monitor opens the run's services read-only
//! (`OpenOnly`, never creating a ghost run), subscribes with history 1 (it gets the last tick at
//! once) and holds no port the supervisor waits for: safe-overflow buffers drop the oldest sample
//! when a monitor lags, so it never slows the loop. Several monitors may watch one run. When the
//! run ends (its supervisor node is gone) the monitor exits; the last process out removes the
//! run's shared memory.

use std::io::Write;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use serde_json::{Value, json};
use wire::*;

type Result<T, E = String> = std::result::Result<T, E>;

struct Args {
    run: Option<String>,
    once: bool,
    json: bool,
    wait: Duration,
}

fn parse() -> Result<Args, String> {
    let usage = "usage: monitor [--run NAME] [--once | --json] [--wait SECS]";
    let mut a = Args {
        run: None,
        once: false,
        json: false,
        wait: Duration::from_secs(10),
    };
    let mut it = std::env::args().skip(1);
    while let Some(x) = it.next() {
        match x.as_str() {
            "--run" => a.run = Some(it.next().ok_or(usage)?),
            "--once" => a.once = true,
            "--json" => a.json = true,
            "--wait" => {
                let v: f64 = it
                    .next()
                    .and_then(|v| v.parse().ok())
                    .ok_or("--wait needs seconds")?;
                a.wait = Duration::from_secs_f64(v.max(0.0));
            }
            "-h" | "--help" => return Err(usage.into()),
            other => return Err(format!("unknown argument {other}\n{usage}")),
        }
    }
    // `--once` prints its snapshot as JSON; `--once --json` says so explicitly.
    if a.once {
        a.json = false;
    }
    Ok(a)
}

/// A run found on this machine.
struct Found {
    id: RunId,
    alive: bool,
    name: Option<String>,
}

fn supervisor_alive(cfg: &iceoryx2::config::Config) -> bool {
    list_nodes(cfg)
        .map(|n| {
            n.iter()
                .any(|n| n.name == wire::stage::SUPERVISOR_NODE && n.health == NodeHealth::Alive)
        })
        .unwrap_or(false)
}

/// The run info of a live run (delivered as history by the supervisor within a tick).
fn read_info(node: &iceoryx2::prelude::Node<Svc>, run: RunId, wait: Duration) -> Option<RunInfo> {
    let ch = open_info(node, run, OpenMode::OpenOnly).ok()?;
    let r = ch.reader(ReaderKind::Monitor).ok()?;
    let start = Instant::now();
    loop {
        if let Ok(Some(i)) = r.try_recv() {
            return Some(i);
        }
        if start.elapsed() >= wait {
            return None;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn discover() -> Vec<Found> {
    list_runs()
        .into_iter()
        .map(|id| {
            let alive = id.config().map(|c| supervisor_alive(&c)).unwrap_or(false);
            let name = if alive {
                id.config()
                    .ok()
                    .and_then(|c| create_node(&c, "monitor").ok())
                    .and_then(|n| read_info(&n, id, Duration::from_millis(500)))
                    .map(|i| RunInfo::read_text(&i.name))
            } else {
                None
            };
            Found { id, alive, name }
        })
        .collect()
}

fn describe(runs: &[Found]) -> String {
    if runs.is_empty() {
        return "  (none)".into();
    }
    runs.iter()
        .map(|r| {
            format!(
                "  {}  {}  {}",
                r.id.env_value(),
                if r.alive {
                    "running"
                } else {
                    "stale (no supervisor; files left by a crash)"
                },
                r.name.as_deref().unwrap_or("")
            )
        })
        .collect::<Vec<_>>()
        .join("\n")
}

fn select(want: Option<&str>) -> Result<RunId, String> {
    let runs = discover();
    let live: Vec<&Found> = runs.iter().filter(|r| r.alive).collect();
    let pick: Vec<&Found> = match want {
        None => live.clone(),
        Some(w) => live
            .iter()
            .copied()
            .filter(|r| {
                r.id.env_value().starts_with(&w.to_lowercase()) || r.name.as_deref() == Some(w)
            })
            .collect(),
    };
    match pick.as_slice() {
        [one] => Ok(one.id),
        [] => Err(match want {
            Some(w) => format!(
                "no running run matches {w:?}. Runs on this machine:\n{}",
                describe(&runs)
            ),
            None => format!(
                "no run found: no supervisor is running a pipeline on this machine.\nStart one with `supervisor run SCENARIO --out DIR`. Runs on this machine:\n{}",
                describe(&runs)
            ),
        }),
        _ => Err(format!(
            "several runs are running; pick one with --run ID (or a scenario name):\n{}",
            describe(&runs)
        )),
    }
}

/// Everything the monitor knows about the current tick.
struct View {
    run: RunId,
    info: Option<RunInfo>,
    last: Option<TickSummary>,
    rate: f64,
    rate_mark: Option<(Instant, u64)>,
    agents: Vec<[f64; 2]>,
    estimates: Vec<[f64; 2]>,
    targets: Vec<[f64; 2]>,
}

fn num(v: f64) -> Value {
    if v.is_finite() { json!(v) } else { Value::Null }
}

impl View {
    fn json(&self) -> Value {
        let Some(s) = &self.last else {
            return json!({ "run": self.run.env_value(), "tick": null });
        };
        let lat: serde_json::Map<String, Value> = StageId::ALL
            .iter()
            .map(|st| {
                (
                    st.name().to_string(),
                    json!(s.stage_latency_ns[*st as usize] as f64 / 1e3),
                )
            })
            .collect();
        let (name, steps, dt) = match &self.info {
            Some(i) => (json!(RunInfo::read_text(&i.name)), json!(i.steps), i.dt),
            None => (Value::Null, Value::Null, f64::NAN),
        };
        json!({
            "run": self.run.env_value(),
            "scenario": name,
            "tick": s.tick,
            "steps": steps,
            "t": num(s.tick as f64 * dt),
            "rate_hz": num(self.rate),
            "true_count": s.true_count,
            "estimated_count": s.extracted_count,
            "expected_count": num(s.expected_count),
            "components": s.components,
            "ospa": num(s.ospa),
            "cost": num(s.cost),
            "latency_us": lat,
            "round_trip_us": s.round_trip_ns as f64 / 1e3,
        })
    }

    fn on_summary(&mut self, s: TickSummary) {
        let now = Instant::now();
        match self.rate_mark {
            Some((t0, k0))
                if now.duration_since(t0) >= Duration::from_millis(500) && s.tick > k0 =>
            {
                self.rate = (s.tick - k0) as f64 / now.duration_since(t0).as_secs_f64();
                self.rate_mark = Some((now, s.tick));
            }
            None => self.rate_mark = Some((now, s.tick)),
            _ => {}
        }
        self.last = Some(s);
    }
}

struct Ports {
    summary: Receiver<TickSummary, ()>,
    info: Reader<RunInfo, ()>,
    truth: Reader<[AgentState], Header>,
    estimates: Reader<[AgentState], Header>,
    targets: Reader<[Measurement], Header>,
}

fn xy(v: &[f64], idx: &[usize]) -> [f64; 2] {
    [
        idx.first().map_or(0.0, |&i| v[i]),
        idx.get(1).map_or(0.0, |&i| v[i]),
    ]
}

impl Ports {
    fn open(node: &iceoryx2::prelude::Node<Svc>, run: RunId) -> Result<Self, WireError> {
        let m = ReaderKind::Monitor;
        Ok(Self {
            summary: open_summary(node, run, OpenMode::OpenOnly)?.receiver(m)?,
            info: open_info(node, run, OpenMode::OpenOnly)?.reader(m)?,
            truth: open_truth(node, run, OpenMode::OpenOnly)?.reader(m)?,
            estimates: open_estimates(node, run, OpenMode::OpenOnly)?.reader(m)?,
            targets: open_targets(node, run, OpenMode::OpenOnly)?.reader(m)?,
        })
    }

    /// Takes in everything pending; returns the summaries in arrival order.
    fn poll(&self, v: &mut View) -> Result<Vec<TickSummary>, WireError> {
        let run = v.run.0;
        if let Some(i) = self.info.try_recv()? {
            v.info = Some(i);
        }
        let mut out = Vec::new();
        while let Some(s) = self.summary.try_recv()? {
            check_stamp(
                self.summary.name(),
                s.schema,
                s.run_id,
                s.tick,
                &Expect::any_tick(run),
            )?;
            out.push(s);
        }
        let idx: Vec<usize> = match &v.info {
            Some(i) => i.position_indices[..(i.positions as usize).min(4)]
                .iter()
                .map(|&p| p as usize)
                .collect(),
            None => vec![0, 1],
        };
        let any = Expect::any_tick(run);
        if let Some(s) = self.truth.latest(&any)? {
            v.agents = s.payload().iter().map(|a| xy(&a.x, &idx)).collect();
        }
        if let Some(s) = self.estimates.latest(&any)? {
            v.estimates = s.payload().iter().map(|a| xy(&a.x, &idx)).collect();
        }
        if let Some(s) = self.targets.latest(&any)? {
            v.targets = s
                .payload()
                .iter()
                .map(|m| [m.z[0], if s.user_header().dim > 1 { m.z[1] } else { 0.0 }])
                .collect();
        }
        Ok(out)
    }
}

/// Why the watch loop ended.
enum End {
    Finished,
    Quit,
}

fn run_monitor(a: &Args) -> Result<(), String> {
    init_iceoryx_log(iceoryx2::prelude::LogLevel::Error);
    let run = select(a.run.as_deref())?;
    let cfg = run.config().map_err(|e| e.to_string())?;
    let node = create_node(&cfg, "monitor").map_err(|e| e.to_string())?;
    let ports = Ports::open(&node, run).map_err(|e| format!("run {}: {e}", run.env_value()))?;
    let mut view = View {
        run,
        info: None,
        last: None,
        rate: f64::NAN,
        rate_mark: None,
        agents: vec![],
        estimates: vec![],
        targets: vec![],
    };
    let waiter = Waiter::new().map_err(|e| e.to_string())?;
    let wake = waiter
        .attach(ports.summary.listener(), ports.summary.name())
        .map_err(|e| e.to_string())?;
    let result = if a.once {
        let start = Instant::now();
        loop {
            let got = ports.poll(&mut view).map_err(|e| e.to_string())?;
            if let Some(s) = got.last() {
                view.on_summary(*s);
            }
            // The run info arrives with (or just after) the first summary.
            if view.last.is_some() && (view.info.is_some() || start.elapsed() > a.wait) {
                println!("{}", view.json());
                break Ok(End::Finished);
            }
            if start.elapsed() > a.wait {
                break Err(format!(
                    "run {}: no tick summary within {:?} (is the run still starting?)",
                    run.env_value(),
                    a.wait
                ));
            }
            if !supervisor_alive(&cfg) {
                break Err(format!(
                    "run {} ended before a tick arrived",
                    run.env_value()
                ));
            }
            let _ = wake
                .wait(Duration::from_millis(100))
                .map_err(|e| e.to_string())?;
        }
    } else if a.json {
        let mut out = std::io::stdout().lock();
        let mut last_check = Instant::now();
        loop {
            for s in ports.poll(&mut view).map_err(|e| e.to_string())? {
                if view.last.is_some_and(|l| l.tick == s.tick) {
                    continue;
                }
                view.on_summary(s);
                if writeln!(out, "{}", view.json())
                    .and_then(|_| out.flush())
                    .is_err()
                {
                    return Ok(()); // stdout closed (| head): done
                }
            }
            if let (Some(s), Some(i)) = (&view.last, &view.info)
                && s.tick >= i.steps
            {
                break Ok(End::Finished);
            }
            if last_check.elapsed() > Duration::from_millis(300) {
                last_check = Instant::now();
                if !supervisor_alive(&cfg) {
                    break Ok(End::Finished);
                }
            }
            match wake
                .wait(Duration::from_millis(200))
                .map_err(|e| e.to_string())?
            {
                Wake::Interrupted | Wake::Terminated => break Ok(End::Quit),
                _ => {}
            }
        }
    } else {
        tui::run(&ports, &mut view, &cfg)
    };
    drop(wake);
    drop(waiter);
    drop(ports);
    drop(node);
    // The last process out removes the run's files (remove_run refuses while a node lives).
    if !supervisor_alive(&cfg) {
        let _ = remove_run(&cfg);
    }
    result.map(|_| ())
}

mod tui {
    use super::*;
    use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind};
    use ratatui::layout::{Constraint, Layout};
    use ratatui::style::{Color, Style};
    use ratatui::symbols::Marker;
    use ratatui::text::Line;
    use ratatui::widgets::{Axis, Block, Chart, Dataset, GraphType, Paragraph};

    pub fn run(
        ports: &Ports,
        view: &mut View,
        cfg: &iceoryx2::config::Config,
    ) -> Result<End, String> {
        let mut term = ratatui::init();
        let r = (|| -> Result<End, String> {
            let mut last_check = Instant::now();
            let mut finished = false;
            loop {
                for s in ports.poll(view).map_err(|e| e.to_string())? {
                    view.on_summary(s);
                }
                if last_check.elapsed() > Duration::from_millis(500) {
                    last_check = Instant::now();
                    finished = !supervisor_alive(cfg);
                }
                term.draw(|f| draw(f, view, finished))
                    .map_err(|e| e.to_string())?;
                if event::poll(Duration::from_millis(100)).map_err(|e| e.to_string())?
                    && let Event::Key(k) = event::read().map_err(|e| e.to_string())?
                    && k.kind == KeyEventKind::Press
                    && matches!(k.code, KeyCode::Char('q') | KeyCode::Esc)
                {
                    return Ok(End::Quit);
                }
            }
        })();
        ratatui::restore();
        r
    }

    fn bounds(sets: &[&[[f64; 2]]], axis: usize) -> [f64; 2] {
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for s in sets {
            for p in s.iter() {
                if p[axis].is_finite() {
                    lo = lo.min(p[axis]);
                    hi = hi.max(p[axis]);
                }
            }
        }
        if !lo.is_finite() {
            return [-1.0, 1.0];
        }
        let pad = ((hi - lo) * 0.1).max(0.1);
        [lo - pad, hi + pad]
    }

    fn draw(f: &mut ratatui::Frame, v: &View, finished: bool) {
        let [head, body] =
            Layout::vertical([Constraint::Length(9), Constraint::Min(5)]).areas(f.area());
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
            "run {}  scenario {name}{}   (q quits)",
            v.run.env_value(),
            if finished { "  [finished]" } else { "" }
        ))];
        match &v.last {
            None => lines.push(Line::from("waiting for the first tick ...")),
            Some(s) => {
                lines.push(Line::from(format!(
                    "tick {}/{steps}   rate {:.1} ticks/s",
                    s.tick, v.rate
                )));
                lines.push(Line::from(format!(
                    "agents: true {}  estimated {}  expected {:.2}  components {}",
                    s.true_count, s.extracted_count, s.expected_count, s.components
                )));
                lines.push(Line::from(format!(
                    "OSPA {}   cost {}",
                    fmt(s.ospa),
                    fmt(s.cost)
                )));
                lines.push(Line::from(format!(
                    "latency us: plant {:.1}  sensor {:.1}  filter {:.1}  controller {:.1}   round trip {:.1}",
                    us(s.stage_latency_ns[0]),
                    us(s.stage_latency_ns[1]),
                    us(s.stage_latency_ns[2]),
                    us(s.stage_latency_ns[3]),
                    us(s.round_trip_ns)
                )));
                lines.push(Line::from(
                    "scatter: agents (green o), estimates (red x), targets (blue +)",
                ));
            }
        }
        f.render_widget(
            Paragraph::new(lines).block(Block::bordered().title("rfs-swarm monitor")),
            head,
        );
        let sets: [&[[f64; 2]]; 3] = [&v.agents, &v.estimates, &v.targets];
        let (xb, yb) = (bounds(&sets, 0), bounds(&sets, 1));
        let data: Vec<Vec<(f64, f64)>> = sets
            .iter()
            .map(|s| s.iter().map(|p| (p[0], p[1])).collect())
            .collect();
        let ds = vec![
            Dataset::default()
                .name("targets")
                .marker(Marker::Braille)
                .graph_type(GraphType::Scatter)
                .style(Style::default().fg(Color::Blue))
                .data(&data[2]),
            Dataset::default()
                .name("agents")
                .marker(Marker::Dot)
                .graph_type(GraphType::Scatter)
                .style(Style::default().fg(Color::Green))
                .data(&data[0]),
            Dataset::default()
                .name("estimates")
                .marker(Marker::Block)
                .graph_type(GraphType::Scatter)
                .style(Style::default().fg(Color::Red))
                .data(&data[1]),
        ];
        let lab = |b: [f64; 2]| {
            vec![
                Line::from(format!("{:.2}", b[0])),
                Line::from(format!("{:.2}", b[1])),
            ]
        };
        let chart = Chart::new(ds)
            .block(Block::bordered().title("positions"))
            .x_axis(Axis::default().bounds(xb).labels(lab(xb)))
            .y_axis(Axis::default().bounds(yb).labels(lab(yb)));
        f.render_widget(chart, body);
    }
}

fn main() -> ExitCode {
    let a = match parse() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("{e}");
            return ExitCode::from(2);
        }
    };
    match run_monitor(&a) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("monitor: {e}");
            ExitCode::FAILURE
        }
    }
}
