//! Killing stages (`--kill-every`), restart times, livelocks and stuck laps.

use super::*;

impl Soak<'_> {
    pub(super) fn anytime(&self) -> bool {
        self.a.kill_mode == KillMode::Anytime || self.a.kill_anytime
    }

    /// What the lap under way when --duration ends gets to finish: --stuck-after, or twice the
    /// longest lap so far if longer.
    pub(super) fn lap_grace(&self) -> Duration {
        let longest = if self.walls.n > 0 {
            2.0 * self.walls.max
        } else {
            0.0
        };
        self.a.stuck_after.max(Duration::from_secs_f64(longest))
    }

    /// The median of the recent restart times and of `more`, in ms.
    pub(super) fn median_restart_ms(&self, more: &[f64]) -> Option<f64> {
        let mut v: Vec<f64> = self.recent_restart_ms.iter().chain(more).copied().collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        Some(v[v.len() / 2])
    }

    /// Once: restarts slower than the kill interval, which can keep a lap from finishing.
    pub(super) fn warn_livelock(&mut self) {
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
    pub(super) fn stuck_report(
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
    /// The kills due while the next lap runs, as `--kill-at STAGE:TICK` (random stages): the tick
    /// a due time falls on if the lap takes as long as the last one. Lap 1, the reference, runs
    /// undisturbed; kills due meanwhile go to lap 2's first tick.
    pub(super) fn plan_kills(&mut self) -> Vec<(StageId, u64)> {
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
    pub(super) fn kill_stage(&mut self, sup: i32, lap: u64) -> bool {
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
}
