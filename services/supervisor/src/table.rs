//! A minimal reader for the run directory's tables: CSV files (plain numbers, no quoting), or
//! their Parquet twins (`--format parquet`: `agents.parquet` beside no `agents.csv`).

use anyhow::{Context, Result, bail};
use std::path::Path;

/// A CSV file as named numeric columns.
pub struct Table {
    /// Column names.
    pub header: Vec<String>,
    /// Rows; empty cells are NaN.
    pub rows: Vec<Vec<f64>>,
}

impl Table {
    /// Reads `path`; a `NAME.csv` that is not there is read from `NAME.parquet` when that is.
    pub fn read(path: &Path) -> Result<Self> {
        let parquet = path.with_extension("parquet");
        if path.extension().is_some_and(|e| e == "csv") && !path.exists() && parquet.is_file() {
            return Self::read_parquet(&parquet);
        }
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let mut lines = text.lines();
        let header: Vec<String> = lines
            .next()
            .with_context(|| format!("{}: empty file", path.display()))?
            .split(',')
            .map(str::to_string)
            .collect();
        let mut rows = Vec::new();
        for (i, l) in lines.enumerate() {
            let row: Vec<f64> = l
                .split(',')
                .map(|c| {
                    if c.is_empty() {
                        Ok(f64::NAN)
                    } else {
                        c.parse::<f64>()
                    }
                })
                .collect::<std::result::Result<_, _>>()
                .with_context(|| format!("{}: line {}: not a number", path.display(), i + 2))?;
            if row.len() != header.len() {
                bail!(
                    "{}: line {}: {} cells, header has {}",
                    path.display(),
                    i + 2,
                    row.len(),
                    header.len()
                );
            }
            rows.push(row);
        }
        Ok(Self { header, rows })
    }

    /// Reads the Parquet table at `path` (every column; nulls are NaN).
    pub fn read_parquet(path: &Path) -> Result<Self> {
        let mut rows = Vec::new();
        let header = crate::columnar::read_parquet_rows(path, None, &mut |cells| {
            rows.push(cells.iter().map(|c| c.as_f64()).collect());
            Ok(())
        })?;
        Ok(Self { header, rows })
    }

    /// Index of column `name`.
    pub fn col(&self, name: &str) -> Option<usize> {
        self.header.iter().position(|h| h == name)
    }

    /// Column `name` as a vector.
    pub fn column(&self, name: &str) -> Result<Vec<f64>> {
        let c = self
            .col(name)
            .with_context(|| format!("no column `{name}`"))?;
        Ok(self.rows.iter().map(|r| r[c]).collect())
    }
}
