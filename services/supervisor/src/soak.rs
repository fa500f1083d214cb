//! `supervisor soak SCENARIO --out DIR`: the scenario's loop run over and over (laps), each lap a
//! real `supervisor run` pipeline, optionally with a random stage SIGKILLed every `--kill-every`,
//! while throughput, restarts, the resident memory of every process, the soak's files in /dev/shm
//! and open file descriptors are sampled. Every lap's digest must equal lap 1's; at the end every
//! series gets a verdict, flat or growing.
//!
//! # DIR
//! | file | content |
//! |---|---|
//! | `soak.csv` | one row per sample, columns [`COLUMNS`] (empty cell: no such process at the time) |
//! | `laps.csv` | one row per finished lap: lap, run id, start, wall time, ticks, ticks/s, kills, restarts, digest, match, and the lap's peak of every measured column |
//! | `soak.json` | laps, ticks, kills, restarts, lap 1's digest, mismatching laps, verdicts, problems |
//! | `laps/1/` | lap 1's run directory (the reference); `laps/N/` of a lap whose digest differs; `laps/current/` the last lap |
//! | `figures/` | `rss`, `rate`, `shm_fds` (PNG and SVG) |
//!
//! # Verdict
//! Within a lap the values swing as its processes start and stop, so every lap's peaks are
//! measured (every 100 ms) and kept in laps.csv. With at least [`MIN_LAPS`] laps a series is
//! growing if the median of the peaks of the last quarter of the laps exceeds that of the first
//! quarter by more than a tolerance: 10 % plus a small margin for what outlives a lap (the soak's
//! own memory and descriptors, /dev/shm, the supervisor's descriptors), 25 % plus 4 MiB for the
//! memory of the lap's processes, whose peaks move with the load ([`SERIES`]). A soak of one lap is
//! judged on its samples instead (90th percentiles of the first and last quarter of the time),
//! unless a second lap started (a soak stopped during it); two to seven laps are "too short". Throughput (`ticks_per_s`, medians) is judged the other way
//! round, flat or falling, and reported only: the machine's load moves it. A least-squares slope
//! (per lap, or per hour for one lap) is reported beside every verdict.
//!
//! The lap's supervisor keeps per-tick history for its summary, so within one lap its memory grows
//! by design: laps of the scenario's length show leaks across laps; one very long lap
//! (`--set steps=...`) shows that growth as well.

use std::collections::VecDeque;
use std::io::{BufRead, Write};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use plotters::coord::Shift;
use plotters::prelude::*;
use rfs::scenario::Scenario;
use serde_json::json;
use wire::StageId;

/// `supervisor soak` options.
#[derive(clap::Args, Debug)]
pub struct SoakArgs {
    /// Scenario TOML file (see config/README.md).
    pub scenario: PathBuf,
    /// Soak directory to write (replaced if it holds a previous soak).
    #[arg(long)]
    pub out: PathBuf,
    /// How long to start new laps, e.g. 90s, 10m, 24h, 1h30m (the lap under way then finishes).
    #[arg(long, value_name = "DURATION", default_value = "24h", value_parser = parse_duration)]
    pub duration: Duration,
    /// SIGKILL a random stage this often, e.g. 10m, from lap 2 on (the lap's supervisor restarts
    /// it and redoes the tick; the digest must not change).
    #[arg(long, value_name = "DURATION", value_parser = parse_positive_duration)]
    pub kill_every: Option<Duration>,
    /// How --kill-every kills: `anytime`, from outside at the exact time, also a stage that is
    /// starting, restoring or shutting down (what the OOM killer and users do); `tick`, by the
    /// lap's supervisor at the tick it is expected to be at then.
    #[arg(long, value_enum, default_value_t = KillMode::Anytime)]
    pub kill_mode: KillMode,
    /// The default now (`--kill-mode anytime`); still accepted.
    #[arg(long, hide = true)]
    pub kill_anytime: bool,
    /// A lap whose tick does not advance for this long is stopped and reported stuck, with the
    /// kills and restarts meanwhile. Also what the lap under way at the end of --duration gets
    /// (or twice the longest lap, if longer) before it is stopped.
    #[arg(long, value_name = "DURATION", default_value = "60s", value_parser = parse_stuck_after)]
    pub stuck_after: Duration,
    /// Sample rate, memory, /dev/shm and file descriptors this often.
    #[arg(long, value_name = "DURATION", default_value = "1s", value_parser = parse_positive_duration)]
    pub sample_every: Duration,
    /// Seed of the choice of the stage to kill.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Override a scenario value in every lap (repeatable), e.g. --set steps=200.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

/// How `--kill-every` kills.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum KillMode {
    /// From outside, at the exact time.
    Anytime,
    /// By the lap's supervisor, at a tick.
    Tick,
}

/// Parses a duration such as `250ms`, `90s`, `10m`, `24h`, `2d` or `1h30m`.
pub fn parse_duration(s: &str) -> Result<Duration, String> {
    const HINT: &str = "use ms, s, m, h or d, e.g. 90s, 10m, 24h, 1h30m";
    let mut rest = s.trim();
    if rest.is_empty() {
        return Err(format!("empty duration ({HINT})"));
    }
    let mut total = 0.0;
    while !rest.is_empty() {
        let n = rest
            .find(|c: char| !(c.is_ascii_digit() || c == '.'))
            .unwrap_or(rest.len());
        if n == 0 {
            return Err(format!("expected a number at {rest:?} in {s:?} ({HINT})"));
        }
        let num: f64 = rest[..n]
            .parse()
            .map_err(|_| format!("{:?} in {s:?} is not a number ({HINT})", &rest[..n]))?;
        rest = rest[n..].trim_start();
        let u = rest
            .find(|c: char| !c.is_ascii_alphabetic())
            .unwrap_or(rest.len());
        let scale = match &rest[..u] {
            "ms" => 1e-3,
            "s" | "sec" | "secs" | "second" | "seconds" => 1.0,
            "m" | "min" | "mins" | "minute" | "minutes" => 60.0,
            "h" | "hr" | "hrs" | "hour" | "hours" => 3600.0,
            "d" | "day" | "days" => 86400.0,
            "" => return Err(format!("{num} in {s:?} has no unit ({HINT})")),
            other => return Err(format!("unknown unit {other:?} in {s:?} ({HINT})")),
        };
        total += num * scale;
        rest = rest[u..].trim_start();
    }
    // Up to about 30 years: far beyond any soak, and safe for Duration.
    if !(total.is_finite() && total <= 1e9) {
        return Err(format!("{s:?} is too long"));
    }
    Ok(Duration::from_secs_f64(total))
}

/// A lap reports its tick every 2 s: --stuck-after must leave room for a few reports.
const MIN_STUCK_AFTER: Duration = Duration::from_secs(5);

/// [`parse_duration`], at least [`MIN_STUCK_AFTER`].
fn parse_stuck_after(s: &str) -> Result<Duration, String> {
    let d = parse_duration(s)?;
    if d < MIN_STUCK_AFTER {
        return Err(format!(
            "{s:?} is too short: a lap reports its tick every 2 s, so at least {}s",
            MIN_STUCK_AFTER.as_secs()
        ));
    }
    Ok(d)
}

/// [`parse_duration`], refusing zero.
fn parse_positive_duration(s: &str) -> Result<Duration, String> {
    let d = parse_duration(s)?;
    if d.is_zero() {
        return Err(format!("{s:?} must be longer than zero"));
    }
    Ok(d)
}

/// `d` for people: `250ms`, `8s`, `1h30m`.
fn human(d: Duration) -> String {
    let ms = d.as_millis();
    if ms < 1000 {
        return format!("{ms}ms");
    }
    let s = d.as_secs();
    let (h, m, s) = (s / 3600, s / 60 % 60, s % 60);
    let mut out = String::new();
    if h > 0 {
        out += &format!("{h}h");
    }
    if m > 0 {
        out += &format!("{m}m");
    }
    if s > 0 || out.is_empty() {
        out += &format!("{s}s");
    }
    out
}

/// Columns of soak.csv.
pub const COLUMNS: [&str; 17] = [
    "t_s",
    "lap",
    "ticks",
    "ticks_per_s",
    "kills",
    "restarts",
    "rss_kb_soak",
    "rss_kb_supervisor",
    "rss_kb_plant",
    "rss_kb_sensor",
    "rss_kb_filter",
    "rss_kb_controller",
    "fds_soak",
    "fds_supervisor",
    "fds_stages",
    "shm_files",
    "shm_bytes",
];

/// The measured columns of soak.csv (COLUMNS[6..]); laps.csv holds their peaks per lap.
const MEASURED: usize = 11;

/// How often a lap's peaks are measured (more often if --sample-every is shorter).
const PEAK_EVERY: Duration = Duration::from_millis(100);

/// Judged series: (column, relative tolerance, absolute margin, more is bad). Every lap starts
/// fresh processes, so their memory cannot leak from lap to lap; their peaks also move with the
/// load (a starved recording thread holds more ticks): a wide band. What outlives a lap (the soak
/// itself, files in /dev/shm, descriptors) is held to 10 %.
const SERIES: [(&str, f64, f64, bool); 12] = [
    ("rss_kb_soak", 0.10, 2048.0, true),
    ("rss_kb_supervisor", 0.25, 4096.0, true),
    ("rss_kb_plant", 0.25, 4096.0, true),
    ("rss_kb_sensor", 0.25, 4096.0, true),
    ("rss_kb_filter", 0.25, 4096.0, true),
    ("rss_kb_controller", 0.25, 4096.0, true),
    ("fds_soak", 0.10, 2.0, true),
    ("fds_supervisor", 0.10, 4.0, true),
    ("fds_stages", 0.10, 4.0, true),
    ("shm_files", 0.10, 2.0, true),
    ("shm_bytes", 0.10, 1048576.0, true),
    ("ticks_per_s", 0.10, 0.0, false),
];

/// Laps needed to judge by lap (two in each quarter); one lap is judged by its samples.
const MIN_LAPS: u64 = 8;

/// The window ticks_per_s is measured over (at least one sample interval).
const RATE_WINDOW: Duration = Duration::from_secs(10);

/// Files of DIR a soak writes (a directory holding only these, with soak.csv or soak.json, is
/// replaced).
const OWN_FILES: [&str; 5] = ["soak.csv", "soak.json", "laps.csv", "laps", "figures"];

/// Runs the soak; an error if a lap failed, a digest differs, a resource grew or files were left.
pub fn run(a: SoakArgs) -> Result<()> {
    // Bad scenarios and overrides fail here, before anything starts.
    let s = Scenario::load(&a.scenario, &a.set)?;
    prepare_out(&a.out)?;
    let laps_dir = a.out.join("laps");
    std::fs::create_dir_all(&laps_dir)
        .with_context(|| format!("creating {}", laps_dir.display()))?;
    rfs::run::writer::check_run_output(&s, &laps_dir.join("current"))?;
    wire::signals::install();
    // This very executable, even if its file is replaced during the soak (a rebuild): every lap
    // runs the binary the soak started with.
    let exe = PathBuf::from("/proc/self/exe");
    // Lap n runs as run id `tag | n`: the soak's files (and leftovers) share the prefix rfs_<tag>.
    let tag = wire::RunId::unique().0 & 0xffff_ffff_0000_0000;
    let mut soak = Soak::new(&a, s.name.clone(), s.spec.steps as u64, exe, tag)?;
    tracing::info!(
        "soaking {} for {} into {} (laps of {} ticks{}, a sample every {})",
        s.name,
        human(a.duration),
        a.out.display(),
        s.spec.steps + 1,
        a.kill_every
            .map(|k| format!(", a stage killed every {}", human(k)))
            .unwrap_or_default(),
        human(a.sample_every)
    );
    let ended = loop {
        if let Some(sig) = wire::signals::stop_signal() {
            break sig.name().to_string();
        }
        if soak.laps > 0 && soak.started.elapsed() >= a.duration {
            break "duration".to_string();
        }
        match soak.lap()? {
            LapEnd::Done => {}
            LapEnd::Stopped(sig) => break sig,
            LapEnd::Failed => break "failed lap".to_string(),
        }
    };
    soak.finish(&ended)
}

/// Makes `out` an empty directory: creates it, or empties a previous soak's; refuses anything else.
fn prepare_out(out: &Path) -> Result<()> {
    let entries = match std::fs::read_dir(out) {
        Ok(rd) => rd
            .map(|e| e.map(|e| e.file_name().to_string_lossy().into_owned()))
            .collect::<std::io::Result<Vec<_>>>()
            .with_context(|| format!("reading {}", out.display()))?,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return std::fs::create_dir_all(out)
                .with_context(|| format!("creating {}", out.display()));
        }
        Err(e) => return Err(e).with_context(|| format!("--out {}", out.display())),
    };
    if entries.is_empty() {
        return Ok(());
    }
    let ours = entries.iter().any(|e| e == "soak.csv" || e == "soak.json")
        && entries.iter().all(|e| OWN_FILES.contains(&e.as_str()));
    if !ours {
        bail!(
            "--out {} exists and is not a soak directory (it holds {:?}); choose another",
            out.display(),
            entries
        );
    }
    for e in entries {
        let p = out.join(e);
        if p.is_dir() {
            std::fs::remove_dir_all(&p)
        } else {
            std::fs::remove_file(&p)
        }
        .with_context(|| format!("removing the previous soak's {}", p.display()))?;
    }
    Ok(())
}

/// How a lap ended.
enum LapEnd {
    /// Its run directory is written (digest compared).
    Done,
    /// Stopped by this signal (the soak's, forwarded); not counted.
    Stopped(String),
    /// It failed on its own (recorded in `Soak::failed`).
    Failed,
}

/// What the reader of a lap's stderr has seen.
#[derive(Default)]
struct LapLog {
    /// The last tick its progress line reported.
    tick: u64,
    /// Restart warnings so far.
    restarts: u64,
    /// Kills its supervisor reported (`--kill-at`).
    kills: u64,
    /// How long its restarts took (its "restarted ... in N ms" lines), in ms.
    restart_ms: Vec<f64>,
    /// The last lines, for the error message of a failed lap.
    tail: VecDeque<String>,
}

/// The lap's supervisor; killed with SIGTERM (which it handles) and reaped if dropped running.
struct LapChild(Child);

impl Drop for LapChild {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            signal(self.0.id() as i32, libc::SIGTERM);
            let _ = self.0.wait();
        }
    }
}

fn signal(pid: i32, sig: i32) -> bool {
    // SAFETY: kill(2) has no memory effects on this process.
    unsafe { libc::kill(pid, sig) == 0 }
}

/// The state of a soak under way.
struct Soak<'a> {
    a: &'a SoakArgs,
    name: String,
    /// The scenario's last tick.
    steps: u64,
    exe: PathBuf,
    tag: u64,
    started: Instant,
    csv: std::io::BufWriter<std::fs::File>,
    laps_csv: std::io::BufWriter<std::fs::File>,
    /// Finished laps.
    laps: u64,
    ticks: u64,
    kills: u64,
    restarts: u64,
    restarts_by_stage: [u64; StageId::COUNT],
    /// Wall times of the laps: count, sum, min, max, last (constant memory over days).
    walls: Walls,
    digest: Option<String>,
    mismatched: Vec<u64>,
    /// Laps that left files in /dev/shm, /tmp/iceoryx2 or the temporary directory.
    leaky_laps: Vec<u64>,
    failed: Option<serde_json::Value>,
    samples: u64,
    next_kill: Option<Instant>,
    rng: u64,
    /// (t, ticks done) of the recent samples, for ticks_per_s.
    recent: VecDeque<(f64, u64)>,
    /// Every restart's duration (ms), and the last [`RECENT_RESTARTS`] for a median.
    restart_ms: Walls,
    recent_restart_ms: VecDeque<f64>,
    /// Whether the livelock warning was given.
    warned_livelock: bool,
    /// Laps started, finished or not.
    laps_started: u64,
}

/// How long a lap gets to stop after SIGTERM before it is SIGKILLed.
const STOP_WAIT: Duration = Duration::from_secs(15);

/// How many recent restarts the median restart time is taken over.
const RECENT_RESTARTS: usize = 64;

impl<'a> Soak<'a> {
    fn new(a: &'a SoakArgs, name: String, steps: u64, exe: PathBuf, tag: u64) -> Result<Self> {
        let create = |f: &str| -> Result<std::io::BufWriter<std::fs::File>> {
            let p = a.out.join(f);
            let file =
                std::fs::File::create(&p).with_context(|| format!("creating {}", p.display()))?;
            Ok(std::io::BufWriter::new(file))
        };
        let mut csv = create("soak.csv")?;
        writeln!(csv, "{}", COLUMNS.join(","))?;
        let mut laps_csv = create("laps.csv")?;
        writeln!(
            laps_csv,
            "lap,run_id,start_s,wall_s,ticks,ticks_per_s,kills,restarts,digest,match,{}",
            COLUMNS[COLUMNS.len() - MEASURED..].join(",")
        )?;
        let started = Instant::now();
        Ok(Self {
            a,
            name,
            steps,
            exe,
            tag,
            started,
            csv,
            laps_csv,
            laps: 0,
            ticks: 0,
            kills: 0,
            restarts: 0,
            restarts_by_stage: [0; StageId::COUNT],
            walls: Walls::default(),
            digest: None,
            mismatched: Vec::new(),
            leaky_laps: Vec::new(),
            failed: None,
            samples: 0,
            next_kill: a.kill_every.map(|k| started + k),
            rng: a.seed,
            recent: VecDeque::new(),
            restart_ms: Walls::default(),
            recent_restart_ms: VecDeque::new(),
            warned_livelock: false,
            laps_started: 0,
        })
    }

    fn anytime(&self) -> bool {
        self.a.kill_mode == KillMode::Anytime || self.a.kill_anytime
    }

    /// What the lap under way when --duration ends gets to finish: --stuck-after, or twice the
    /// longest lap so far if longer.
    fn lap_grace(&self) -> Duration {
        let longest = if self.walls.n > 0 {
            2.0 * self.walls.max
        } else {
            0.0
        };
        self.a.stuck_after.max(Duration::from_secs_f64(longest))
    }

    /// The median of the recent restart times and of `more`, in ms.
    fn median_restart_ms(&self, more: &[f64]) -> Option<f64> {
        let mut v: Vec<f64> = self.recent_restart_ms.iter().chain(more).copied().collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        Some(v[v.len() / 2])
    }

    /// Once: restarts slower than the kill interval, which can keep a lap from finishing.
    fn warn_livelock(&mut self) {
        if let (Some(every), Some(m), false) = (
            self.a.kill_every,
            self.median_restart_ms(&[]),
            self.warned_livelock,
        ) && m >= every.as_secs_f64() * 1e3
        {
            tracing::warn!(
                "a restart takes about {m:.0} ms, longer than the kill interval ({}): kills come faster than restarts and a lap may never finish (see --stuck-after)",
                human(every)
            );
            self.warned_livelock = true;
        }
    }

    /// The failure of lap `n`, stuck at `tick` for --stuck-after with `kills` and `restarts`
    /// meanwhile (`ms`: this lap's restart times).
    fn stuck_report(
        &self,
        n: u64,
        tick: u64,
        kills: u64,
        restarts: u64,
        ms: &[f64],
    ) -> serde_json::Value {
        let median = self.median_restart_ms(ms);
        let every_ms = self.a.kill_every.map(|d| d.as_secs_f64() * 1e3);
        let mut why = format!(
            "lap {n} stuck at tick {tick} for {} ({kills} kills and {restarts} restarts meanwhile)",
            human(self.a.stuck_after)
        );
        if let (Some(m), Some(e)) = (median, every_ms)
            && m >= e
        {
            why.push_str(&format!(
                ": a restart takes about {m:.0} ms and a stage is killed every {e:.0} ms, a livelock; kill less often"
            ));
        }
        json!({
            "lap": n,
            "stuck": true,
            "tick": tick,
            "stuck_s": self.a.stuck_after.as_secs_f64(),
            "kills_meanwhile": kills,
            "restarts_meanwhile": restarts,
            "median_restart_ms": median,
            "kill_every_ms": every_ms,
            "error": why,
        })
    }

    /// The soak's own prefix in /dev/shm and /tmp/iceoryx2: `rfs_<tag>`.
    fn prefix(&self) -> String {
        format!("rfs_{:08x}", self.tag >> 32)
    }

    /// Runs the next lap to its end, sampling and killing meanwhile.
    fn lap(&mut self) -> Result<LapEnd> {
        let n = self.laps + 1;
        self.laps_started += 1;
        let id = format!("{:016x}", self.tag | (n & 0xffff_ffff));
        let out = self.a.out.join("laps").join("current");
        let mut cmd = Command::new(&self.exe);
        cmd.arg("run")
            .arg(&self.a.scenario)
            .arg("--out")
            .arg(&out)
            .args(["--run-id", &id]);
        for s in &self.a.set {
            cmd.args(["--set", s]);
        }
        let planned = self.plan_kills();
        for (st, k) in &planned {
            tracing::info!(
                "lap {n}: the {} stage will be killed at tick {k}",
                st.name()
            );
            cmd.args(["--kill-at", &format!("{}:{k}", st.name())]);
        }
        // Our kills must not make the lap give up; anything else gets the usual 3 restarts.
        let max_restarts = if self.anytime() {
            100_000
        } else {
            3 + planned.len()
        };
        cmd.args(["--max-restarts", &max_restarts.to_string()]);
        // Its progress lines (every 2 s) and restart warnings are read below.
        cmd.env("RUST_LOG", wire::logs::default_filter("info"))
            .env("NO_COLOR", "1")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            // Own process group: a Ctrl-C reaches the soak, which forwards it.
            .process_group(0);
        // SAFETY: prctl is async-signal-safe; it makes the lap stop if the soak dies.
        unsafe {
            cmd.pre_exec(|| {
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
                Ok(())
            });
        }
        let lap_start = self.started.elapsed().as_secs_f64();
        let mut child = LapChild(
            cmd.spawn()
                .with_context(|| format!("starting lap {n} ({})", self.exe.display()))?,
        );
        let pid = child.0.id() as i32;
        let log = Arc::new(Mutex::new(LapLog::default()));
        let reader = child.0.stderr.take().map(|err| {
            let log = log.clone();
            std::thread::spawn(move || read_lap_log(n, err, &log))
        });
        let mut lap_kills = 0;
        let mut forwarded: Option<String> = None;
        // (tick, when it was reached, kills and restarts by then): for --stuck-after.
        let mut progress = (u64::MAX, Instant::now(), 0, 0);
        let mut stuck = None;
        let mut next_sample = Instant::now();
        let mut next_peak = next_sample;
        let mut peaks = [None; MEASURED];
        let mut stopping_since: Option<Instant> = None;
        let status = loop {
            if let Some(st) = child.0.try_wait().context("waiting for the lap")? {
                break st;
            }
            // A lap that does not end within STOP_WAIT of its SIGTERM is SIGKILLed with its
            // stages; `supervisor run`'s clean-up of stale runs then removes its files.
            if forwarded.is_some() {
                let since = *stopping_since.get_or_insert_with(Instant::now);
                if since.elapsed() > STOP_WAIT {
                    tracing::error!(
                        "lap {n} did not stop within {} of SIGTERM: SIGKILLed with its stages",
                        human(STOP_WAIT)
                    );
                    for (_, p) in lap_stages(pid) {
                        signal(p, libc::SIGKILL);
                    }
                    signal(pid, libc::SIGKILL);
                    let st = child.0.wait().context("waiting for the lap")?;
                    std::thread::sleep(Duration::from_millis(100));
                    let _ = wire::cleanup::remove_stale(false);
                    break st;
                }
            }
            if forwarded.is_none()
                && let Some(sig) = wire::signals::stop_signal()
            {
                let num = match sig {
                    wire::signals::StopSignal::Interrupt => libc::SIGINT,
                    wire::signals::StopSignal::Terminate => libc::SIGTERM,
                };
                signal(pid, num);
                tracing::info!("{}: stopping lap {n}", sig.name());
                forwarded = Some(sig.name().to_string());
            }
            let now = Instant::now();
            let (tick, restarts_now) = {
                let l = log.lock().unwrap_or_else(|e| e.into_inner());
                (l.tick, l.restarts)
            };
            if tick != progress.0 {
                progress = (tick, now, lap_kills, restarts_now);
            }
            // Stuck: no tick for --stuck-after. Stopped with what it saw meanwhile.
            if stuck.is_none()
                && forwarded.is_none()
                && now.duration_since(progress.1) >= self.a.stuck_after
            {
                let (kills, restarts) = (lap_kills - progress.2, restarts_now - progress.3);
                let ms = log.lock().map(|l| l.restart_ms.clone()).unwrap_or_default();
                stuck = Some(self.stuck_report(n, tick, kills, restarts, &ms));
                // SIGCONT too: a lap stopped by SIGSTOP cannot act on SIGTERM otherwise.
                signal(pid, libc::SIGTERM);
                signal(pid, libc::SIGCONT);
                forwarded = Some("stuck".into());
            }
            // --duration bounds the soak: the lap under way gets a grace period, then stops.
            let over = self.started.elapsed().saturating_sub(self.a.duration);
            if forwarded.is_none() && over > self.lap_grace() {
                tracing::warn!(
                    "lap {n} still running {} after --duration: stopped (not counted)",
                    human(over)
                );
                signal(pid, libc::SIGTERM);
                forwarded = Some("duration".into());
            }
            if self.anytime()
                && self.laps >= 1
                && self.started.elapsed() < self.a.duration
                && let Some(at) = self.next_kill
                && now >= at
                && forwarded.is_none()
                && self.kill_stage(pid, n)
            {
                lap_kills += 1;
                let every = self.a.kill_every.unwrap_or(RATE_WINDOW);
                // No burst of kills after a long lap start: the next one an interval away.
                self.next_kill = Some((at + every).max(now + every / 2));
            }
            if now >= next_peak || now >= next_sample {
                let m = self.measure(pid);
                for (p, v) in peaks.iter_mut().zip(m) {
                    *p = (*p).max(v);
                }
                next_peak = now + PEAK_EVERY.min(self.a.sample_every);
                if now >= next_sample {
                    let (tick, restarts, kills) = {
                        let l = log.lock().unwrap_or_else(|e| e.into_inner());
                        (l.tick, l.restarts, l.kills)
                    };
                    let (ticks, kills) = (self.ticks + tick, self.kills + lap_kills + kills);
                    self.sample(n, ticks, kills, self.restarts + restarts, &m)?;
                    next_sample += self.a.sample_every;
                    if next_sample < now {
                        next_sample = now + self.a.sample_every;
                    }
                }
            }
            std::thread::sleep(Duration::from_millis(10));
        };
        drop(child);
        if let Some(r) = reader {
            let _ = r.join();
        }
        // The lap's supervisor removes every file of its run before it exits.
        let left = leftovers(&id);
        if !left.is_empty() {
            tracing::error!(
                "lap {n} left {} files behind, e.g. {}",
                left.len(),
                left[0].display()
            );
            self.leaky_laps.push(n);
        }
        let tail = {
            let l = log.lock().unwrap_or_else(|e| e.into_inner());
            lap_kills += l.kills;
            l.tail.iter().cloned().collect::<Vec<_>>()
        };
        self.kills += lap_kills;
        {
            let mut l = log.lock().unwrap_or_else(|e| e.into_inner());
            for ms in l.restart_ms.drain(..) {
                self.restart_ms.add(ms);
                if self.recent_restart_ms.len() >= RECENT_RESTARTS {
                    self.recent_restart_ms.pop_front();
                }
                self.recent_restart_ms.push_back(ms);
            }
        }
        self.warn_livelock();
        if let Some(report) = stuck {
            tracing::error!("{}", report["error"].as_str().unwrap_or("stuck"));
            self.failed = Some(report);
            return Ok(LapEnd::Failed);
        }
        if let Some(sig) = forwarded {
            // It may have finished just before the signal reached it.
            if status.success() {
                self.finish_lap(n, &id, lap_start, lap_kills, &out, &peaks)?;
            } else {
                tracing::info!("lap {n} stopped by {sig} ({status}); not counted");
            }
            return Ok(LapEnd::Stopped(sig));
        }
        if !status.success() {
            let why = tail
                .iter()
                .rev()
                .find(|l| l.starts_with("error:"))
                .cloned()
                .unwrap_or_else(|| format!("exited with {status}"));
            tracing::error!("lap {n} failed: {why}");
            self.failed = Some(
                json!({ "lap": n, "status": status.to_string(), "error": why, "log_tail": tail }),
            );
            return Ok(LapEnd::Failed);
        }
        self.finish_lap(n, &id, lap_start, lap_kills, &out, &peaks)?;
        Ok(LapEnd::Done)
    }

    /// Reads lap `n`'s summary, compares its digest and records it.
    fn finish_lap(
        &mut self,
        n: u64,
        id: &str,
        start_s: f64,
        kills: u64,
        out: &Path,
        peaks: &[Option<u64>; MEASURED],
    ) -> Result<()> {
        let p = out.join("summary.json");
        let text =
            std::fs::read_to_string(&p).with_context(|| format!("lap {n}: {}", p.display()))?;
        let v: serde_json::Value =
            serde_json::from_str(&text).with_context(|| format!("lap {n}: {}", p.display()))?;
        let digest = v["digest"].as_str().unwrap_or_default().to_string();
        let ticks = v["ticks"].as_u64().unwrap_or(0) + 1;
        let wall = v["timing"]["wall_s"].as_f64().unwrap_or(f64::NAN);
        let mut restarts = 0;
        for (i, st) in StageId::ALL.iter().enumerate() {
            let r = v["pipeline"]["restarts"][st.name()].as_u64().unwrap_or(0);
            self.restarts_by_stage[i] += r;
            restarts += r;
        }
        self.laps = n;
        self.ticks += ticks;
        self.restarts += restarts;
        self.walls.add(wall);
        let rate = ticks as f64 / wall;
        let matches = match &self.digest {
            None => {
                self.digest = Some(digest.clone());
                rename(out, &self.a.out.join("laps").join("1"))?;
                true
            }
            Some(d) => *d == digest,
        };
        let peaks: Vec<String> = peaks.iter().map(|p| cell(*p)).collect();
        writeln!(
            self.laps_csv,
            "{n},{id},{start_s:.3},{wall:.3},{ticks},{rate:.3},{kills},{restarts},{digest},{},{}",
            u8::from(matches),
            peaks.join(",")
        )?;
        self.laps_csv.flush()?;
        if restarts > kills {
            tracing::warn!(
                "lap {n}: {restarts} restarts but {kills} kills: a stage died or stalled by itself"
            );
        }
        let short = digest.get(..16).unwrap_or(&digest);
        if matches {
            tracing::info!(
                "lap {n}: digest {short} ok, {ticks} ticks in {wall:.2} s ({rate:.1} ticks/s), {restarts} restarts, {kills} kills ({} of {})",
                human(self.started.elapsed()),
                human(self.a.duration)
            );
        } else {
            let kept = self.a.out.join("laps").join(n.to_string());
            rename(out, &kept)?;
            tracing::error!(
                "lap {n}: digest {short} differs from lap 1's {} (kept in {})",
                self.digest
                    .as_deref()
                    .and_then(|d| d.get(..16))
                    .unwrap_or("?"),
                kept.display()
            );
            self.mismatched.push(n);
        }
        Ok(())
    }

    /// The kills due while the next lap runs, as `--kill-at STAGE:TICK` (random stages): the tick
    /// a due time falls on if the lap takes as long as the last one. Lap 1, the reference, runs
    /// undisturbed; kills due meanwhile go to lap 2's first tick.
    fn plan_kills(&mut self) -> Vec<(StageId, u64)> {
        let mut out = Vec::new();
        let (Some(every), false) = (self.a.kill_every, self.anytime()) else {
            return out;
        };
        let wall = self.walls.last;
        if !(self.walls.n > 0 && wall > 0.0) {
            return out;
        }
        let now = Instant::now();
        let end = now + Duration::from_secs_f64(wall);
        while let Some(at) = self.next_kill
            && at < end
        {
            let into = at.saturating_duration_since(now).as_secs_f64() / wall;
            let k = ((into * (self.steps + 1) as f64) as u64).min(self.steps);
            let st = StageId::ALL[(splitmix(&mut self.rng) % StageId::COUNT as u64) as usize];
            if !out.contains(&(st, k)) {
                out.push((st, k));
            }
            self.next_kill = Some(at + every);
        }
        out
    }

    /// SIGKILLs a random stage of the lap run by `sup` (`--kill-anytime`); false if none is up.
    fn kill_stage(&mut self, sup: i32, lap: u64) -> bool {
        let stages: Vec<(usize, i32)> = lap_stages(sup)
            .into_iter()
            .filter(|&(_, p)| rss_kb(p).is_some())
            .collect();
        if stages.is_empty() {
            return false;
        }
        let (st, pid) = stages[(splitmix(&mut self.rng) % stages.len() as u64) as usize];
        if !signal(pid, libc::SIGKILL) {
            return false;
        }
        tracing::info!(
            "{:.1} s: killed the {} stage of lap {lap} (pid {pid})",
            self.started.elapsed().as_secs_f64(),
            StageId::ALL[st].name()
        );
        true
    }

    /// The measured columns now (see [`MEASURED`]) for the lap run by `sup`.
    fn measure(&self, sup: i32) -> [Option<u64>; MEASURED] {
        let me = std::process::id() as i32;
        let mut rss = [None; 1 + StageId::COUNT];
        rss[0] = rss_kb(sup);
        let mut stage_fds = None;
        for (i, pid) in lap_stages(sup) {
            if let Some(r) = rss_kb(pid) {
                rss[1 + i] = Some(rss[1 + i].unwrap_or(0) + r);
                stage_fds = Some(stage_fds.unwrap_or(0) + fd_count(pid).unwrap_or(0));
            }
        }
        let (files, bytes) = shm_usage(&self.prefix());
        [
            rss_kb(me),
            rss[0],
            rss[1],
            rss[2],
            rss[3],
            rss[4],
            fd_count(me),
            fd_count(sup),
            stage_fds,
            Some(files),
            Some(bytes),
        ]
    }

    /// Writes one row of soak.csv.
    fn sample(
        &mut self,
        lap: u64,
        ticks: u64,
        kills: u64,
        restarts: u64,
        m: &[Option<u64>; MEASURED],
    ) -> Result<()> {
        let t = self.started.elapsed().as_secs_f64();
        let window = RATE_WINDOW.max(self.a.sample_every).as_secs_f64();
        while self.recent.len() > 1 && self.recent[1].0 <= t - window {
            self.recent.pop_front();
        }
        let (t0, k0) = self.recent.front().copied().unwrap_or((0.0, 0));
        let rate = if t > t0 {
            (ticks.saturating_sub(k0)) as f64 / (t - t0)
        } else {
            f64::NAN
        };
        self.recent.push_back((t, ticks));
        let mut row = vec![
            format!("{t:.3}"),
            lap.to_string(),
            ticks.to_string(),
            if rate.is_finite() {
                format!("{rate:.3}")
            } else {
                String::new()
            },
            kills.to_string(),
            restarts.to_string(),
        ];
        row.extend(m.iter().map(|v| cell(*v)));
        writeln!(self.csv, "{}", row.join(","))?;
        self.csv.flush()?;
        self.samples += 1;
        Ok(())
    }

    /// Writes soak.json and the figures; an error naming every problem found.
    fn finish(mut self, ended: &str) -> Result<()> {
        self.csv.flush()?;
        self.laps_csv.flush()?;
        let mut problems = Vec::new();
        if let Some(f) = &self.failed {
            problems.push(format!("lap {} failed: {}", f["lap"], f["error"]));
        }
        if !self.mismatched.is_empty() {
            problems.push(format!(
                "the digest of laps {:?} differs from lap 1's",
                self.mismatched
            ));
        }
        let mut verdicts = serde_json::Map::new();
        // Within a lap the values swing as its processes start and stop: with laps, each lap's
        // peaks are compared (laps.csv); one long lap is judged on its samples (soak.csv).
        let by_lap = self.walls.n >= MIN_LAPS;
        let (file, time) = if by_lap {
            ("laps.csv", "lap")
        } else {
            ("soak.csv", "t_s")
        };
        let cols = read_columns(&self.a.out.join(file))?;
        let t = cols.get(time).cloned().unwrap_or_default();
        for (name, rel, abs, rising_bad) in SERIES {
            let v = cols.get(name).cloned().unwrap_or_default();
            // One lap's samples show a leak within it; samples that span the start of a second
            // lap (a soak stopped during it) show processes starting and stopping instead.
            let one_lap = self.walls.n <= 1 && self.laps_started <= 1;
            let tr = if by_lap || one_lap {
                let (p, min) = if by_lap { (0.5, 2) } else { (0.9, 3) };
                trend(&t, &v, p, min, rel, abs, rising_bad)
            } else {
                trend(&[], &[], 0.5, 1, rel, abs, rising_bad)
            };
            if tr.verdict == "growing" {
                problems.push(format!(
                    "{name} is growing ({:.0} -> {:.0}, limit {:.0})",
                    tr.first, tr.last, tr.limit
                ));
            }
            if tr.verdict == "falling" {
                tracing::warn!(
                    "{name} is falling ({:.1} -> {:.1}); reported, not failed (the machine's load moves it)",
                    tr.first,
                    tr.last
                );
            }
            verdicts.insert(name.to_string(), tr.to_json(by_lap));
        }
        // Let the last lap's guards finish, then nothing of the soak may be left.
        std::thread::sleep(Duration::from_millis(200));
        let left = leftovers(&format!("{:08x}", self.tag >> 32));
        if !self.leaky_laps.is_empty() {
            problems.push(format!(
                "laps {:?} left files behind after they ended",
                self.leaky_laps
            ));
        }
        if !left.is_empty() {
            problems.push(format!(
                "{} files of the soak's runs left behind, e.g. {}",
                left.len(),
                left[0].display()
            ));
        }
        let w = &self.walls;
        let wall_sum = w.sum;
        let num = |x: f64| (w.n > 0 && x.is_finite()).then_some(x);
        let summary = json!({
            "scenario": self.name,
            "file": self.a.scenario.display().to_string(),
            "set": self.a.set,
            "seed": self.a.seed,
            "duration_s": self.a.duration.as_secs_f64(),
            "kill_every_s": self.a.kill_every.map(|d| d.as_secs_f64()),
            "sample_every_s": self.a.sample_every.as_secs_f64(),
            "elapsed_s": self.started.elapsed().as_secs_f64(),
            "ended_by": ended,
            "laps": self.laps,
            "ticks": self.ticks,
            "ticks_per_s": if wall_sum > 0.0 { Some(self.ticks as f64 / wall_sum) } else { None },
            "lap_wall_s": { "min": num(w.min), "max": num(w.max), "mean": num(w.sum / w.n as f64) },
            "kill_mode": if self.a.kill_every.is_none() { None } else if self.anytime() { Some("anytime") } else { Some("tick") },
            "stuck_after_s": self.a.stuck_after.as_secs_f64(),
            "kills": self.kills,
            "restarts": self.restarts,
            "restart_ms": {
                "count": self.restart_ms.n,
                "mean": (self.restart_ms.n > 0).then(|| self.restart_ms.sum / self.restart_ms.n as f64),
                "max": (self.restart_ms.n > 0).then_some(self.restart_ms.max),
                "median_recent": self.median_restart_ms(&[]),
            },
            "restarts_by_stage": StageId::ALL.iter().enumerate()
                .map(|(i, st)| (st.name().to_string(), json!(self.restarts_by_stage[i])))
                .collect::<serde_json::Map<_, _>>(),
            "digest": self.digest,
            "mismatched_laps": self.mismatched,
            "failed_lap": self.failed,
            "leaky_laps": self.leaky_laps,
            "leftover_files": left.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
            "samples": self.samples,
            "verdicts_by": if by_lap { "laps.csv: each lap's peaks" } else { "soak.csv: the samples" },
            "verdicts": verdicts,
            "verdict": if problems.is_empty() { "pass" } else { "fail" },
            "problems": problems,
        });
        let p = self.a.out.join("soak.json");
        let text = serde_json::to_string_pretty(&summary).context("serialising soak.json")?;
        std::fs::write(&p, text + "\n").with_context(|| format!("writing {}", p.display()))?;
        match plot_soak(&self.a.out) {
            Ok(files) => tracing::info!(
                "{} figures in {}",
                files.len(),
                self.a.out.join("figures").display()
            ),
            Err(e) => tracing::warn!("no soak figures: {e:#}"),
        }
        let brief = format!(
            "{} laps, {} ticks, {} kills, {} restarts in {} (ended by {ended})",
            self.laps,
            self.ticks,
            self.kills,
            self.restarts,
            human(self.started.elapsed())
        );
        if !problems.is_empty() {
            bail!(
                "soak failed after {brief}: {}; see {}",
                problems.join("; "),
                p.display()
            );
        }
        if self.laps == 0 {
            bail!(
                "soak ended before its first lap finished ({ended}); see {}",
                p.display()
            );
        }
        tracing::info!("soak passed: {brief}; every digest equals lap 1's, every resource flat");
        println!("{}", self.a.out.display());
        Ok(())
    }
}

/// A CSV cell: the number, or empty.
fn cell(v: Option<u64>) -> String {
    v.map(|x| x.to_string()).unwrap_or_default()
}

/// The columns of a CSV file by name; cells that are not numbers are NaN.
fn read_columns(path: &Path) -> Result<std::collections::HashMap<String, Vec<f64>>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let mut cols: Vec<Vec<f64>> = vec![Vec::new(); header.len()];
    for l in lines {
        let cells: Vec<&str> = l.split(',').collect();
        for (i, c) in cols.iter_mut().enumerate() {
            c.push(
                cells
                    .get(i)
                    .and_then(|x| x.parse().ok())
                    .unwrap_or(f64::NAN),
            );
        }
    }
    Ok(header.into_iter().map(str::to_string).zip(cols).collect())
}

/// Running statistics of the laps' wall times.
struct Walls {
    n: u64,
    sum: f64,
    min: f64,
    max: f64,
    last: f64,
}

impl Default for Walls {
    fn default() -> Self {
        Self {
            n: 0,
            sum: 0.0,
            min: f64::INFINITY,
            max: 0.0,
            last: f64::NAN,
        }
    }
}

impl Walls {
    fn add(&mut self, w: f64) {
        if w.is_finite() {
            self.n += 1;
            self.sum += w;
            self.min = self.min.min(w);
            self.max = self.max.max(w);
            self.last = w;
        }
    }
}

/// Renames `from` to `to` (replacing a directory there).
fn rename(from: &Path, to: &Path) -> Result<()> {
    if to.exists() {
        std::fs::remove_dir_all(to).with_context(|| format!("removing {}", to.display()))?;
    }
    std::fs::rename(from, to)
        .with_context(|| format!("renaming {} to {}", from.display(), to.display()))
}

/// Reads lap `n`'s log: progress, restarts, the last lines; forwards warnings and errors.
fn read_lap_log(n: u64, from: std::process::ChildStderr, log: &Mutex<LapLog>) {
    for line in std::io::BufReader::new(from).lines().map_while(|l| l.ok()) {
        let mut l = log.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(k) = progress_tick(&line) {
            l.tick = k;
        }
        let warn =
            line.contains(" WARN ") || line.contains(" ERROR ") || line.starts_with("error:");
        if line.contains(" WARN ") && line.contains("; restart ") {
            l.restarts += 1;
        }
        if line.contains(" WARN fault injection: SIGKILL") {
            l.kills += 1;
        }
        if let Some(ms) = restart_ms(&line) {
            l.restart_ms.push(ms);
        }
        if l.tail.len() >= 20 {
            l.tail.pop_front();
        }
        l.tail.push_back(line.clone());
        drop(l);
        // Kills and restarts are expected in a soak (more restarts than kills are reported at
        // the lap's end); everything else of warning level and above is passed on as it is.
        if line.contains(" WARN fault injection: ") || line.contains("; restart ") {
            tracing::info!("lap {n}: {}", strip_log_prefix(&line));
        } else if warn {
            tracing::warn!("lap {n}: {}", strip_log_prefix(&line));
        }
    }
}

/// The duration of a restart line `... INFO tick 3: restarted plant in 41 ms`.
fn restart_ms(line: &str) -> Option<f64> {
    let i = line.find(": restarted ")?;
    let rest = line[i..].rsplit_once(" in ")?.1;
    rest.strip_suffix(" ms")?.trim().parse().ok()
}

/// The tick of a progress line `... INFO tick 17/81 (8.0 ticks/s, 8 s left)` (or `s/tick`).
fn progress_tick(line: &str) -> Option<u64> {
    let rest = &line[line.find(" INFO tick ")? + " INFO tick ".len()..];
    let (k, rest) = rest.split_once('/')?;
    (rest.contains("ticks/s") || rest.contains("s/tick")).then_some(())?;
    k.trim().parse().ok()
}

/// A log line without its timestamp and level.
fn strip_log_prefix(line: &str) -> &str {
    for lvl in [" WARN ", " ERROR "] {
        if let Some(i) = line.find(lvl) {
            return line[i + lvl.len()..].trim_start();
        }
    }
    line
}

fn splitmix(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

// ---------------------------------------------------------------------------------------------
// /proc and /dev/shm.

/// The stage processes of the lap supervisor `sup`: (index in [`StageId::ALL`], pid), found
/// among its children by their command line `... stage NAME ...`.
fn lap_stages(sup: i32) -> Vec<(usize, i32)> {
    let mut out = Vec::new();
    let Ok(tasks) = std::fs::read_dir(format!("/proc/{sup}/task")) else {
        return out;
    };
    for t in tasks.flatten() {
        let Ok(kids) = std::fs::read_to_string(t.path().join("children")) else {
            continue;
        };
        for pid in kids
            .split_whitespace()
            .filter_map(|p| p.parse::<i32>().ok())
        {
            if let Some(i) = stage_of(pid)
                && !out.contains(&(i, pid))
            {
                out.push((i, pid));
            }
        }
    }
    out
}

/// Which stage process `pid` runs, by its command line.
fn stage_of(pid: i32) -> Option<usize> {
    let c = std::fs::read(format!("/proc/{pid}/cmdline")).ok()?;
    let args: Vec<&[u8]> = c.split(|&b| b == 0).collect();
    let name = args.windows(2).find(|w| w[0] == b"stage")?[1];
    StageId::ALL
        .iter()
        .position(|s| s.name().as_bytes() == name)
}

/// Resident memory of `pid` in KiB (None: gone, or a zombie).
fn rss_kb(pid: i32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    s.lines()
        .find(|l| l.starts_with("VmRSS:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()
}

/// Open file descriptors of `pid`.
fn fd_count(pid: i32) -> Option<u64> {
    Some(std::fs::read_dir(format!("/proc/{pid}/fd")).ok()?.count() as u64)
}

/// Files in /dev/shm starting with `prefix` and the bytes allocated to them.
fn shm_usage(prefix: &str) -> (u64, u64) {
    use std::os::unix::fs::MetadataExt;
    let (mut files, mut bytes) = (0, 0);
    if let Ok(rd) = std::fs::read_dir("/dev/shm") {
        for e in rd.flatten() {
            if e.file_name().to_string_lossy().starts_with(prefix) {
                files += 1;
                bytes += e.metadata().map(|m| m.blocks() * 512).unwrap_or(0);
            }
        }
    }
    (files, bytes)
}

/// Files of runs whose id starts with `id` (hex digits) in /dev/shm, iceoryx2's directories
/// (also inside the per-node directories of /tmp/iceoryx2/nodes) and the temporary directory.
fn leftovers(id: &str) -> Vec<PathBuf> {
    let (ipc, tmp) = (format!("rfs_{id}"), format!("rfs-run-{id}"));
    let mut out = Vec::new();
    let mut scan = |dir: &Path, pre: &str, depth: u32| {
        let Ok(rd) = std::fs::read_dir(dir) else {
            return Vec::new();
        };
        let mut subdirs = Vec::new();
        for e in rd.flatten() {
            if e.file_name().to_string_lossy().starts_with(pre) {
                out.push(e.path());
            } else if depth > 0 && e.file_type().is_ok_and(|t| t.is_dir()) {
                subdirs.push(e.path());
            }
        }
        subdirs
    };
    scan(Path::new("/dev/shm"), &ipc, 0);
    scan(Path::new("/tmp/iceoryx2/services"), &ipc, 0);
    for d in scan(Path::new("/tmp/iceoryx2/nodes"), &ipc, 1) {
        scan(&d, &ipc, 0);
    }
    scan(&std::env::temp_dir(), &tmp, 0);
    out
}

// ---------------------------------------------------------------------------------------------
// Verdicts.

/// A series' verdict: first- and last-quarter levels, the limit, the slope.
#[derive(Debug)]
struct Trend {
    verdict: &'static str,
    first: f64,
    last: f64,
    limit: f64,
    /// Least-squares slope per unit of the time axis (a second or a lap).
    slope: f64,
    samples: usize,
}

impl Trend {
    /// As JSON; the slope per hour when `t` was seconds, else per lap.
    fn to_json(&self, by_lap: bool) -> serde_json::Value {
        let num = |x: f64| x.is_finite().then_some(x);
        json!({
            "verdict": self.verdict,
            "first_quarter": num(self.first),
            "last_quarter": num(self.last),
            "limit": num(self.limit),
            "slope": num(if by_lap { self.slope } else { self.slope * 3600.0 }),
            "slope_per": if by_lap { "lap" } else { "hour" },
            "samples": self.samples,
        })
    }
}

/// Judges `v` over times `t` (NaN: no value): growing if the `p` quantile of the last quarter
/// exceeds the first quarter's by more than `rel` of it plus `abs`; with `!rising_bad`, falling
/// if the last quarter's median is below the first's by as much. "too short" if a quarter holds
/// fewer than `min` values.
fn trend(t: &[f64], v: &[f64], p: f64, min: usize, rel: f64, abs: f64, rising_bad: bool) -> Trend {
    let pts: Vec<(f64, f64)> = t
        .iter()
        .zip(v)
        .filter(|(t, v)| t.is_finite() && v.is_finite())
        .map(|(&t, &v)| (t, v))
        .collect();
    let mut tr = Trend {
        verdict: "too short",
        first: f64::NAN,
        last: f64::NAN,
        limit: f64::NAN,
        slope: slope(&pts),
        samples: pts.len(),
    };
    let (Some(t0), Some(t1)) = (pts.first().map(|p| p.0), pts.last().map(|p| p.0)) else {
        return tr;
    };
    let q = (t1 - t0) / 4.0;
    let first: Vec<f64> = pts.iter().filter(|p| p.0 <= t0 + q).map(|p| p.1).collect();
    let last: Vec<f64> = pts.iter().filter(|p| p.0 >= t1 - q).map(|p| p.1).collect();
    if first.len() < min || last.len() < min {
        return tr;
    }
    let p = if rising_bad { p } else { 0.5 };
    tr.first = quantile(first, p);
    tr.last = quantile(last, p);
    if rising_bad {
        tr.limit = tr.first * (1.0 + rel) + abs;
        tr.verdict = if tr.last > tr.limit {
            "growing"
        } else {
            "flat"
        };
    } else {
        tr.limit = tr.first * (1.0 - rel) - abs;
        tr.verdict = if tr.last < tr.limit {
            "falling"
        } else {
            "flat"
        };
    }
    tr
}

/// The `p` quantile of `v` (linear between order statistics); `v` is not empty.
fn quantile(mut v: Vec<f64>, p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    let x = p * (v.len() - 1) as f64;
    let (i, f) = (x.floor() as usize, x - x.floor());
    match v.get(i + 1) {
        Some(&next) => v[i] + f * (next - v[i]),
        None => v[i],
    }
}

/// Least-squares slope of `pts` (per unit of t); NaN with fewer than two distinct times.
fn slope(pts: &[(f64, f64)]) -> f64 {
    let n = pts.len() as f64;
    let (mt, mv) = pts
        .iter()
        .fold((0.0, 0.0), |(a, b), p| (a + p.0 / n, b + p.1 / n));
    let (mut num, mut den) = (0.0, 0.0);
    for &(t, v) in pts {
        num += (t - mt) * (v - mv);
        den += (t - mt) * (t - mt);
    }
    if den > 0.0 { num / den } else { f64::NAN }
}

// ---------------------------------------------------------------------------------------------
// Figures.

const W: u32 = 1000;
const H: u32 = 700;
const FONT: &str = "sans-serif";
const COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(127, 127, 127),
];

fn plot_err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow::anyhow!("drawing failed: {e:?}")
}

/// The soak's data for its figures.
struct SoakData {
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
        ($fig:expr, $draw:ident) => {{
            let p = out.join(format!("{}.png", $fig));
            {
                let root = BitMapBackend::new(&p, (W, H)).into_drawing_area();
                root.fill(&WHITE).map_err(plot_err)?;
                $draw(&d, &root).with_context(|| format!("drawing {}", p.display()))?;
                root.present().map_err(plot_err)?;
            }
            files.push(p);
            let p = out.join(format!("{}.svg", $fig));
            {
                let root = SVGBackend::new(&p, (W, H)).into_drawing_area();
                root.fill(&WHITE).map_err(plot_err)?;
                $draw(&d, &root).with_context(|| format!("drawing {}", p.display()))?;
                root.present().map_err(plot_err)?;
            }
            files.push(p);
        }};
    }
    both!("rss", rss_figure);
    both!("rate", rate_figure);
    both!("shm_fds", shm_fds_figure);
    Ok(files)
}

/// Upper end of a 0-based axis showing `vals`.
fn top(vals: &[&[f64]]) -> f64 {
    let m = vals
        .iter()
        .flat_map(|v| v.iter())
        .copied()
        .filter(|x| x.is_finite())
        .fold(0.0, f64::max);
    if m > 0.0 { m * 1.1 } else { 1.0 }
}

/// The samples `(t[i], v[i])` as polylines, broken where a value is missing.
fn segments(t: &[f64], v: &[f64]) -> Vec<Vec<(f64, f64)>> {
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
fn line_chart<DB: DrawingBackend>(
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
fn short_number(v: f64) -> String {
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.into() }
}

/// Kill and restart markers, if any happened.
fn event_marks(d: &SoakData) -> Vec<(String, Vec<f64>, RGBColor)> {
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

fn rss_figure<DB: DrawingBackend>(d: &SoakData, area: &DrawingArea<DB, Shift>) -> Result<()> {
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

fn rate_figure<DB: DrawingBackend>(d: &SoakData, area: &DrawingArea<DB, Shift>) -> Result<()> {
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

fn shm_fds_figure<DB: DrawingBackend>(d: &SoakData, area: &DrawingArea<DB, Shift>) -> Result<()> {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_parse() {
        let d = |s| parse_duration(s).unwrap();
        assert_eq!(d("8s"), Duration::from_secs(8));
        assert_eq!(d("10m"), Duration::from_secs(600));
        assert_eq!(d("24h"), Duration::from_secs(86400));
        assert_eq!(d("1h30m"), Duration::from_secs(5400));
        assert_eq!(d("1.5h"), Duration::from_secs(5400));
        assert_eq!(d("250ms"), Duration::from_millis(250));
        assert_eq!(d(" 2 d "), Duration::from_secs(172800));
        for bad in ["", "10", "10 parsecs", "h", "1..2s", "1e999d"] {
            assert!(parse_duration(bad).is_err(), "{bad}");
        }
        assert!(
            parse_duration("10 parsecs")
                .unwrap_err()
                .contains("parsecs")
        );
        assert!(parse_positive_duration("0s").is_err());
        assert_eq!(human(Duration::from_secs(5400)), "1h30m");
        assert_eq!(human(Duration::from_millis(250)), "250ms");
        assert_eq!(human(Duration::from_secs(8)), "8s");
    }

    #[test]
    fn verdicts() {
        let t: Vec<f64> = (0..100).map(f64::from).collect();
        let flat: Vec<f64> = t.iter().map(|i| 1000.0 + (i % 3.0)).collect();
        assert_eq!(trend(&t, &flat, 0.9, 3, 0.1, 10.0, true).verdict, "flat");
        let grow: Vec<f64> = t.iter().map(|i| 1000.0 + 10.0 * i).collect();
        let g = trend(&t, &grow, 0.9, 3, 0.1, 10.0, true);
        assert_eq!(g.verdict, "growing");
        assert!((g.slope - 10.0).abs() < 1e-9, "{g:?}");
        let steep: Vec<f64> = t.iter().map(|i| 1000.0 + 100.0 * i).collect();
        let fall: Vec<f64> = t.iter().map(|i| 1000.0 - 5.0 * i).collect();
        assert_eq!(trend(&t, &fall, 0.9, 3, 0.1, 0.0, false).verdict, "falling");
        assert_eq!(
            trend(&t[..5], &flat[..5], 0.9, 3, 0.1, 0.0, true).verdict,
            "too short"
        );
        let gaps: Vec<f64> = flat
            .iter()
            .enumerate()
            .map(|(i, v)| if i % 2 == 0 { f64::NAN } else { *v })
            .collect();
        assert_eq!(trend(&t, &gaps, 0.9, 3, 0.1, 10.0, true).verdict, "flat");
        assert_eq!(
            trend(&t[..8], &steep[..8], 0.5, 2, 0.1, 10.0, true).verdict,
            "growing"
        );
    }

    #[test]
    fn progress_lines() {
        let l = "2026-12-16T14:57:44.606247Z  INFO tick 17/81 (8.0 ticks/s)";
        assert_eq!(progress_tick(l), Some(17));
        let slow = "2026-12-18T14:13:01.732658Z  INFO tick 43/81 (4.2 s/tick, 3 min left)";
        assert_eq!(progress_tick(slow), Some(43));
        assert_eq!(progress_tick("2026-12-16T14:57:44Z  INFO running x"), None);
        assert_eq!(
            strip_log_prefix("2026Z  WARN tick 3: the plant stage exited"),
            "tick 3: the plant stage exited"
        );
    }
}
