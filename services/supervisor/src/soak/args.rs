//! `supervisor soak`'s options and the durations they take.

use super::*;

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
pub(super) const MIN_STUCK_AFTER: Duration = Duration::from_secs(5);

/// [`parse_duration`], at least [`MIN_STUCK_AFTER`].
pub(super) fn parse_stuck_after(s: &str) -> Result<Duration, String> {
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
pub(super) fn parse_positive_duration(s: &str) -> Result<Duration, String> {
    let d = parse_duration(s)?;
    if d.is_zero() {
        return Err(format!("{s:?} must be longer than zero"));
    }
    Ok(d)
}

/// `d` for people: `250ms`, `8s`, `1h30m`.
pub(super) fn human(d: Duration) -> String {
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
