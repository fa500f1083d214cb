//! Stepping the stages: granting ticks, ringing the first stage, filing done reports, waiting
//! for a tick's reports and collecting its outputs.

use super::*;

impl Sup<'_, '_> {
    /// Rings the doorbells of `stages`.
    pub(super) fn ring(&self, stages: &[StageId]) -> Result<()> {
        for st in stages {
            self.ringers[*st as usize].notify().map_err(|e| {
                anyhow!("{}: notify failed ({e:?})", self.bells[*st as usize].name())
            })?;
        }
        Ok(())
    }

    pub(super) fn next_seq(&mut self) -> u64 {
        self.seq += 1;
        self.seq
    }

    /// Checks that a done report answering `what` `k` (its sequence number matched) is for
    /// tick `k` and did not fail.
    pub(super) fn accept_report(&self, r: &DoneReport, what: &str, k: u64) -> Result<()> {
        let name = StageId::from_code(r.stage).map_or("unknown", StageId::name);
        if r.tick != k {
            bail!(
                "{}: {name} answered {what} {k} with tick {}",
                self.ports.done.name(),
                r.tick
            );
        }
        if r.status == DoneStatus::Failed as u32 {
            bail!(
                "the {name} stage failed at {what} {k} (its message is above); no run directory was written"
            );
        }
        Ok(())
    }

    /// Starts a loop collecting done reports: heartbeats older than now do not count as
    /// silence.
    pub(super) fn report_wait(&mut self) -> ReportWait {
        let started = Instant::now();
        for t in &mut self.last_heartbeat {
            *t = (*t).max(started);
        }
        ReportWait {
            started,
            quick: Duration::from_micros(25),
            next_note: started + Duration::from_secs(10),
        }
    }

    /// Waits for the done reports answering `expect[stage]` (sequence numbers; 0: nothing
    /// expected from the stage). Detects dead and stalled stages.
    pub(super) fn await_done(
        &mut self,
        what: &str,
        k: u64,
        expect: [u64; StageId::COUNT],
    ) -> Result<[Option<DoneReport>; StageId::COUNT], ExchangeFailure> {
        self.await_done_for(what, k, expect, Duration::MAX)
    }

    /// [`Sup::await_done`] giving up with an error after `limit`.
    pub(super) fn await_done_for(
        &mut self,
        what: &str,
        k: u64,
        expect: [u64; StageId::COUNT],
        limit: Duration,
    ) -> Result<[Option<DoneReport>; StageId::COUNT], ExchangeFailure> {
        let mut got: [Option<DoneReport>; StageId::COUNT] = [None; StageId::COUNT];
        let mut wait = self.report_wait();
        let started = wait.started;
        // While stages start (their hello), only an exit counts: a stage that has not connected
        // yet has no node and sends no heartbeat.
        let starting = k == wire::stage::HELLO;
        loop {
            while let Some(r) = self.ports.done.try_recv()? {
                let (st, _) =
                    check_done(self.ports.done.name(), &r, &Expect::any_tick(self.run.0))?;
                if r.seq != expect[st as usize] || expect[st as usize] == 0 {
                    continue; // an answer to an abandoned command
                }
                self.accept_report(&r, what, k)?;
                got[st as usize] = Some(r);
            }
            let missing: Vec<StageId> = StageId::ALL
                .into_iter()
                .filter(|st| expect[*st as usize] != 0 && got[*st as usize].is_none())
                .collect();
            if missing.is_empty() {
                // Stages a tick does not wait on are looked after too.
                if self.last_check.elapsed() >= HEALTH_PERIOD {
                    self.health(&[], starting)?;
                }
                return Ok(got);
            }
            // Restore and start answers wake the supervisor; should one of a set still be missing
            // once another is in, poll briefly.
            let polling = got.iter().any(Option::is_some);
            self.wait_for_reports(what, k, &missing, starting, polling, &mut wait)?;
            if started.elapsed() > limit {
                let names: Vec<&str> = missing.iter().map(|st| st.name()).collect();
                return Err(ExchangeFailure::Fatal(anyhow!(
                    "{what}: no answer from {} within {limit:?}",
                    names.join(", ")
                )));
            }
        }
    }

    /// One wait of a loop collecting done reports for `what` `k`: until the done listener fires,
    /// a short poll ends (`polling`: a report of the set is in, the rest must be close), or the
    /// health period ends. Then looks for dead and stalled stages among `missing` when that is
    /// due, and says every 10 s what it still waits for.
    pub(super) fn wait_for_reports(
        &mut self,
        what: &str,
        k: u64,
        missing: &[StageId],
        starting: bool,
        polling: bool,
        wait: &mut ReportWait,
    ) -> Result<(), ExchangeFailure> {
        let timeout = if polling {
            wait.quick = (wait.quick * 2).min(HEALTH_PERIOD);
            wait.quick
        } else {
            HEALTH_PERIOD
                .saturating_sub(self.last_check.elapsed())
                .max(Duration::from_micros(50))
        };
        match self.done_wait.wait(timeout)? {
            Wake::Ready(_) => return Ok(()),
            Wake::Interrupted => {
                return Err(ExchangeFailure::Fatal(anyhow!("{}", stopped_by("SIGINT"))));
            }
            Wake::Terminated => {
                return Err(ExchangeFailure::Fatal(anyhow!("{}", stopped_by("SIGTERM"))));
            }
            Wake::TimedOut if self.last_check.elapsed() < HEALTH_PERIOD => return Ok(()),
            Wake::TimedOut => {}
        }
        self.health(missing, starting)?;
        let now = Instant::now();
        if now >= wait.next_note {
            wait.next_note = now + Duration::from_secs(10);
            let names: Vec<&str> = missing.iter().map(|st| st.name()).collect();
            tracing::warn!(
                "{what} {k}: still waiting for {} after {:.0} s",
                names.join(", "),
                wait.started.elapsed().as_secs_f64()
            );
        }
        Ok(())
    }

    /// The stage that reads the truth first (and so begins a tick).
    pub(super) fn first_stage(&self) -> StageId {
        wire::topology::first_stage(self.perfect)
    }

    /// The stages a tick steps (see [`wire::topology::stepped`]).
    pub(super) fn stepped(&self) -> impl Iterator<Item = StageId> + use<> {
        wire::topology::stepped(self.perfect)
    }

    /// Grants the steps up to `limit` (at most the run's last tick) that are not granted yet.
    pub(super) fn grant_upto(&mut self, limit: u64) -> Result<()> {
        let last = self.s.spec.steps as u64;
        while self.next_grant <= limit.min(last) {
            self.send_step(self.next_grant)?;
            self.next_grant += 1;
        }
        Ok(())
    }

    pub(super) fn send_step(&mut self, k: u64) -> Result<()> {
        if !self.opts.tick_delay.is_zero() {
            std::thread::sleep(self.opts.tick_delay);
        }
        let last = self.s.spec.steps as u64;
        let seq = self.next_seq();
        let mut cmd = StepCommand::new(self.run.0, k, StepKind::Step);
        cmd.seq = seq;
        cmd.arg = self.stepped().map(|st| 1u64 << st as u64).sum();
        // The supervisor wakes on the plant's done of every half window (and of the last tick);
        // it collects the ticks in between without a wake-up.
        let half = (self.window / 2).max(1);
        if k.is_multiple_of(half) || k == last {
            cmd.arg |= STEP_WAKE;
        }
        self.ports.step.send(&cmd)?;
        self.in_flight.push_back(InFlight {
            tick: k,
            seq,
            sent: Instant::now(),
            got: [None; StageId::COUNT],
        });
        // The truth of tick k is out once the plant finished tick k - 1 (or restored to k). If it
        // did before this step existed, nobody woke the truth's reader: do it now. Otherwise the
        // plant wakes it (it looks for the next step before its done report) or, if it looked
        // too early, `drain_dones` does when that report arrives. At tick 0 the plant publishes
        // the truth on this step.
        self.drain_dones()?;
        if k == 0 {
            self.ring(&[StageId::Plant, self.first_stage()])?;
        } else if self.plant_done_through == Some(k - 1) && !self.plant_woke_next {
            // The plant finished tick k - 1 before this step existed and woke nobody.
            self.ring(&[self.first_stage()])?;
        }
        self.inject_faults(k);
        Ok(())
    }

    /// Files every done report that has arrived under the granted tick it answers; reports
    /// answering nothing in flight (an abandoned attempt, a start) are dropped.
    pub(super) fn drain_dones(&mut self) -> Result<()> {
        while let Some(r) = self.ports.done.try_recv()? {
            let (st, _) = check_done(self.ports.done.name(), &r, &Expect::any_tick(self.run.0))?;
            let Some(i) = self.in_flight.iter().position(|f| f.seq == r.seq) else {
                continue;
            };
            self.accept_report(&r, "tick", self.in_flight[i].tick)?;
            self.in_flight[i].got[st as usize] = Some(r);
            if st == StageId::Plant {
                self.plant_done_through = Some(r.tick);
                self.plant_woke_next = r.flags & DONE_WOKE_NEXT != 0;
                // The next step was granted before the plant looked for it: wake its reader.
                if !self.plant_woke_next && self.next_grant > r.tick + 1 {
                    self.ring(&[self.first_stage()])?;
                }
            }
        }
        Ok(())
    }

    /// Waits until every stepped stage has answered tick `k`, the oldest tick in flight.
    /// Detects dead and stalled stages.
    pub(super) fn pump(&mut self, k: u64) -> Result<[DoneReport; StageId::COUNT], ExchangeFailure> {
        let mut wait = self.report_wait();
        let stepped: Vec<StageId> = self.stepped().collect();
        loop {
            self.drain_dones()?;
            let got = self
                .in_flight
                .front()
                .filter(|f| f.tick == k)
                .ok_or_else(|| ExchangeFailure::Fatal(anyhow!("tick {k} was not granted")))?
                .got;
            let missing: Vec<StageId> = stepped
                .iter()
                .copied()
                .filter(|st| got[*st as usize].is_none())
                .collect();
            if missing.is_empty() {
                // Stages a tick does not wait on are looked after too.
                if self.last_check.elapsed() >= HEALTH_PERIOD {
                    self.health(&[], false)?;
                }
                // An unstepped stage's report stays zero (latency 0 in the monitor's feed).
                return Ok(got.map(Option::unwrap_or_default));
            }
            // The plant's done wakes the supervisor at the ticks that ask for it; the others'
            // reports are in before the wake-up that leads to it. Should one still be missing
            // once the plant's is in, poll briefly.
            let polling = got[StageId::Plant as usize].is_some();
            self.wait_for_reports("tick", k, &missing, false, polling, &mut wait)?;
        }
    }

    /// Runs tick `k` (the oldest in flight) to completion, restarting, restoring and granting
    /// again from `k` on faults.
    pub(super) fn complete_tick(&mut self, k: u64) -> Result<[DoneReport; StageId::COUNT]> {
        loop {
            match self.pump(k) {
                Ok(d) => return Ok(d),
                Err(ExchangeFailure::Stages(f)) => self.restart(k, f)?,
                Err(ExchangeFailure::Fatal(e)) => return Err(e),
            }
            // Restore everyone to the state before tick k, then redo from there.
            loop {
                match self.restore_all(k) {
                    Ok(()) => break,
                    Err(ExchangeFailure::Stages(f)) => self.restart(k, f)?,
                    Err(ExchangeFailure::Fatal(e)) => return Err(e),
                }
            }
            self.grant_upto(k + self.window - 1)?;
        }
    }

    /// Reads the outputs of tick `k` (all done reports are in, so every sample is there).
    pub(super) fn collect(&mut self, k: u64, mix: &mut Mixture) -> Result<CollectedTick> {
        let run = self.run.0;
        let missing = |topic: &str| {
            anyhow!("{topic}: no sample for tick {k} although its writer reported done")
        };
        let p = self.ports;
        let s = recv_tick(&p.truth, run, k)?.ok_or_else(|| missing(p.truth.name()))?;
        let truth = read_agents(s.user_header(), s.payload());
        drop(s);
        let s = recv_tick(&p.mixture, run, k)?.ok_or_else(|| missing(p.mixture.name()))?;
        read_mixture_into(
            p.mixture.name(),
            s.user_header(),
            s.payload(),
            &Expect::tick(run, k),
            mix,
        )?;
        drop(s);
        let s = recv_tick(&p.estimates, run, k)?.ok_or_else(|| missing(p.estimates.name()))?;
        let points = read_points(s.user_header(), s.payload());
        let labels = wire::convert::read_labels(s.payload());
        drop(s);
        let s = recv_tick(&p.controls, run, k)?.ok_or_else(|| missing(p.controls.name()))?;
        let controls = read_controls(s.user_header(), s.payload());
        drop(s);
        // Snapshots of the state after tick k and of ticks still in flight (held until their
        // tick is collected).
        while let Some(s) = p.snapshot.try_recv_raw()? {
            let h = *s.user_header();
            if h.tick <= k {
                continue; // from an abandoned attempt
            }
            validate(
                p.snapshot.name(),
                &h,
                s.payload(),
                &Expect::tick(run, h.tick),
            )?;
            let st = StageId::from_code(h.flags)
                .ok_or_else(|| anyhow!("{}: unknown stage code {}", p.snapshot.name(), h.flags))?;
            self.snaps.entry(h.tick).or_default()[st as usize] = Some(s.payload().to_vec());
        }
        if let Some(after_k) = self.snaps.remove(&(k + 1)) {
            for (c, b) in self.committed.iter_mut().zip(after_k) {
                if let Some(b) = b {
                    *c = Some(b);
                }
            }
        }
        self.prev_controls.clone_from(&controls);
        Ok((truth, points, controls, labels))
    }
}
