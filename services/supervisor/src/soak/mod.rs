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

mod args;
mod figures;
mod kills;
mod lap_log;
mod procfs;
mod report;
mod verdict;

pub use args::SoakArgs;
use args::*;
pub use figures::plot_soak;
use lap_log::*;
use procfs::*;
use verdict::*;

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
    rfs::run::output_dir::check_run_output(&s, &laps_dir.join("current"))?;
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
}

/// A CSV cell: the number, or empty.
fn cell(v: Option<u64>) -> String {
    v.map(|x| x.to_string()).unwrap_or_default()
}

/// The columns of a CSV file by name; cells that are not numbers are NaN.
fn read_csv_columns(path: &Path) -> Result<std::collections::HashMap<String, Vec<f64>>> {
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

#[cfg(test)]
mod tests;
