//! `--format parquet`: the run directory's tables ([`rfs::run::tables::run_tables`]) as Apache
//! Parquet files, `ticks.parquet`, `agents.parquet`, ... with the same columns and values as the
//! CSV files, for pandas (pyarrow) and polars.
//!
//! Written with the `parquet` crate's low-level column writer (no Arrow): whole numbers are
//! `INT64`, floats `DOUBLE` (optional: a missing control is a null, as an empty CSV cell is),
//! Snappy-compressed, in row groups of at most [`ROW_GROUP_CELLS`] cells, so the writer's memory
//! stays bounded whatever the swarm and the run's length. The digest and summary.json do not depend
//! on the format: they are made from the tick records, never from the files.

use ::parquet::basic::{Compression, Repetition, Type as PhysicalType};
use ::parquet::column::reader::ColumnReader;
use ::parquet::data_type::{DoubleType, Int64Type};
use ::parquet::errors::ParquetError;
use ::parquet::file::properties::WriterProperties;
use ::parquet::file::reader::FileReader;
use ::parquet::file::serialized_reader::SerializedFileReader;
use ::parquet::file::writer::SerializedFileWriter;
use ::parquet::schema::types::Type;
use rfs::error::{Result, RfsError};
use rfs::run::tables::{Cell, ColumnKind, Csv, TableFormat, TableSink, TableSpec};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Cells (rows times columns) buffered before a row group is written: 2^20 cells, 8 MiB of
/// values (about 80,000 rows of a 13-column agents table, eight ticks at 10,000 agents).
pub const ROW_GROUP_CELLS: usize = 1 << 20;

/// The file format of a run directory's tables (`supervisor run --format`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Format {
    /// Comma-separated values (`ticks.csv`, ...).
    #[default]
    Csv,
    /// Apache Parquet (`ticks.parquet`, ...): smaller, and read in a fraction of the time.
    Parquet,
}

impl Format {
    /// The writer of the tables in this format.
    pub fn tables(self) -> Arc<dyn TableFormat> {
        match self {
            Format::Csv => Arc::new(Csv),
            Format::Parquet => Arc::new(Parquet::default()),
        }
    }
}

/// The Parquet [`TableFormat`].
#[derive(Debug, Clone, Copy)]
pub struct Parquet {
    /// Cells buffered per row group ([`ROW_GROUP_CELLS`]).
    pub row_group_cells: usize,
}

impl Default for Parquet {
    fn default() -> Self {
        Self {
            row_group_cells: ROW_GROUP_CELLS,
        }
    }
}

fn err(path: &Path, e: impl std::fmt::Display) -> RfsError {
    RfsError::Io {
        path: path.display().to_string(),
        problem: e.to_string(),
    }
}

/// One column's values of the row group being filled.
enum Buffer {
    Int(Vec<i64>),
    /// Non-null values and one definition level per row (1: a value, 0: null).
    Float(Vec<f64>, Vec<i16>),
}

struct ParquetSink {
    path: PathBuf,
    spec: TableSpec,
    writer: SerializedFileWriter<BufWriter<File>>,
    columns: Vec<Buffer>,
    rows: usize,
    rows_per_group: usize,
}

impl ParquetSink {
    /// Writes the buffered rows as one row group.
    fn flush_group(&mut self) -> Result<()> {
        if self.rows == 0 {
            return Ok(());
        }
        let path = self.path.clone();
        let e = |x: ParquetError| err(&path, x);
        let mut rg = self.writer.next_row_group().map_err(e)?;
        for (buf, (name, _)) in self.columns.iter_mut().zip(&self.spec.columns) {
            let mut c = rg
                .next_column()
                .map_err(e)?
                .ok_or_else(|| err(&path, format!("no column writer for `{name}`")))?;
            match buf {
                Buffer::Int(v) => {
                    c.typed::<Int64Type>()
                        .write_batch(v, None, None)
                        .map_err(e)?;
                    v.clear();
                }
                Buffer::Float(v, d) => {
                    c.typed::<DoubleType>()
                        .write_batch(v, Some(d), None)
                        .map_err(e)?;
                    v.clear();
                    d.clear();
                }
            }
            c.close().map_err(e)?;
        }
        rg.close().map_err(e)?;
        self.rows = 0;
        Ok(())
    }
}

impl TableSink for ParquetSink {
    fn write_row(&mut self, row: &[Cell]) -> Result<()> {
        if row.len() != self.columns.len() {
            return Err(err(
                &self.path,
                format!(
                    "a row of {} cells; the table has {} columns",
                    row.len(),
                    self.columns.len()
                ),
            ));
        }
        // The whole row is checked before any cell is buffered, so a refused row leaves the
        // columns aligned.
        for (cell, (name, kind)) in row.iter().zip(&self.spec.columns) {
            let fits = match (cell, kind) {
                (Cell::Int(v), ColumnKind::Int) => i64::try_from(*v).is_ok(),
                (Cell::Float(_) | Cell::Missing, ColumnKind::Float) => true,
                (c, _) => {
                    return Err(err(
                        &self.path,
                        format!("column `{name}`: {c:?} is not of the column's kind ({kind:?})"),
                    ));
                }
            };
            if !fits {
                return Err(err(
                    &self.path,
                    format!("column `{name}`: {cell:?} does not fit a signed 64-bit integer"),
                ));
            }
        }
        for (cell, buf) in row.iter().zip(&mut self.columns) {
            match (cell, buf) {
                (Cell::Int(v), Buffer::Int(b)) => b.push(*v as i64),
                (Cell::Float(v), Buffer::Float(b, d)) => {
                    b.push(*v);
                    d.push(1);
                }
                (Cell::Missing, Buffer::Float(_, d)) => d.push(0),
                _ => unreachable!("checked above"),
            }
        }
        self.rows += 1;
        if self.rows >= self.rows_per_group {
            self.flush_group()?;
        }
        Ok(())
    }

    fn close(mut self: Box<Self>) -> Result<()> {
        self.flush_group()?;
        self.writer.close().map_err(|e| err(&self.path, e))?;
        Ok(())
    }
}

impl TableFormat for Parquet {
    fn extension(&self) -> &'static str {
        "parquet"
    }

    fn create(&self, path: &Path, spec: &TableSpec) -> Result<Box<dyn TableSink>> {
        let e = |x: ParquetError| err(path, x);
        let fields = spec
            .columns
            .iter()
            .map(|(name, kind)| {
                let (ty, rep) = match kind {
                    ColumnKind::Int => (PhysicalType::INT64, Repetition::REQUIRED),
                    ColumnKind::Float => (PhysicalType::DOUBLE, Repetition::OPTIONAL),
                };
                Type::primitive_type_builder(name, ty)
                    .with_repetition(rep)
                    .build()
                    .map(Arc::new)
            })
            .collect::<std::result::Result<Vec<_>, _>>()
            .map_err(e)?;
        let schema = Type::group_type_builder(spec.name)
            .with_fields(fields)
            .build()
            .map_err(e)?;
        let props = WriterProperties::builder()
            .set_compression(Compression::SNAPPY)
            .set_created_by(format!(
                "rfs-swarm supervisor {}",
                env!("CARGO_PKG_VERSION")
            ))
            .build();
        let file = File::create(path).map_err(|x| err(path, x))?;
        let writer =
            SerializedFileWriter::new(BufWriter::new(file), Arc::new(schema), Arc::new(props))
                .map_err(e)?;
        let columns = spec
            .columns
            .iter()
            .map(|(_, kind)| match kind {
                ColumnKind::Int => Buffer::Int(Vec::new()),
                ColumnKind::Float => Buffer::Float(Vec::new(), Vec::new()),
            })
            .collect();
        Ok(Box::new(ParquetSink {
            path: path.to_path_buf(),
            spec: spec.clone(),
            writer,
            columns,
            rows: 0,
            rows_per_group: (self.row_group_cells / spec.columns.len().max(1)).max(1),
        }))
    }

    fn read(
        &self,
        path: &Path,
        _spec: &TableSpec,
        names: &[&str],
        row: &mut dyn FnMut(&[Cell]) -> Result<()>,
    ) -> Result<()> {
        read_parquet_rows(path, Some(names), row).map(|_| ())
    }
}

/// Reads the columns `names` (every column when `None`) of the Parquet file at `path`, row group
/// by row group, calling `row(cells)` for every row in order; returns the names read.
/// Whole-number columns (`INT64`) give [`Cell::Int`], float columns (`DOUBLE`) [`Cell::Float`]
/// or, for a null, [`Cell::Missing`]; any other column type is an error naming it.
pub fn read_parquet_rows(
    path: &Path,
    names: Option<&[&str]>,
    row: &mut dyn FnMut(&[Cell]) -> Result<()>,
) -> Result<Vec<String>> {
    let e = |x: ParquetError| err(path, x);
    let file = File::open(path).map_err(|x| err(path, x))?;
    let reader = SerializedFileReader::new(file).map_err(e)?;
    let schema = reader.metadata().file_metadata().schema_descr_ptr();
    let all: Vec<String> = schema
        .columns()
        .iter()
        .map(|c| c.name().to_string())
        .collect();
    let wanted: Vec<usize> = match names {
        None => (0..all.len()).collect(),
        Some(names) => names
            .iter()
            .map(|n| {
                all.iter()
                    .position(|a| a == n)
                    .ok_or_else(|| err(path, format!("no column `{n}`")))
            })
            .collect::<Result<_>>()?,
    };
    let header: Vec<String> = wanted.iter().map(|&i| all[i].clone()).collect();
    for &i in &wanted {
        let c = schema.column(i);
        if !matches!(
            c.physical_type(),
            PhysicalType::INT64 | PhysicalType::DOUBLE
        ) || c.max_rep_level() > 0
        {
            return Err(err(
                path,
                format!(
                    "column `{}` is {:?}{}; a run table holds INT64 and DOUBLE columns only",
                    c.name(),
                    c.physical_type(),
                    if c.max_rep_level() > 0 {
                        " (repeated)"
                    } else {
                        ""
                    }
                ),
            ));
        }
    }
    let mut cols: Vec<Vec<Cell>> = vec![Vec::new(); wanted.len()];
    let mut cells = Vec::with_capacity(wanted.len());
    for g in 0..reader.num_row_groups() {
        let rg = reader.get_row_group(g).map_err(e)?;
        let n = usize::try_from(rg.metadata().num_rows())
            .map_err(|_| err(path, format!("row group {g}: a negative row count")))?;
        for (col, &i) in cols.iter_mut().zip(&wanted) {
            col.clear();
            read_column(path, rg.get_column_reader(i).map_err(e)?, n, col)
                .map_err(|x| err(path, format!("row group {g}, column `{}`: {x}", all[i])))?;
        }
        for r in 0..n {
            cells.clear();
            cells.extend(cols.iter().map(|c| c[r]));
            row(&cells)?;
        }
    }
    Ok(header)
}

/// Appends the `n` values of one column chunk to `out`.
fn read_column(
    path: &Path,
    reader: ColumnReader,
    n: usize,
    out: &mut Vec<Cell>,
) -> std::result::Result<(), String> {
    let short = |got: usize| format!("{got} of {n} rows");
    match reader {
        ColumnReader::Int64ColumnReader(mut r) => {
            let mut v = Vec::with_capacity(n);
            while v.len() < n {
                let (records, _, _) = r
                    .read_records(n - v.len(), None, None, &mut v)
                    .map_err(|e| e.to_string())?;
                if records == 0 {
                    return Err(short(v.len()));
                }
            }
            for x in v {
                out.push(Cell::Int(u64::try_from(x).map_err(|_| {
                    format!("{x} is negative; a run table's whole numbers are not")
                })?));
            }
        }
        ColumnReader::DoubleColumnReader(mut r) => {
            let mut v = Vec::with_capacity(n);
            let mut d = Vec::with_capacity(n);
            let mut levels = 0;
            while levels < n {
                let (records, _, read) = r
                    .read_records(n - levels, Some(&mut d), None, &mut v)
                    .map_err(|e| e.to_string())?;
                if records == 0 {
                    return Err(short(levels));
                }
                levels += read;
            }
            if d.is_empty() {
                // A required column: no definition levels.
                out.extend(v.into_iter().map(Cell::Float));
            } else {
                let mut vals = v.into_iter();
                for level in d {
                    out.push(if level > 0 {
                        Cell::Float(vals.next().ok_or("fewer values than levels")?)
                    } else {
                        Cell::Missing
                    });
                }
            }
        }
        _ => return Err(format!("{}: not an INT64 or DOUBLE column", path.display())),
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rfs::run::tables::{AGENTS, Columns, run_tables};

    /// A fresh scratch directory for test `tag` (removed on drop).
    struct Scratch(PathBuf);

    impl Scratch {
        fn new(tag: &str) -> Self {
            let p = std::env::temp_dir().join(format!("rfs-columnar-{tag}-{}", std::process::id()));
            let _ = std::fs::remove_dir_all(&p);
            std::fs::create_dir_all(&p).unwrap();
            Self(p)
        }
    }

    impl Drop for Scratch {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    fn agents_spec() -> TableSpec {
        let model = rfs::dynamics::double_integrator(1.0).unwrap();
        run_tables(&Columns::of(&model)).swap_remove(AGENTS)
    }

    /// Row `i` of a test table: k, t, id, alive, x, y, vx, vy, ax, ay; odd rows lack `ay`.
    fn row(i: u64) -> Vec<Cell> {
        let f = |v: f64| Cell::Float(v);
        let special = [f64::NAN, f64::INFINITY, -0.0, 1e-300, 0.1 + 0.2];
        vec![
            Cell::Int(i / 3),
            f(i as f64 * 0.1),
            Cell::Int(if i == 7 { i64::MAX as u64 } else { i }),
            Cell::Int(1),
            f(special[i as usize % special.len()]),
            f(-(i as f64)),
            f(1.0 / (i as f64 + 1.0)),
            f(2.0),
            f(i as f64 * 1e-9),
            if i % 2 == 1 { Cell::Missing } else { f(3.5) },
        ]
    }

    fn same(a: &[Cell], b: &[Cell]) -> bool {
        a.len() == b.len()
            && a.iter().zip(b).all(|(x, y)| match (x, y) {
                (Cell::Float(x), Cell::Float(y)) => x.to_bits() == y.to_bits(),
                _ => x == y,
            })
    }

    #[test]
    fn rows_come_back_bit_for_bit_across_row_groups() {
        let dir = Scratch::new("roundtrip");
        let path = dir.0.join("agents.parquet");
        let spec = agents_spec();
        // 25 cells per group: 2 rows of 10 columns, so 23 rows make 12 row groups.
        let fmt = Parquet {
            row_group_cells: 25,
        };
        let mut sink = fmt.create(&path, &spec).unwrap();
        let rows: Vec<Vec<Cell>> = (0..23).map(row).collect();
        for r in &rows {
            sink.write_row(r).unwrap();
        }
        sink.close().unwrap();
        let reader = SerializedFileReader::new(File::open(&path).unwrap()).unwrap();
        assert_eq!(reader.num_row_groups(), 12);

        let mut back = Vec::new();
        let header = read_parquet_rows(&path, None, &mut |c| {
            back.push(c.to_vec());
            Ok(())
        })
        .unwrap();
        assert_eq!(header, spec.column_names());
        assert_eq!(back.len(), rows.len());
        for (i, (a, b)) in back.iter().zip(&rows).enumerate() {
            assert!(same(a, b), "row {i}: {a:?} vs {b:?}");
        }
        // A subset, in the order asked, through the TableFormat.
        let mut sub = Vec::new();
        fmt.read(&path, &spec, &["ay", "id"], &mut |c| {
            sub.push(c.to_vec());
            Ok(())
        })
        .unwrap();
        assert_eq!(sub[1], [Cell::Missing, Cell::Int(1)]);
        assert_eq!(sub[2], [Cell::Float(3.5), Cell::Int(2)]);
        assert_eq!(sub[7][1], Cell::Int(i64::MAX as u64));
    }

    #[test]
    fn an_empty_table_is_a_valid_file_with_its_columns() {
        let dir = Scratch::new("empty");
        let path = dir.0.join("agents.parquet");
        let spec = agents_spec();
        Parquet::default()
            .create(&path, &spec)
            .unwrap()
            .close()
            .unwrap();
        let mut n = 0;
        let header = read_parquet_rows(&path, None, &mut |_| {
            n += 1;
            Ok(())
        })
        .unwrap();
        assert_eq!(
            (header, n),
            (
                spec.column_names().iter().map(|s| s.to_string()).collect(),
                0
            )
        );
    }

    #[test]
    fn bad_rows_and_bad_files_are_errors_that_say_why() {
        let dir = Scratch::new("bad");
        let path = dir.0.join("agents.parquet");
        let spec = agents_spec();
        let mut sink = Parquet::default().create(&path, &spec).unwrap();
        let mut r = row(0);
        r[2] = Cell::Int(u64::MAX);
        let e = sink.write_row(&r).unwrap_err().to_string();
        assert!(e.contains("`id`") && e.contains("signed 64-bit"), "{e}");
        let e = sink.write_row(&r[..3]).unwrap_err().to_string();
        assert!(e.contains("3 cells") && e.contains("10 columns"), "{e}");
        let mut r = row(0);
        r[0] = Cell::Float(1.0);
        let e = sink.write_row(&r).unwrap_err().to_string();
        assert!(e.contains("`k`") && e.contains("kind"), "{e}");
        sink.write_row(&row(0)).unwrap();
        sink.close().unwrap();
        let e = Parquet::default()
            .read(&path, &spec, &["k", "nope"], &mut |_| Ok(()))
            .unwrap_err()
            .to_string();
        assert!(e.contains("no column `nope`"), "{e}");
        let junk = dir.0.join("junk.parquet");
        std::fs::write(&junk, "k,t\n1,2\n").unwrap();
        let e = read_parquet_rows(&junk, None, &mut |_| Ok(()))
            .unwrap_err()
            .to_string();
        assert!(e.contains("junk.parquet"), "{e}");
        let e = read_parquet_rows(&dir.0.join("missing.parquet"), None, &mut |_| Ok(()))
            .unwrap_err()
            .to_string();
        assert!(e.contains("missing.parquet"), "{e}");
    }
}
