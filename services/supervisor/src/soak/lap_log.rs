//! What a lap's supervisor says on stderr: progress, restarts and their times, its last lines.

use super::*;

/// What the reader of a lap's stderr has seen.
#[derive(Default)]
pub(super) struct LapLog {
    /// The last tick its progress line reported.
    pub(super) tick: u64,
    /// Restart warnings so far.
    pub(super) restarts: u64,
    /// Kills its supervisor reported (`--kill-at`).
    pub(super) kills: u64,
    /// How long its restarts took (its "restarted ... in N ms" lines), in ms.
    pub(super) restart_ms: Vec<f64>,
    /// The last lines, for the error message of a failed lap.
    pub(super) tail: VecDeque<String>,
}

/// Reads lap `n`'s log: progress, restarts, the last lines; forwards warnings and errors.
pub(super) fn read_lap_log(n: u64, from: std::process::ChildStderr, log: &Mutex<LapLog>) {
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
pub(super) fn restart_ms(line: &str) -> Option<f64> {
    let i = line.find(": restarted ")?;
    let rest = line[i..].rsplit_once(" in ")?.1;
    rest.strip_suffix(" ms")?.trim().parse().ok()
}

/// The tick of a progress line `... INFO tick 17/81 (8.0 ticks/s, 8 s left)` (or `s/tick`).
pub(super) fn progress_tick(line: &str) -> Option<u64> {
    let rest = &line[line.find(" INFO tick ")? + " INFO tick ".len()..];
    let (k, rest) = rest.split_once('/')?;
    (rest.contains("ticks/s") || rest.contains("s/tick")).then_some(())?;
    k.trim().parse().ok()
}

/// A log line without its timestamp and level.
pub(super) fn strip_log_prefix(line: &str) -> &str {
    for lvl in [" WARN ", " ERROR "] {
        if let Some(i) = line.find(lvl) {
            return line[i + lvl.len()..].trim_start();
        }
    }
    line
}

pub(super) fn splitmix(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}
