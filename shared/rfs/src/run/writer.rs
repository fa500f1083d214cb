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

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::run::record::AgentRecord;
    use crate::run::tables::ColumnKind;

    /// The message of an error `r` must be.
    pub(crate) fn err_of<T>(r: Result<T>) -> String {
        match r {
            Ok(_) => panic!("expected an error"),
            Err(e) => e.to_string(),
        }
    }

    pub(crate) fn cols() -> Columns {
        Columns::of(&crate::dynamics::double_integrator(1.0).unwrap())
    }

    #[test]
    fn columns_are_named_after_the_model() {
        let di = cols();
        assert_eq!(di.state, ["x", "y", "vx", "vy"]);
        assert_eq!(di.control, ["ax", "ay"]);
        assert_eq!(di.position, ["x", "y"]);
        let cw = Columns::of(&crate::dynamics::clohessy_wiltshire(0.001, 30.0).unwrap());
        assert_eq!(cw.state, ["x", "y", "z", "vx", "vy", "vz"]);
        assert_eq!(cw.control, ["ax", "ay", "az"]);
        let cv = Columns::of(&crate::dynamics::constant_velocity(1.0).unwrap());
        assert_eq!(cv.state, ["x", "vx", "y", "vy"]);
        assert_eq!(cv.position, ["x", "y"]);
    }

    #[test]
    fn every_format_gets_the_same_tables() {
        let t = run_tables(&cols());
        let names: Vec<&str> = t.iter().map(|s| s.name).collect();
        assert_eq!(names, ["ticks", "agents", "estimates", "targets", "timing"]);
        assert_eq!(
            t[AGENTS].column_names(),
            ["k", "t", "id", "alive", "x", "y", "vx", "vy", "ax", "ay"]
        );
        let kinds: String = t[TICKS]
            .columns
            .iter()
            .map(|(_, k)| if *k == ColumnKind::Int { 'i' } else { 'f' })
            .collect();
        assert_eq!(kinds, "iffffifififf");
        assert_eq!(t[TARGETS].column_names(), ["k", "t", "index", "x", "y"]);
        assert_eq!(t[TIMING].index("filter_ms"), Some(2));
    }

    #[test]
    fn csv_reads_back_what_it_wrote_and_names_what_is_wrong() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("agents.csv");
        let spec = &run_tables(&cols())[AGENTS];
        let mut sink = Csv.create(&p, spec).unwrap();
        let f = Cell::Float;
        let row = [
            Cell::Int(3),
            f(0.1 + 0.2),
            Cell::Int(u64::MAX),
            Cell::Int(1),
            f(f64::NAN),
            f(f64::NEG_INFINITY),
            f(-0.0),
            f(2.5e-7),
            f(2.5),
            Cell::Missing,
        ];
        sink.write_row(&row).unwrap();
        sink.close().unwrap();
        let text = fs::read_to_string(&p).unwrap();
        assert_eq!(
            text.lines().nth(1),
            Some("3,0.30000000000000004,18446744073709551615,1,NaN,-inf,-0,0.00000025,2.5,")
        );
        let mut back = Vec::new();
        Csv.read(&p, spec, &spec.column_names(), &mut |c| {
            back.push(c.to_vec());
            Ok(())
        })
        .unwrap();
        assert_eq!(back.len(), 1);
        let bits = |c: &Cell| match c {
            Cell::Float(v) => Some(v.to_bits()),
            _ => None,
        };
        assert!(back[0].iter().zip(&row).all(|(a, b)| match (a, b) {
            (Cell::Float(_), Cell::Float(_)) => bits(a) == bits(b),
            _ => a == b,
        }));
        let e = err_of(Csv.read(&p, spec, &["k", "nope"], &mut |_| Ok(())));
        assert!(
            e.contains("no column `nope`") && e.contains("agents.csv"),
            "{e}"
        );
        fs::write(&p, format!("{}\n1,2\n", spec.column_names().join(","))).unwrap();
        let e = err_of(Csv.read(&p, spec, &["k"], &mut |_| Ok(())));
        assert!(e.contains("line 2: 2 cells"), "{e}");
    }

    #[test]
    fn no_tick_follows_the_histories() {
        let dir = tempfile::tempdir().unwrap();
        let rec = |k: u64| TickRecord {
            k,
            t: k as f64,
            agents: vec![AgentRecord {
                id: 5,
                x: vec![1.0 + k as f64, 2.0, 3.0, 4.0],
                u: vec![0.5],
            }],
            ..Default::default()
        };
        let mut w = RunWriter::create(&dir.path().join("run"), &cols(), "").unwrap();
        w.write_tick(&rec(0)).unwrap();
        w.write_tick(&rec(1)).unwrap();
        let h = w.agent_histories(&[0, 1]).unwrap();
        assert_eq!(
            h[&5],
            (vec![0.0, 1.0], vec![vec![1.0, 2.0], vec![2.0, 2.0]])
        );
        let e = err_of(w.write_tick(&rec(2)));
        assert!(e.contains("tick 2") && e.contains("closed"), "{e}");
        assert!(err_of(w.agent_histories(&[4])).contains("position index"));
        w.finish(&serde_json::json!({})).unwrap();
        // The missing control is an empty cell.
        let agents = fs::read_to_string(dir.path().join("run/agents.csv")).unwrap();
        assert!(
            agents.lines().nth(1).unwrap().ends_with(",0.5,"),
            "{agents}"
        );
    }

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
            let mut w = RunWriter::create(&out, &cols(), "dt = 1").unwrap();
            w.write_tick(&rec).unwrap();
            // Dropped without finish: nothing is published, nothing is left behind.
        }
        assert!(!out.exists());
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 0);
        let mut w = RunWriter::create(&out, &cols(), "dt = 1").unwrap();
        w.write_tick(&rec).unwrap();
        w.finish(&serde_json::json!({"ok": true})).unwrap();
        // ticks.csv: per-tick scalars only, whatever the swarm; the agent is in agents.csv.
        let ticks = fs::read_to_string(out.join("ticks.csv")).unwrap();
        assert!(ticks.lines().all(|l| l.split(',').count() == 12), "{ticks}");
        let agents = fs::read_to_string(out.join("agents.csv")).unwrap();
        let lines: Vec<&str> = agents.lines().collect();
        assert_eq!(lines[0], "k,t,id,alive,x,y,vx,vy,ax,ay");
        assert!(lines[1].ends_with(",1,1,2,3,4,0,0"), "{agents}");
        // A second run replaces the first; a foreign directory is refused.
        let w = RunWriter::create(&out, &cols(), "").unwrap();
        w.finish(&serde_json::json!({"ok": 2})).unwrap();
        assert!(
            fs::read_to_string(out.join("summary.json"))
                .unwrap()
                .contains('2')
        );
        let foreign = dir.path().join("data");
        fs::create_dir(&foreign).unwrap();
        fs::write(foreign.join("precious.txt"), "x").unwrap();
        assert!(RunWriter::create(&foreign, &cols(), "").is_err());
        assert!(foreign.join("precious.txt").exists());
    }
}
