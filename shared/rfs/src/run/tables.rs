//! The tables of a run directory ([`run_tables`]: ticks, agents, estimates, targets, timing), their
//! columns named after the model ([`Columns`]), and the formats they are written in
//! ([`TableFormat`]: [`Csv`] here; the supervisor adds Parquet with the same tables and values).

use crate::error::{Result, RfsError};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Per agent id: the times and the positions it was seen at.
pub type AgentHistories = std::collections::BTreeMap<u64, (Vec<f64>, Vec<Vec<f64>>)>;

/// The column names of a run's per-agent files, after the model (`x, y, z, vx, vy, vz`,
/// `ax, ay, az` for Clohessy-Wiltshire; see [`crate::dynamics::LinearModel::state_names`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Columns {
    /// The state's entries (agents.csv, estimates.csv).
    pub state: Vec<String>,
    /// The control's entries (agents.csv).
    pub control: Vec<String>,
    /// The positions' entries (targets.csv): the state's names at the position indices.
    pub position: Vec<String>,
    /// The estimates are a labeled filter's tracks: estimates.csv adds `label_birth`,
    /// `label_index` and `r` after `index`.
    pub labeled: bool,
}

impl Columns {
    /// The columns of `model`.
    pub fn of(model: &crate::dynamics::LinearModel) -> Self {
        let state = model.state_names();
        let position = model
            .position_indices
            .iter()
            .map(|&i| state.get(i).cloned().unwrap_or_else(|| format!("s{i}")))
            .collect();
        Self {
            control: model.control_names(),
            labeled: false,
            state,
            position,
        }
    }
}

// ---- Tables ----

/// What a table column holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ColumnKind {
    /// Whole numbers: tick, id, index, counts, iterations.
    Int,
    /// Floating-point numbers; a cell may be missing (a control the model does not have).
    Float,
}

/// One table of the run directory: its file name without extension and its columns.
#[derive(Debug, Clone, PartialEq)]
pub struct TableSpec {
    /// `ticks`, `agents`, `estimates`, `targets` or `timing`.
    pub name: &'static str,
    /// Column names and kinds, in order.
    pub columns: Vec<(String, ColumnKind)>,
}

impl TableSpec {
    /// A table whose columns start with `lead` (`k`, `t`, ids, indices: `t` is the only float
    /// among them), then `rest`.
    fn new(name: &'static str, lead: &[&str], rest: &[(&str, ColumnKind)]) -> Self {
        let kind = |c: &str| match c {
            "t" => ColumnKind::Float,
            _ => ColumnKind::Int,
        };
        let columns = lead
            .iter()
            .map(|c| (c.to_string(), kind(c)))
            .chain(rest.iter().map(|(n, k)| (n.to_string(), *k)))
            .collect();
        Self { name, columns }
    }

    fn with_floats(mut self, names: &[String]) -> Self {
        self.columns
            .extend(names.iter().map(|n| (n.clone(), ColumnKind::Float)));
        self
    }

    /// The column names.
    pub fn column_names(&self) -> Vec<&str> {
        self.columns.iter().map(|(n, _)| n.as_str()).collect()
    }

    /// Index of column `name`.
    pub fn index(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|(n, _)| n == name)
    }
}

/// One value of a table row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Cell {
    /// A whole number ([`ColumnKind::Int`]).
    Int(u64),
    /// A floating-point number ([`ColumnKind::Float`]).
    Float(f64),
    /// No value (an empty CSV cell, a Parquet null).
    Missing,
}

impl Cell {
    /// The value as f64 (NaN when missing).
    pub fn as_f64(self) -> f64 {
        match self {
            Cell::Int(v) => v as f64,
            Cell::Float(v) => v,
            Cell::Missing => f64::NAN,
        }
    }
}

/// Index of `ticks` in [`run_tables`].
pub const TICKS: usize = 0;
/// Index of `agents` in [`run_tables`].
pub const AGENTS: usize = 1;
/// Index of `estimates` in [`run_tables`].
pub const ESTIMATES: usize = 2;
/// Index of `targets` in [`run_tables`].
pub const TARGETS: usize = 3;
/// Index of `timing` in [`run_tables`].
pub const TIMING: usize = 4;

/// The tables of a run directory whose per-agent columns are `c`, whatever the file format:
/// `ticks` (per-tick scalars), `agents` (per tick and true agent: `k, t, id, alive`, the state,
/// the control), `estimates` (per tick and extracted estimate), `targets` (per tick and target
/// point) and `timing` (per-tick wall times, the only table that differs between two runs).
pub fn run_tables(c: &Columns) -> Vec<TableSpec> {
    use ColumnKind::{Float as F, Int as I};
    vec![
        TableSpec::new(
            "ticks",
            &["k", "t"],
            &[
                ("cost", F),
                ("control_effort", F),
                ("control_norm", F),
                ("true_count", I),
                ("expected_count", F),
                ("extracted_count", I),
                ("ospa", F),
                ("iterations", I),
                ("min_separation", F),
                ("min_separation_between", F),
            ],
        ),
        TableSpec::new("agents", &["k", "t", "id", "alive"], &[])
            .with_floats(&c.state)
            .with_floats(&c.control),
        if c.labeled {
            TableSpec::new(
                "estimates",
                &["k", "t", "index", "label_birth", "label_index"],
                &[("r", F)],
            )
        } else {
            TableSpec::new("estimates", &["k", "t", "index"], &[])
        }
        .with_floats(&c.state),
        TableSpec::new("targets", &["k", "t", "index"], &[]).with_floats(&c.position),
        TableSpec::new("timing", &["k"], &[("control_ms", F), ("filter_ms", F)]),
    ]
}

/// Writes one table, row by row, in the order the rows come.
pub trait TableSink: Send {
    /// Appends one row: one cell per column of the table's [`TableSpec`], of its kind.
    fn write_row(&mut self, row: &[Cell]) -> Result<()>;
    /// Completes the file (buffers, footers); no row follows.
    fn close(self: Box<Self>) -> Result<()>;
}

/// A file format for the run directory's tables: [`Csv`] here; the supervisor adds Parquet.
/// Every format holds the same tables ([`run_tables`]) and the same values.
pub trait TableFormat: Send + Sync + std::fmt::Debug {
    /// The files' extension (`csv`).
    fn extension(&self) -> &'static str;
    /// Starts the table `spec` at `path`.
    fn create(&self, path: &Path, spec: &TableSpec) -> Result<Box<dyn TableSink>>;
    /// Reads the columns `names` of the closed table `spec` at `path`, calling `row` with their
    /// cells for every row, in order.
    fn read(
        &self,
        path: &Path,
        spec: &TableSpec,
        names: &[&str],
        row: &mut dyn FnMut(&[Cell]) -> Result<()>,
    ) -> Result<()>;
}

/// Comma-separated values with a header line, no quoting; floats print in their shortest
/// round-trip form (`NaN`, `inf`), a missing cell is empty.
#[derive(Debug, Clone, Copy, Default)]
pub struct Csv;

struct CsvSink {
    path: PathBuf,
    w: BufWriter<File>,
    line: String,
}

impl TableSink for CsvSink {
    fn write_row(&mut self, row: &[Cell]) -> Result<()> {
        use std::fmt::Write as _;
        self.line.clear();
        for (i, c) in row.iter().enumerate() {
            if i > 0 {
                self.line.push(',');
            }
            // Writing into a String cannot fail.
            let _ = match c {
                Cell::Int(v) => write!(self.line, "{v}"),
                Cell::Float(v) => write!(self.line, "{v}"),
                Cell::Missing => Ok(()),
            };
        }
        self.line.push('\n');
        self.w
            .write_all(self.line.as_bytes())
            .map_err(|e| RfsError::io(&self.path, e))
    }

    fn close(mut self: Box<Self>) -> Result<()> {
        self.w.flush().map_err(|e| RfsError::io(&self.path, e))
    }
}

impl TableFormat for Csv {
    fn extension(&self) -> &'static str {
        "csv"
    }

    fn create(&self, path: &Path, spec: &TableSpec) -> Result<Box<dyn TableSink>> {
        let mut w = BufWriter::new(File::create(path).map_err(|e| RfsError::io(path, e))?);
        writeln!(w, "{}", spec.column_names().join(",")).map_err(|e| RfsError::io(path, e))?;
        Ok(Box::new(CsvSink {
            path: path.to_path_buf(),
            w,
            line: String::new(),
        }))
    }

    fn read(
        &self,
        path: &Path,
        spec: &TableSpec,
        names: &[&str],
        row: &mut dyn FnMut(&[Cell]) -> Result<()>,
    ) -> Result<()> {
        use std::io::BufRead;
        let f = File::open(path).map_err(|e| RfsError::io(path, e))?;
        let mut lines = std::io::BufReader::new(f).lines();
        let header = lines
            .next()
            .ok_or_else(|| RfsError::io(path, "empty file (no header)"))?
            .map_err(|e| RfsError::io(path, e))?;
        let header: Vec<&str> = header.split(',').collect();
        let mut want = Vec::new();
        for n in names {
            let i = header
                .iter()
                .position(|h| h == n)
                .ok_or_else(|| RfsError::io(path, format!("no column `{n}`")))?;
            let kind = spec
                .columns
                .iter()
                .find(|(c, _)| c == n)
                .map_or(ColumnKind::Float, |c| c.1);
            want.push((i, kind));
        }
        let mut cells = Vec::with_capacity(names.len());
        for (ln, line) in lines.enumerate() {
            let line = line.map_err(|e| RfsError::io(path, e))?;
            let fields: Vec<&str> = line.split(',').collect();
            if fields.len() != header.len() {
                return Err(RfsError::io(
                    path,
                    format!(
                        "line {}: {} cells, the header has {}",
                        ln + 2,
                        fields.len(),
                        header.len()
                    ),
                ));
            }
            cells.clear();
            for &(i, kind) in &want {
                let f = fields[i];
                let bad = || RfsError::io(path, format!("line {}: `{f}` is not a number", ln + 2));
                cells.push(match (f.is_empty(), kind) {
                    (true, _) => Cell::Missing,
                    (false, ColumnKind::Int) => Cell::Int(f.parse().map_err(|_| bad())?),
                    (false, ColumnKind::Float) => Cell::Float(f.parse().map_err(|_| bad())?),
                });
            }
            row(&cells)?;
        }
        Ok(())
    }
}
