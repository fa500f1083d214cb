//! Fault injection for tests and soak runs: `--kill-at`, `--stall-at` (SIGKILL or SIGSTOP a
//! stage right after its step is sent) and their `STAGE:TICK` syntax. (`--hang-at` is carried
//! out by the stage itself, see `wire::stage::HANG_AT_ENV`.)

use super::*;

/// Parses `STAGE:TICK` (the fault injectors' syntax).
pub fn parse_fault(s: &str) -> Result<(StageId, u64)> {
    let (name, tick) = s
        .split_once(':')
        .ok_or_else(|| anyhow!("expected STAGE:TICK, got {s:?}"))?;
    let stage = StageId::ALL
        .into_iter()
        .find(|st| st.name() == name)
        .ok_or_else(|| anyhow!("unknown stage {name:?} (plant, sensor, filter, controller)"))?;
    let tick = tick.parse().with_context(|| format!("tick in {s:?}"))?;
    Ok((stage, tick))
}

impl Sup<'_, '_> {
    /// Fires the kills and stops due right after step `k` was sent (each once).
    pub(super) fn inject_faults(&mut self, k: u64) {
        for (st, t) in self.opts.kill_at.clone() {
            if t == k && !self.faults_fired.contains(&(st, t)) {
                self.faults_fired.push((st, t));
                tracing::warn!(
                    "fault injection: SIGKILL to the {} stage at tick {k}",
                    st.name()
                );
                self.procs.signal(st, libc::SIGKILL, &self.cfg);
            }
        }
        for (st, t) in self.opts.stall_at.clone() {
            if t == k && !self.faults_fired.contains(&(st, t + (1 << 62))) {
                self.faults_fired.push((st, t + (1 << 62)));
                tracing::warn!(
                    "fault injection: SIGSTOP to the {} stage at tick {k}",
                    st.name()
                );
                self.procs.signal(st, libc::SIGSTOP, &self.cfg);
            }
        }
    }
}
