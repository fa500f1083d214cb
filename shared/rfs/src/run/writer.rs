//! The run directory: written under a temporary name beside the target and renamed into place by
//! [`RunWriter::finish`], so a failed or interrupted run never leaves a partial or corrupted directory.
//!
//! Files: `summary.json`, `ticks.csv` (one row per tick), `agents.csv` (per tick and true agent),
//! `estimates.csv` (per tick and extracted estimate), `targets.csv` (per tick and target point),
//! `timing.csv` (per-tick wall times; the only file
//! that differs between two runs of one scenario) and `scenario.toml` (the scenario as run, with
//! overrides applied).

use super::record::TickRecord;
use crate::error::{Result, RfsError};
use std::fs::{self, File};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// A directory written under a temporary name beside its destination and renamed into place by
/// [`AtomicDir::commit`]; dropped without a commit, it removes itself.
pub struct AtomicDir {
    out: PathBuf,
    tmp: PathBuf,
    committed: bool,
}

impl AtomicDir {
    /// Starts writing `out`. An existing `out` is replaced only if it holds `marker` (a previous
    /// output of the same kind) or is empty; anything else is refused so user data is never
    /// overwritten.
    pub fn create(out: &Path, marker: &str) -> Result<Self> {
        if out.exists() {
            let is_ours = out.join(marker).is_file();
            let is_empty = fs::read_dir(out)
                .map_err(|e| io_err(out, e))?
                .next()
                .is_none();
            if !(is_ours || is_empty) {
                return Err(io_err(
                    out,
                    format!(
                        "exists and is not an output directory (no {marker}); refusing to overwrite it"
                    ),
                ));
            }
        }
        let parent = match out.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        fs::create_dir_all(&parent).map_err(|e| io_err(&parent, e))?;
        let name = out
            .file_name()
            .ok_or_else(|| io_err(out, "has no directory name"))?
            .to_string_lossy()
            .into_owned();
        let tmp = parent.join(format!(".{name}.partial-{}", std::process::id()));
        if tmp.exists() {
            fs::remove_dir_all(&tmp).map_err(|e| io_err(&tmp, e))?;
        }
        fs::create_dir(&tmp).map_err(|e| io_err(&tmp, e))?;
        Ok(Self {
            out: out.to_path_buf(),
            tmp,
            committed: false,
        })
    }

    /// Where to write the files for now.
    pub fn path(&self) -> &Path {
        &self.tmp
    }

    /// Moves the directory into place (replacing a previous output).
    pub fn commit(mut self) -> Result<PathBuf> {
        if self.out.exists() {
            // Move the old output aside first so the rename below cannot fail half-way.
            let old = self.tmp.with_extension("old");
            fs::rename(&self.out, &old).map_err(|e| io_err(&self.out, e))?;
            fs::rename(&self.tmp, &self.out).map_err(|e| io_err(&self.out, e))?;
            fs::remove_dir_all(&old).map_err(|e| io_err(&old, e))?;
        } else {
            fs::rename(&self.tmp, &self.out).map_err(|e| io_err(&self.out, e))?;
        }
        self.committed = true;
        Ok(self.out.clone())
    }
}

impl Drop for AtomicDir {
    fn drop(&mut self) {
        if !self.committed {
            let _ = fs::remove_dir_all(&self.tmp);
        }
    }
}

/// Per agent id: the times and the positions it was seen at.
pub type AgentHistories = std::collections::BTreeMap<u64, (Vec<f64>, Vec<Vec<f64>>)>;

/// Streams a run's files into a temporary directory and publishes them atomically.
pub struct RunWriter {
    dir: AtomicDir,
    tmp: PathBuf,
    ticks: BufWriter<File>,
    agents: BufWriter<File>,
    estimates: BufWriter<File>,
    timing: BufWriter<File>,
    targets: BufWriter<File>,
    /// Ids tracked by position columns in ticks.csv (the initial agents).
    column_ids: Vec<u64>,
    axes: Vec<&'static str>,
    nx: usize,
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> RfsError {
    RfsError::Io {
        path: path.display().to_string(),
        problem: e.to_string(),
    }
}

impl RunWriter {
    /// Starts a run directory for `out`. `column_ids` are the agents whose positions get columns in
    /// ticks.csv; `position_indices` pick the positions out of the state; `scenario_toml` is saved.
    ///
    /// An existing `out` is replaced only if it is a previous run directory (it holds summary.json)
    /// or empty; anything else is refused so user data is never overwritten.
    pub fn create(
        out: &Path,
        column_ids: &[u64],
        position_indices: &[usize],
        nx: usize,
        scenario_toml: &str,
    ) -> Result<Self> {
        let dir = AtomicDir::create(out, "summary.json")?;
        let tmp = dir.path().to_path_buf();
        let open = |f: &str| -> Result<BufWriter<File>> {
            let p = tmp.join(f);
            Ok(BufWriter::new(File::create(&p).map_err(|e| io_err(&p, e))?))
        };
        let axes: Vec<&'static str> = ["x", "y", "z"][..position_indices.len().min(3)].to_vec();
        let mut w = Self {
            dir,
            ticks: open("ticks.csv")?,
            agents: open("agents.csv")?,
            estimates: open("estimates.csv")?,
            timing: open("timing.csv")?,
            targets: open("targets.csv")?,
            tmp,
            column_ids: column_ids.to_vec(),
            axes,
            nx,
        };
        fs::write(w.tmp.join("scenario.toml"), scenario_toml).map_err(|e| io_err(&w.tmp, e))?;
        w.write_headers(position_indices)
            .map_err(|e| io_err(&w.tmp, e))?;
        Ok(w)
    }

    fn write_headers(&mut self, position_indices: &[usize]) -> std::io::Result<()> {
        let mut h = String::from(
            "k,t,cost,control_effort,control_norm,true_count,expected_count,extracted_count,ospa,iterations",
        );
        for id in &self.column_ids {
            for a in &self.axes {
                h.push_str(&format!(",p{id}_{a}"));
            }
        }
        writeln!(self.ticks, "{h}")?;
        let state: Vec<String> = (0..self.nx).map(|i| format!("x{i}")).collect();
        let axes: Vec<String> = (0..position_indices.len())
            .map(|i| format!("p{i}"))
            .collect();
        writeln!(self.targets, "k,t,index,{}", axes.join(","))?;
        writeln!(self.agents, "k,t,id,alive,{},u0,u1,u2", state.join(","))?;
        writeln!(self.estimates, "k,t,index,{}", state.join(","))?;
        writeln!(self.timing, "k,control_ms,filter_ms")?;
        Ok(())
    }

    /// Appends one tick to every file.
    pub fn write_tick(&mut self, r: &TickRecord, position_indices: &[usize]) -> Result<()> {
        self.write_tick_io(r, position_indices)
            .map_err(|e| io_err(&self.tmp, e))
    }

    fn write_tick_io(&mut self, r: &TickRecord, pos: &[usize]) -> std::io::Result<()> {
        let mut line = format!(
            "{},{},{},{},{},{},{},{},{},{}",
            r.k,
            r.t,
            r.cost,
            r.control_effort,
            r.control_norm,
            r.agents.len(),
            r.expected_count,
            r.estimates.len(),
            r.ospa,
            r.iterations
        );
        for id in &self.column_ids {
            let agent = r.agents.iter().find(|a| a.id == *id);
            for (a, _) in self.axes.iter().enumerate() {
                match agent {
                    Some(ag) => line.push_str(&format!(",{}", ag.x[pos[a]])),
                    None => line.push(','),
                }
            }
        }
        writeln!(self.ticks, "{line}")?;
        for a in &r.agents {
            let x: Vec<String> = a.x.iter().map(|v| v.to_string()).collect();
            let mut u: Vec<String> = a.u.iter().map(|v| v.to_string()).collect();
            u.resize(3, String::new());
            writeln!(
                self.agents,
                "{},{},{},1,{},{}",
                r.k,
                r.t,
                a.id,
                x.join(","),
                u.join(",")
            )?;
        }
        for (i, e) in r.estimates.iter().enumerate() {
            let x: Vec<String> = e.iter().map(|v| v.to_string()).collect();
            writeln!(self.estimates, "{},{},{},{}", r.k, r.t, i, x.join(","))?;
        }
        for (i, p) in r.targets.iter().enumerate() {
            let x: Vec<String> = p.iter().map(|v| v.to_string()).collect();
            writeln!(self.targets, "{},{},{},{}", r.k, r.t, i, x.join(","))?;
        }
        writeln!(self.timing, "{},{},{}", r.k, r.control_ms, r.filter_ms)?;
        Ok(())
    }

    /// Every agent's time and positions so far (`position_indices` of its state), read back from
    /// agents.csv: the run keeps no per-tick history in memory, so a run of days stays flat.
    pub fn agent_histories(&mut self, position_indices: &[usize]) -> Result<AgentHistories> {
        let path = self.tmp.join("agents.csv");
        self.agents.flush().map_err(|e| io_err(&path, e))?;
        let text = fs::read_to_string(&path).map_err(|e| io_err(&path, e))?;
        let mut out: std::collections::BTreeMap<u64, (Vec<f64>, Vec<Vec<f64>>)> =
            Default::default();
        // Columns: k, t, id, alive, x0.., u0..
        for line in text.lines().skip(1) {
            let cells: Vec<&str> = line.split(',').collect();
            let num = |i: usize| {
                cells
                    .get(i)
                    .and_then(|c| c.parse::<f64>().ok())
                    .unwrap_or(f64::NAN)
            };
            let id = cells
                .get(2)
                .and_then(|c| c.parse::<u64>().ok())
                .ok_or_else(|| io_err(&path, "malformed row"))?;
            let h = out.entry(id).or_default();
            h.0.push(num(1));
            h.1.push(position_indices.iter().map(|&i| num(4 + i)).collect());
        }
        Ok(out)
    }

    /// Writes `summary.json`, flushes everything and moves the directory into place.
    pub fn finish(mut self, summary: &serde_json::Value) -> Result<PathBuf> {
        let tmp = self.tmp.clone();
        let flush = |w: &mut BufWriter<File>| w.flush().map_err(|e| io_err(&tmp, e));
        flush(&mut self.ticks)?;
        flush(&mut self.agents)?;
        flush(&mut self.estimates)?;
        flush(&mut self.timing)?;
        flush(&mut self.targets)?;
        let text = serde_json::to_string_pretty(summary).map_err(|e| io_err(&tmp, e))?;
        fs::write(tmp.join("summary.json"), text + "\n").map_err(|e| io_err(&tmp, e))?;
        drop((
            self.ticks,
            self.agents,
            self.estimates,
            self.timing,
            self.targets,
        ));
        self.dir.commit()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::record::AgentRecord;

    #[test]
    fn publishes_atomically_and_cleans_up_on_failure() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("run");
        let rec = TickRecord {
            k: 0,
            agents: vec![AgentRecord {
                id: 0,
                x: vec![1.0, 2.0, 3.0, 4.0],
                u: vec![0.0, 0.0],
            }],
            ..Default::default()
        };
        {
            let mut w = RunWriter::create(&out, &[0], &[0, 1], 4, "dt = 1").unwrap();
            w.write_tick(&rec, &[0, 1]).unwrap();
            // Dropped without finish: nothing is published, nothing is left behind.
        }
        assert!(!out.exists());
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 0);
        let mut w = RunWriter::create(&out, &[0], &[0, 1], 4, "dt = 1").unwrap();
        w.write_tick(&rec, &[0, 1]).unwrap();
        w.finish(&serde_json::json!({"ok": true})).unwrap();
        let ticks = fs::read_to_string(out.join("ticks.csv")).unwrap();
        assert!(ticks.lines().nth(1).unwrap().ends_with(",1,2"), "{ticks}");
        // A second run replaces the first; a foreign directory is refused.
        let w = RunWriter::create(&out, &[0], &[0, 1], 4, "").unwrap();
        w.finish(&serde_json::json!({"ok": 2})).unwrap();
        assert!(
            fs::read_to_string(out.join("summary.json"))
                .unwrap()
                .contains('2')
        );
        let foreign = dir.path().join("data");
        fs::create_dir(&foreign).unwrap();
        fs::write(foreign.join("precious.txt"), "x").unwrap();
        assert!(RunWriter::create(&foreign, &[], &[0], 4, "").is_err());
        assert!(foreign.join("precious.txt").exists());
    }
}
