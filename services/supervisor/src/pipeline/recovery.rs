//! Health and recovery: heartbeats, dead and stalled stages, restarts and restoring every stage
//! to the last completed tick.

use super::*;

impl Sup<'_, '_> {
    pub(super) fn drain_heartbeats(&mut self) -> Result<(), ExchangeFailure> {
        let now = Instant::now();
        let hb = &mut self.last_heartbeat;
        self.ports
            .heartbeat
            .try_wait(|a| {
                let v = a.id.as_value();
                if v >= EVENT_HEARTBEAT
                    && let Some(st) = StageId::from_code((v - EVENT_HEARTBEAT) as u32)
                {
                    hb[st as usize] = now;
                }
            })
            .map(|_| ())
            .map_err(|e| ExchangeFailure::Fatal(anyhow!("heartbeat listener: {e:?}")))
    }

    /// Looks for dead stages (any) and, while a wait is on (`missing`: the stages it waits on),
    /// stalled ones: any stage, not only those waited on, since a stage can wait on another's
    /// output (a plant waiting on the controls of a remote controller whose link has stalled
    /// reports nothing, while the stalled one is not what the tick waits on).
    pub(super) fn health(
        &mut self,
        missing: &[StageId],
        starting: bool,
    ) -> Result<(), ExchangeFailure> {
        self.last_check = Instant::now();
        // Late-joining monitors get the run info.
        let _ = self.ports.info.update_connections();
        let mut faults = Vec::new();
        for st in StageId::ALL {
            if let Some(why) = self.procs.exited(st) {
                faults.push((st, why));
            }
        }
        if self.opts.attach && !starting {
            for n in dead_nodes(&self.cfg)? {
                if let Some(st) = StageId::ALL
                    .into_iter()
                    .find(|st| n.name == st.name() || n.name == format!("{}-heartbeat", st.name()))
                    && !faults.iter().any(|f| f.0 == st)
                {
                    faults.push((st, "its node is dead".into()));
                }
            }
        }
        self.drain_heartbeats()?;
        let now = Instant::now();
        let watched: &[StageId] = if starting || missing.is_empty() {
            &[]
        } else {
            &StageId::ALL
        };
        for &st in watched {
            let quiet = now.duration_since(self.last_heartbeat[st as usize]);
            if quiet > self.opts.stall_timeout && !faults.iter().any(|f| f.0 == st) {
                faults.push((
                    st,
                    format!(
                        "stalled: no heartbeat for {:.0} ms",
                        quiet.as_secs_f64() * 1e3
                    ),
                ));
            }
        }
        if faults.is_empty() {
            Ok(())
        } else {
            Err(ExchangeFailure::Stages(faults))
        }
    }

    /// Restarts the faulty stages: kill, clean up, respawn, barrier.
    pub(super) fn restart(&mut self, k: u64, faults: Vec<(StageId, String)>) -> Result<()> {
        let mut pending = faults;
        let started = Instant::now();
        loop {
            for (st, why) in &pending {
                let i = *st as usize;
                if self.procs.deterministic[i] {
                    // Give the forwarding thread a moment to pass on the stage's last words.
                    std::thread::sleep(Duration::from_millis(50));
                    let said = self.procs.last_line[i]
                        .lock()
                        .map(|l| l.clone())
                        .unwrap_or_default();
                    return Err(anyhow::Error::new(NotRetried(format!(
                        "the {} stage failed at tick {k} in a way a restart would repeat ({why}): {said}; not retried, no run directory was written",
                        st.name()
                    ))));
                }
                self.procs.restarts[i] += 1;
                let msg = format!(
                    "tick {k}: the {} stage {why}; restart {} of at most {}",
                    st.name(),
                    self.procs.restarts[i],
                    self.opts.max_restarts
                );
                tracing::warn!("{msg}");
                self.events.push(msg);
                if self.procs.restarts[i] > self.opts.max_restarts {
                    bail!(
                        "the {} stage failed {} times (last at tick {k}: {why}); giving up after --max-restarts {}",
                        st.name(),
                        self.procs.restarts[i],
                        self.opts.max_restarts
                    );
                }
                self.procs.kill(*st, &self.cfg);
            }
            // The killed processes' nodes are dead now: remove what they left behind.
            let deadline = Instant::now() + Duration::from_secs(5);
            loop {
                let cleaned = cleanup_dead_nodes(&self.cfg)?;
                let left = dead_nodes(&self.cfg)?;
                if left.is_empty() || Instant::now() > deadline {
                    tracing::debug!("cleaned {} dead nodes", cleaned.len());
                    break;
                }
                std::thread::sleep(Duration::from_millis(5));
            }
            for (st, _) in &pending {
                self.procs.spawn(*st)?;
                self.last_heartbeat[*st as usize] = Instant::now();
            }
            let stages: Vec<StageId> = pending.iter().map(|p| p.0).collect();
            match self.connect(&stages) {
                Ok(_) => {
                    // `supervisor soak` reads this line: how long a restart takes, against
                    // its kill interval.
                    let names: Vec<&str> = stages.iter().map(|s| s.name()).collect();
                    tracing::info!(
                        "tick {k}: restarted {} in {:.0} ms",
                        names.join(", "),
                        started.elapsed().as_secs_f64() * 1e3
                    );
                    return Ok(());
                }
                Err(ExchangeFailure::Stages(f)) => pending = f,
                Err(ExchangeFailure::Fatal(e)) => return Err(e),
            }
        }
    }

    /// Restores every stage to the state before tick `k`.
    pub(super) fn restore_all(&mut self, k: u64) -> Result<(), ExchangeFailure> {
        // Forget what the abandoned attempt left.
        while self.ports.done.try_recv()?.is_some() {}
        while self.ports.truth.try_recv_raw()?.is_some() {}
        while self.ports.snapshot.try_recv_raw()?.is_some() {}
        self.snaps.clear();
        self.in_flight.clear();
        self.next_grant = k;
        // The plant announces truth(k) on its restore: the step of k must wake its reader.
        self.plant_done_through = k.checked_sub(1);
        self.plant_woke_next = false;
        for st in StageId::ALL {
            let prev: &[f64] = if st == StageId::Filter {
                &self.prev_controls
            } else {
                &[]
            };
            let state = self.committed[st as usize].as_deref().unwrap_or(&[]);
            let blob = encode_restore(prev, state);
            let mut h = Header::new(self.run.0, k, 1, blob.len());
            h.flags = st as u32;
            self.ports.restore.publish_slice(h, &blob)?;
        }
        // One command for every stage (arg 0): each finds its own blob.
        let seq = self.next_seq();
        let mut cmd = StepCommand::new(self.run.0, k, StepKind::Restore);
        cmd.seq = seq;
        self.ports.step.send(&cmd)?;
        self.ring(&StageId::ALL)?;
        self.await_done("restore for tick", k, [seq; StageId::COUNT])
            .map(|_| ())
    }
}
