//! The end of a soak: soak.json with a verdict per series, the figures, the problems found.

use super::*;

impl Soak<'_> {
    /// Writes soak.json and the figures; an error naming every problem found.
    pub(super) fn finish(mut self, ended: &str) -> Result<()> {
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
        let cols = read_csv_columns(&self.a.out.join(file))?;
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
