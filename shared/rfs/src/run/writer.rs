//! The run directory: written under a temporary name beside the target and renamed into place by
//! [`RunWriter::finish`], so a failed or interrupted run never leaves a partial or corrupted directory.
//!
//! Files: `summary.json`, `ticks.csv` (one row per tick), `agents.csv` (per tick and true agent),
//! `estimates.csv` (per tick and extracted estimate), `targets.csv` (per tick and target point),
//! `timing.csv` (per-tick wall times; the only file
//! that differs between two runs of one scenario), `scenario.toml` (the scenario as run, with
//! overrides applied) and [`MANIFEST`](super::output_dir::MANIFEST) (what wrote the directory and which files). The tables
//! ([`run_tables`]) go through a [`TableFormat`]: [`Csv`] by default; another format (the
//! supervisor's Parquet) writes the same tables and values as `ticks.parquet` and so on. The
//! digest and `summary.json` do not depend on the format.
//!
//! Output directories are [`super::output_dir`]'s, the tables [`super::tables`]'s.

use super::output_dir::{AtomicDir, OutputKind};
use super::record::TickRecord;
use super::tables::{
    AGENTS, AgentHistories, Cell, Columns, Csv, ESTIMATES, TARGETS, TICKS, TIMING, TableFormat,
    TableSink, TableSpec, run_tables,
};
use crate::error::{Result, RfsError};
use std::fs;
use std::path::{Path, PathBuf};

/// Streams a run's tables (in any [`TableFormat`]) into a temporary directory and publishes
/// them atomically.
pub struct RunWriter {
    dir: AtomicDir,
    tmp: PathBuf,
    format: std::sync::Arc<dyn TableFormat>,
    specs: Vec<TableSpec>,
    /// One sink per table of `specs`; `None` once closed.
    sinks: Option<Vec<Box<dyn TableSink>>>,
    row: Vec<Cell>,
    nx: usize,
    nu: usize,
    npos: usize,
    labeled: bool,
}

impl RunWriter {
    /// Starts a run directory for `out` whose per-agent files have the `columns`, as CSV;
    /// `scenario_toml` is saved. See [`RunWriter::create_as`].
    pub fn create(out: &Path, columns: &Columns, scenario_toml: &str) -> Result<Self> {
        Self::create_as(out, columns, scenario_toml, std::sync::Arc::new(Csv))
    }

    /// Starts a run directory for `out` whose tables ([`run_tables`]) are written in `format`;
    /// `scenario_toml` is saved. ticks holds per-tick scalars only, so its width does not grow
    /// with the swarm; every per-agent value is in agents (estimates, targets).
    ///
    /// An existing `out` is replaced only if it is empty or a previous run directory by its
    /// manifest (see the module docs); anything else is refused so user data is never touched.
    pub fn create_as(
        out: &Path,
        columns: &Columns,
        scenario_toml: &str,
        format: std::sync::Arc<dyn TableFormat>,
    ) -> Result<Self> {
        let dir = AtomicDir::create(out, OutputKind::Run)?;
        let tmp = dir.path().to_path_buf();
        let specs = run_tables(columns);
        let ext = format.extension();
        let sinks = specs
            .iter()
            .map(|spec| format.create(&tmp.join(format!("{}.{ext}", spec.name)), spec))
            .collect::<Result<Vec<_>>>()?;
        fs::write(tmp.join("scenario.toml"), scenario_toml).map_err(|e| RfsError::io(&tmp, e))?;
        Ok(Self {
            dir,
            tmp,
            format,
            specs,
            sinks: Some(sinks),
            row: Vec::new(),
            nx: columns.state.len(),
            nu: columns.control.len(),
            npos: columns.position.len(),
            labeled: columns.labeled,
        })
    }

    /// Appends one tick to every table.
    pub fn write_tick(&mut self, r: &TickRecord) -> Result<()> {
        let Some(sinks) = self.sinks.as_mut() else {
            return Err(RfsError::io(
                &self.tmp,
                format!(
                    "tick {}: the run's tables are closed (no tick follows agent_histories)",
                    r.k
                ),
            ));
        };
        let row = &mut self.row;
        let (k, t) = (Cell::Int(r.k), Cell::Float(r.t));
        let count = |n: usize| Cell::Int(n as u64);
        // `values` padded (or cut) to `n` cells: a missing control is an empty cell.
        let fill = |row: &mut Vec<Cell>, values: &[f64], n: usize| {
            row.extend((0..n).map(|i| values.get(i).map_or(Cell::Missing, |v| Cell::Float(*v))));
        };
        row.clear();
        row.extend([
            k,
            t,
            Cell::Float(r.cost),
            Cell::Float(r.control_effort),
            Cell::Float(r.control_norm),
            count(r.agents.len()),
            Cell::Float(r.expected_count),
            count(r.estimates.len()),
            Cell::Float(r.ospa),
            Cell::Int(r.iterations),
            Cell::Float(r.min_separation),
            Cell::Float(r.min_separation_between),
        ]);
        sinks[TICKS].write_row(row)?;
        for a in &r.agents {
            row.clear();
            row.extend([k, t, Cell::Int(a.id), Cell::Int(1)]);
            fill(row, &a.x, self.nx);
            fill(row, &a.u, self.nu);
            sinks[AGENTS].write_row(row)?;
        }
        for (i, e) in r.estimates.iter().enumerate() {
            row.clear();
            row.extend([k, t, count(i)]);
            if self.labeled {
                match (r.labels.get(i), r.existence.get(i)) {
                    (Some(l), Some(e)) => {
                        row.extend([Cell::Int(l[0]), Cell::Int(l[1]), Cell::Float(*e)])
                    }
                    _ => row.extend([Cell::Missing; 3]),
                }
            }
            fill(row, e, self.nx);
            sinks[ESTIMATES].write_row(row)?;
        }
        for (i, p) in r.targets.iter().enumerate() {
            row.clear();
            row.extend([k, t, count(i)]);
            fill(row, p, self.npos);
            sinks[TARGETS].write_row(row)?;
        }
        row.clear();
        row.extend([k, Cell::Float(r.control_ms), Cell::Float(r.filter_ms)]);
        sinks[TIMING].write_row(row)
    }

    /// Completes every table's file; no tick can be written after this.
    fn close_tables(&mut self) -> Result<()> {
        if let Some(sinks) = self.sinks.take() {
            for s in sinks {
                s.close()?;
            }
        }
        Ok(())
    }

    /// Every agent's time and positions (`position_indices` of its state), read back from the
    /// agents table: the run keeps no per-tick history in memory, so a run of days stays flat.
    /// Completes the tables first: no tick can be written after this.
    pub fn agent_histories(&mut self, position_indices: &[usize]) -> Result<AgentHistories> {
        self.close_tables()?;
        let spec = &self.specs[AGENTS];
        // Columns: k, t, id, alive, the state, the control.
        let mut names = vec!["t", "id"];
        for &i in position_indices {
            if i >= self.nx {
                return Err(RfsError::dimension("position index", self.nx, i));
            }
            names.push(spec.columns[4 + i].0.as_str());
        }
        let path = self
            .tmp
            .join(format!("{}.{}", spec.name, self.format.extension()));
        let mut out = AgentHistories::new();
        self.format.read(&path, spec, &names, &mut |cells| {
            let Cell::Int(id) = cells[1] else {
                return Err(RfsError::io(&path, "a row without an agent id"));
            };
            let h = out.entry(id).or_default();
            h.0.push(cells[0].as_f64());
            h.1.push(cells[2..].iter().map(|c| c.as_f64()).collect());
            Ok(())
        })?;
        Ok(out)
    }

    /// Writes `summary.json`, completes every table and moves the directory into place.
    pub fn finish(mut self, summary: &serde_json::Value) -> Result<PathBuf> {
        self.close_tables()?;
        let tmp = self.tmp.clone();
        let text = serde_json::to_string_pretty(summary).map_err(|e| RfsError::io(&tmp, e))?;
        fs::write(tmp.join("summary.json"), text + "\n").map_err(|e| RfsError::io(&tmp, e))?;
        self.dir.commit()
    }
}
