//! `monitor`: a read-only view of a running pipeline.
//!
//! ```text
//! monitor [--run NAME] [--once | --json] [--wait SECS]
//! monitor --iox2-config [RUN] [--iox2-dir DIR | --print]
//! ```
//! - no flag: live terminal view (ratatui): tick and rate, true vs estimated count, OSPA, cost,
//!   per-stage latency, a scatter of targets, estimates and agents. `q` or Esc quits, `r` refits
//!   the scatter. Without a terminal it stops at once with an error pointing to `--json`.
//! - `--json`: one JSON line per tick on stdout, until the run ends.
//! - `--once` (or `--once --json`): one JSON snapshot of the current tick, then exit.
//! - `--iox2-config`: writes the run's iceoryx2 config where iceoryx2's own `iox2` tool finds it
//!   and prints the `iox2` command lines (see [`iox2`]).
//!
//! Runs are found from the iceoryx2 service directory (`wire::list_runs`); `--run` takes a run id
//! (or a unique prefix of it) or a scenario name. The monitor opens the run's services read-only
//! (`OpenOnly`, never creating a ghost run), subscribes with history 1 (it gets the last tick at
//! once) and holds no port the supervisor waits for: safe-overflow buffers drop the oldest sample
//! when a monitor lags, so it never slows the loop. Several monitors may watch one run. When the
//! run ends (its supervisor node is gone) the monitor lets go of it (the live view keeps showing
//! the last tick); the last process out removes the run's shared memory.

mod iox2;
mod scatter;
mod tui;

use std::io::{IsTerminal, Write};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::Parser;
use serde_json::{Value, json};
use wire::*;

use anyhow::{Result, anyhow};

/// Read-only view of a running rfs-swarm pipeline: live terminal view, JSON lines or one
/// snapshot. Any number of monitors may watch a run; none slows it.
#[derive(Parser, Debug)]
#[command(name = "monitor", version, after_help = AFTER_HELP)]
struct Cli {
    /// The run to watch: its id (or a unique prefix of it) or its scenario name. Default: the
    /// only running run.
    #[arg(long, value_name = "NAME")]
    run: Option<String>,

    /// Print one JSON snapshot of the current tick, then exit (JSON with or without --json).
    #[arg(long)]
    once: bool,

    /// Print one JSON line per tick on stdout until the run ends.
    #[arg(long)]
    json: bool,

    /// How long --once waits for a tick summary, seconds.
    #[arg(long, value_name = "SECS", default_value = "10", value_parser = parse_secs)]
    wait: Duration,

    /// Write the iceoryx2 config of a run (by default the one --run names, or the only running
    /// one; a full 16-digit id also works for a run that is not running) for iceoryx2's own
    /// `iox2` tool, and print the `iox2` command lines to use.
    #[arg(long, value_name = "RUN", num_args = 0..=1, conflicts_with_all = ["once", "json"])]
    iox2_config: Option<Option<String>>,

    /// With --iox2-config: the directory to run `iox2` from; the config goes to
    /// DIR/config/iceoryx2.toml. Default: <tmp>/rfs-<run id>-iox2.
    #[arg(long, value_name = "DIR", requires = "iox2_config")]
    iox2_dir: Option<PathBuf>,

    /// With --iox2-config: print the config (TOML) on stdout instead of writing it.
    #[arg(long, requires = "iox2_config", conflicts_with = "iox2_dir")]
    print: bool,
}

const AFTER_HELP: &str = "\
Without --once or --json the monitor shows the live view, which needs a terminal.
Scatter: + targets (blue), x estimates (red), \u{2022} agents (green), drawn in that order (a later one
hides an earlier one in the same cell); equal metres across and up; the axes grow, never shrink (r refits).

Examples:
  monitor                                   live view of the only running run
  monitor --once --json                     one snapshot for scripts
  monitor --json --run cw77_imperfect       one JSON line per tick
  monitor --iox2-config                     config and command lines for iceoryx2's iox2 tool";

fn parse_secs(s: &str) -> Result<Duration, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("{s:?} is not a number of seconds"))?;
    if v < 0.0 {
        return Err(format!("{s:?}: seconds cannot be negative"));
    }
    Duration::try_from_secs_f64(v).map_err(|_| format!("{s:?} is not a usable number of seconds"))
}

/// What the monitor was asked to do.
#[derive(Debug, PartialEq)]
enum Mode {
    Live,
    Json,
    Once,
    Iox2 {
        run: Option<String>,
        dir: Option<PathBuf>,
        print: bool,
    },
}

impl Cli {
    fn mode(&self) -> Mode {
        if let Some(r) = &self.iox2_config {
            Mode::Iox2 {
                run: r.clone().or_else(|| self.run.clone()),
                dir: self.iox2_dir.clone(),
                print: self.print,
            }
        } else if self.once {
            // `--once` prints its snapshot as JSON; `--once --json` says so explicitly.
            Mode::Once
        } else if self.json {
            Mode::Json
        } else {
            Mode::Live
        }
    }
}

/// The live view draws on stdout and reads keys from stdin or, when stdin is redirected, from
/// the controlling terminal (as crossterm does).
fn check_terminal() -> Result<()> {
    let keys = std::io::stdin().is_terminal() || std::fs::File::open("/dev/tty").is_ok();
    if std::io::stdout().is_terminal() && keys {
        Ok(())
    } else {
        Err(anyhow!(
            "the live view needs a terminal; use --json (one line per tick) or --once --json"
        ))
    }
}

/// A run found on this machine.
struct Found {
    id: RunId,
    alive: bool,
    name: Option<String>,
}

/// True when the run's supervisor is alive (a node list that cannot be read: not alive).
pub(crate) fn supervisor_alive(cfg: &wire::iox::Config) -> bool {
    wire::supervisor_alive(cfg).unwrap_or(false)
}

/// The run info of a live run (delivered as history by the supervisor within a tick).
fn read_info(node: &wire::iox::Node, run: RunId, wait: Duration) -> Option<RunInfo> {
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
                    .and_then(|c| create_node(&c, wire::MONITOR_NODE).ok())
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

fn select(want: Option<&str>) -> Result<RunId> {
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
        [] => Err(anyhow!(match want {
            Some(w) => format!(
                "no running run matches {w:?}. Runs on this machine:\n{}",
                describe(&runs)
            ),
            None => format!(
                "no run found: no supervisor is running a pipeline on this machine.\nStart one with `supervisor run SCENARIO --out DIR`. Runs on this machine:\n{}",
                describe(&runs)
            ),
        })),
        _ => Err(anyhow!(
            "several runs are running; pick one with --run ID (or a scenario name):\n{}",
            describe(&runs)
        )),
    }
}

/// Everything the monitor knows about the current tick.
pub(crate) struct View {
    run: RunId,
    info: Option<RunInfo>,
    last: Option<TickSummary>,
    rate: f64,
    rate_mark: Option<(Instant, u64)>,
    /// Whether positions are read at all (only the live view draws them).
    scatter: bool,
    agents: Vec<[f64; 2]>,
    estimates: Vec<[f64; 2]>,
    targets: Vec<[f64; 2]>,
}

fn num(v: f64) -> Value {
    if v.is_finite() { json!(v) } else { Value::Null }
}

impl View {
    fn new(run: RunId, scatter: bool) -> Self {
        Self {
            run,
            info: None,
            last: None,
            rate: f64::NAN,
            rate_mark: None,
            scatter,
            agents: vec![],
            estimates: vec![],
            targets: vec![],
        }
    }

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
            "min_separation": num(s.min_separation),
            "min_separation_between": num(s.min_separation_between),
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

pub(crate) struct MonitorPorts {
    summary: Receiver<TickSummary, ()>,
    info: Reader<RunInfo, ()>,
    truth: Reader<[AgentState], Header>,
    estimates: Reader<[AgentState], Header>,
    targets: Reader<[Measurement], Header>,
}

/// The plotted coordinates of a state: the first two position indices (0 for a missing one,
/// NaN for an index beyond the state, which the plot skips).
fn xy(v: &[f64], idx: &[usize]) -> [f64; 2] {
    let at = |k: usize| {
        idx.get(k)
            .map_or(0.0, |&i| v.get(i).copied().unwrap_or(f64::NAN))
    };
    [at(0), at(1)]
}

impl MonitorPorts {
    fn open(node: &wire::iox::Node, run: RunId) -> Result<Self, WireError> {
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
    pub(crate) fn poll(&self, v: &mut View) -> Result<Vec<TickSummary>, WireError> {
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
        if !v.scatter {
            return Ok(out);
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
            v.agents = s
                .payload()
                .iter()
                .filter(|a| a.alive != 0)
                .map(|a| xy(&a.x, &idx))
                .collect();
        }
        if let Some(s) = self.estimates.latest(&any)? {
            v.estimates = s.payload().iter().map(|a| xy(&a.x, &idx)).collect();
        }
        if let Some(s) = self.targets.latest(&any)? {
            let dim = s.user_header().dim;
            v.targets = s
                .payload()
                .iter()
                .map(|m| [m.z[0], if dim > 1 { m.z[1] } else { 0.0 }])
                .collect();
        }
        Ok(out)
    }
}

/// Why the watch loop ended.
pub(crate) enum End {
    Finished,
    Quit,
}

/// This monitor's hold on a run: its ports, then its node (fields drop in this order).
pub(crate) struct RunHold {
    pub(crate) ports: MonitorPorts,
    #[allow(dead_code)] // held, never read: the ports live on it
    pub(crate) node: wire::iox::Node,
}

/// `--once`: one JSON snapshot of the current tick.
fn watch_once(
    ports: &MonitorPorts,
    view: &mut View,
    cfg: &wire::iox::Config,
    wait: Duration,
) -> Result<End> {
    let waiter = Waiter::new()?;
    let wake = waiter.attach(ports.summary.listener(), ports.summary.name())?;
    let run = view.run;
    let start = Instant::now();
    loop {
        let got = ports.poll(view)?;
        if let Some(s) = got.last() {
            view.on_summary(*s);
        }
        // The run info arrives with (or just after) the first summary.
        if view.last.is_some() && (view.info.is_some() || start.elapsed() > wait) {
            println!("{}", view.json());
            return Ok(End::Finished);
        }
        if start.elapsed() > wait {
            return Err(anyhow!(
                "run {}: no tick summary within {wait:?} (is the run still starting?)",
                run.env_value()
            ));
        }
        if !supervisor_alive(cfg) {
            return Err(anyhow!(
                "run {} ended before a tick arrived",
                run.env_value()
            ));
        }
        if let Wake::Interrupted | Wake::Terminated = wake.wait(Duration::from_millis(100))? {
            return Err(anyhow!(
                "run {}: interrupted before a tick arrived",
                run.env_value()
            ));
        }
    }
}

/// `--json`: one JSON line per tick until the run ends.
fn watch_json(ports: &MonitorPorts, view: &mut View, cfg: &wire::iox::Config) -> Result<End> {
    let waiter = Waiter::new()?;
    let wake = waiter.attach(ports.summary.listener(), ports.summary.name())?;
    let mut out = std::io::stdout().lock();
    let mut last_check = Instant::now();
    loop {
        for s in ports.poll(view)? {
            if view.last.is_some_and(|l| l.tick == s.tick) {
                continue;
            }
            view.on_summary(s);
            if writeln!(out, "{}", view.json())
                .and_then(|_| out.flush())
                .is_err()
            {
                return Ok(End::Quit); // stdout closed (| head): done
            }
        }
        if let (Some(s), Some(i)) = (&view.last, &view.info)
            && s.tick >= i.steps
        {
            return Ok(End::Finished);
        }
        if last_check.elapsed() > Duration::from_millis(300) {
            last_check = Instant::now();
            if !supervisor_alive(cfg) {
                return Ok(End::Finished);
            }
        }
        match wake.wait(Duration::from_millis(200))? {
            Wake::Interrupted | Wake::Terminated => return Ok(End::Quit),
            _ => {}
        }
    }
}

fn run_monitor(mode: &Mode, want: Option<&str>, wait: Duration) -> Result<()> {
    // Before looking for runs: without a terminal the live view cannot start at all.
    if *mode == Mode::Live {
        check_terminal()?;
    }
    wire::iceoryx_logs_to_tracing();
    let run = select(want)?;
    let cfg = run.config()?;
    let node = create_node(&cfg, wire::MONITOR_NODE)?;
    let ports = MonitorPorts::open(&node, run)
        .map_err(|e| anyhow::anyhow!("run {}: {e}", run.env_value()))?;
    let attached = RunHold { ports, node };
    let mut view = View::new(run, *mode == Mode::Live);
    let result = match mode {
        Mode::Once => watch_once(&attached.ports, &mut view, &cfg, wait),
        Mode::Json => watch_json(&attached.ports, &mut view, &cfg),
        // Takes the ports and node: lets go of the run as soon as it ends.
        _ => tui::run(attached, &mut view, &cfg),
    };
    // Every port and node of this process is gone here. The last process out removes the
    // run's files (remove_run refuses while a node of the run lives).
    if !supervisor_alive(&cfg) {
        let _ = remove_run(&cfg);
    }
    result.map(|_| ())
}

/// `--iox2-config`: the run named by its full id (running or not), else a running run.
fn run_iox2(want: Option<&str>, dir: Option<&std::path::Path>, print: bool) -> Result<()> {
    wire::iceoryx_logs_to_tracing();
    let run = match want {
        Some(w) if w.len() == 16 && w.chars().all(|c| c.is_ascii_hexdigit()) => RunId::parse(w)?,
        w => select(w)?,
    };
    let dir = dir.map_or_else(|| iox2::default_dir(run), |d| d.to_path_buf());
    if print {
        print!("{}", iox2::toml_of(run)?);
        eprintln!(
            "Save it as {} and run iox2 from that directory.\n{}",
            iox2::file_in(&dir).display(),
            iox2::usage(&dir)
        );
    } else {
        let file = iox2::write(run, &dir)?;
        println!(
            "wrote {}: the iceoryx2 config of run {} (prefix {})\n{}",
            file.display(),
            run.env_value(),
            run.prefix(),
            iox2::usage(&dir)
        );
    }
    Ok(())
}

fn main() -> ExitCode {
    // clap prints help/version (exit 0) and usage errors (exit 2) itself.
    let cli = Cli::parse();
    let r = match cli.mode() {
        Mode::Iox2 { run, dir, print } => run_iox2(run.as_deref(), dir.as_deref(), print),
        mode => run_monitor(&mode, cli.run.as_deref(), cli.wait),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("monitor: {e}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    fn cli(args: &[&str]) -> Result<Cli, clap::Error> {
        Cli::try_parse_from(std::iter::once("monitor").chain(args.iter().copied()))
    }

    #[test]
    fn the_command_line_is_well_formed() {
        Cli::command().debug_assert();
    }

    #[test]
    fn flags_keep_their_meaning() {
        let c = cli(&[]).unwrap();
        assert_eq!(c.mode(), Mode::Live);
        assert_eq!(c.wait, Duration::from_secs(10));
        assert_eq!(cli(&["--json"]).unwrap().mode(), Mode::Json);
        assert_eq!(cli(&["--once"]).unwrap().mode(), Mode::Once);
        assert_eq!(cli(&["--once", "--json"]).unwrap().mode(), Mode::Once);
        let c = cli(&["--json", "--run", "cw77", "--wait", "2.5"]).unwrap();
        assert_eq!(c.run.as_deref(), Some("cw77"));
        assert_eq!(c.wait, Duration::from_millis(2500));
        for bad in [
            &["--wait", "-1"][..],
            &["--wait", "x"],
            &["--wait", "inf"],
            &["--wait"],
            &["--run"],
            &["--bogus"],
            &["--print"],
            &["--iox2-dir", "/tmp"],
            &["--iox2-config", "--json"],
        ] {
            assert!(cli(bad).is_err(), "{bad:?} is refused");
        }
    }

    #[test]
    fn iox2_config_takes_an_optional_run() {
        let m = cli(&["--iox2-config"]).unwrap().mode();
        assert_eq!(
            m,
            Mode::Iox2 {
                run: None,
                dir: None,
                print: false
            }
        );
        let m = cli(&["--iox2-config", "--run", "cw77"]).unwrap().mode();
        assert!(matches!(m, Mode::Iox2 { run: Some(r), .. } if r == "cw77"));
        let m = cli(&["--iox2-config", "abc", "--iox2-dir", "/x"])
            .unwrap()
            .mode();
        assert_eq!(
            m,
            Mode::Iox2 {
                run: Some("abc".into()),
                dir: Some("/x".into()),
                print: false
            }
        );
        let m = cli(&["--iox2-config", "--print"]).unwrap().mode();
        assert!(matches!(m, Mode::Iox2 { print: true, .. }));
    }

    #[test]
    fn help_names_every_flag() {
        let h = Cli::command().render_help().to_string();
        for f in [
            "--run",
            "--once",
            "--json",
            "--wait",
            "--iox2-config",
            "--iox2-dir",
            "--print",
            "--version",
        ] {
            assert!(h.contains(f), "{f} in\n{h}");
        }
    }

    #[test]
    fn xy_never_indexes_out_of_the_state() {
        let x = [1.0, 2.0, 3.0];
        assert_eq!(xy(&x, &[0, 2]), [1.0, 3.0]);
        assert_eq!(xy(&x, &[1]), [2.0, 0.0]);
        let p = xy(&x, &[0, 7]);
        assert_eq!(p[0], 1.0);
        assert!(p[1].is_nan());
    }
}
