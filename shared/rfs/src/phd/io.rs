//! JSON-lines files, one record a line: scans `{"k": 0, "t": 0.0, "z": [[x, y], ...]}`, truth
//! `{"k": 0, "t": 0.0, "x": [[...], ...], "id": [3, 7]}` (`id` optional), estimates
//! `{"k": 0, "t": 0.0, "cardinality": 2.9, "components": 14, "x": [[...], ...]}`.
//!
//! Readers reject a line with bad JSON, a non-finite value, a vector of the wrong dimension or a `k`
//! that does not strictly increase, with an [`RfsError::Io`] whose path is `file:line`. Writers write a
//! temporary file in the same directory and rename it into place, so no partial file is left behind.
//! Numbers are written in shortest round-trip form and read with a correctly rounded parser, so a
//! written file reads back bit for bit.

use super::json::{Json, parse_line};
use crate::error::{Result, RfsError};
use serde::Serialize;
use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};

/// One scan: the measurements at step `k`, time `t`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Scan {
    /// Step index.
    pub k: u64,
    /// Time, s.
    pub t: f64,
    /// Measurements, each of the sensor's dimension.
    pub z: Vec<Vec<f64>>,
}

/// The true states at step `k`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TruthFrame {
    /// Step index.
    pub k: u64,
    /// Time, s.
    pub t: f64,
    /// True states, in the order the truth model declares its targets.
    pub x: Vec<Vec<f64>>,
    /// Target identities aligned with `x`, if known.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub id: Option<Vec<u64>>,
}

/// The filter's output at step `k`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EstimateFrame {
    /// Step index.
    pub k: u64,
    /// Time, s.
    pub t: f64,
    /// Expected cardinality (sum of the posterior weights).
    pub cardinality: f64,
    /// Number of posterior components.
    pub components: usize,
    /// Extracted state estimates.
    pub x: Vec<Vec<f64>>,
}

impl EstimateFrame {
    /// The estimates line of a filter step.
    pub fn from_report(k: u64, t: f64, report: &super::StepReport) -> Self {
        Self {
            k,
            t,
            cardinality: report.expected_cardinality,
            components: report.components,
            x: report.estimates.clone(),
        }
    }
}

fn line_err(file: &str, line: usize, problem: impl Into<String>) -> RfsError {
    RfsError::Io {
        path: format!("{file}:{line}"),
        problem: problem.into(),
    }
}

/// Checks a list of vectors: finite, and all of dimension `dim` (inferred from the first vector seen
/// when `None`, and then fixed).
fn check_vectors(
    what: &str,
    v: &[Vec<f64>],
    dim: &mut Option<usize>,
) -> std::result::Result<(), String> {
    for (i, x) in v.iter().enumerate() {
        let d = *dim.get_or_insert(x.len());
        if x.len() != d || d == 0 {
            return Err(format!(
                "{what} {i}: dimension mismatch (expected {d}, got {})",
                x.len()
            ));
        }
        if x.iter().any(|a| !a.is_finite()) {
            return Err(format!("{what} {i}: value is not finite"));
        }
    }
    Ok(())
}

trait Record: Sized {
    fn from_json(j: &Json) -> std::result::Result<Self, String>;
    fn k(&self) -> u64;
    fn t(&self) -> f64;
    fn check(&self, dim: &mut Option<usize>) -> std::result::Result<(), String>;
}

impl Record for Scan {
    fn from_json(j: &Json) -> std::result::Result<Self, String> {
        Ok(Self {
            k: j.field("k")?.as_index("k")?,
            t: j.field("t")?.as_f64("t")?,
            z: j.field("z")?.as_vectors("z")?,
        })
    }
    fn k(&self) -> u64 {
        self.k
    }
    fn t(&self) -> f64 {
        self.t
    }
    fn check(&self, dim: &mut Option<usize>) -> std::result::Result<(), String> {
        check_vectors("measurement", &self.z, dim)
    }
}

impl Record for TruthFrame {
    fn from_json(j: &Json) -> std::result::Result<Self, String> {
        let id = match j.get("id") {
            None | Some(Json::Null) => None,
            Some(v) => Some(
                v.as_array("id")?
                    .iter()
                    .map(|x| x.as_index("id"))
                    .collect::<std::result::Result<Vec<u64>, String>>()?,
            ),
        };
        Ok(Self {
            k: j.field("k")?.as_index("k")?,
            t: j.field("t")?.as_f64("t")?,
            x: j.field("x")?.as_vectors("x")?,
            id,
        })
    }
    fn k(&self) -> u64 {
        self.k
    }
    fn t(&self) -> f64 {
        self.t
    }
    fn check(&self, dim: &mut Option<usize>) -> std::result::Result<(), String> {
        if let Some(id) = &self.id
            && id.len() != self.x.len()
        {
            return Err(format!(
                "id: {} identities for {} states",
                id.len(),
                self.x.len()
            ));
        }
        check_vectors("state", &self.x, dim)
    }
}

impl Record for EstimateFrame {
    fn from_json(j: &Json) -> std::result::Result<Self, String> {
        Ok(Self {
            k: j.field("k")?.as_index("k")?,
            t: j.field("t")?.as_f64("t")?,
            cardinality: j.field("cardinality")?.as_f64("cardinality")?,
            components: j.field("components")?.as_index("components")? as usize,
            x: j.field("x")?.as_vectors("x")?,
        })
    }
    fn k(&self) -> u64 {
        self.k
    }
    fn t(&self) -> f64 {
        self.t
    }
    fn check(&self, dim: &mut Option<usize>) -> std::result::Result<(), String> {
        if !(self.cardinality.is_finite() && self.cardinality >= 0.0) {
            return Err("cardinality: not a finite non-negative number".into());
        }
        check_vectors("estimate", &self.x, dim)
    }
}

fn parse<T: Record, R: BufRead>(name: &str, reader: R, dim: Option<usize>) -> Result<Vec<T>> {
    let mut dim = dim;
    let mut out: Vec<T> = Vec::new();
    let mut last: Option<(u64, f64)> = None;
    for (n, line) in reader.lines().enumerate() {
        let ln = n + 1;
        let line = line.map_err(|e| line_err(name, ln, format!("read failed: {e}")))?;
        if line.trim().is_empty() {
            continue;
        }
        let json = parse_line(&line).map_err(|e| line_err(name, ln, format!("bad JSON: {e}")))?;
        let rec = T::from_json(&json).map_err(|e| line_err(name, ln, e))?;
        if !rec.t().is_finite() {
            return Err(line_err(name, ln, "t: value is not finite"));
        }
        if let Some((k0, t0)) = last {
            if rec.k() == k0 {
                return Err(line_err(name, ln, format!("duplicate k {}", rec.k())));
            }
            if rec.k() < k0 {
                return Err(line_err(
                    name,
                    ln,
                    format!("k {} is out of order (after k {k0})", rec.k()),
                ));
            }
            if rec.t() < t0 {
                return Err(line_err(
                    name,
                    ln,
                    format!("t {} goes back in time (after t {t0})", rec.t()),
                ));
            }
        }
        rec.check(&mut dim).map_err(|p| line_err(name, ln, p))?;
        last = Some((rec.k(), rec.t()));
        out.push(rec);
    }
    Ok(out)
}

fn open(path: &Path) -> Result<(String, BufReader<File>)> {
    let name = path.display().to_string();
    let f = File::open(path).map_err(|e| RfsError::Io {
        path: name.clone(),
        problem: format!("cannot open: {e}"),
    })?;
    Ok((name, BufReader::new(f)))
}

/// Reads a scans file; `dim` is the measurement dimension (`None`: taken from the first measurement).
pub fn read_scans(path: &Path, dim: Option<usize>) -> Result<Vec<Scan>> {
    let (name, r) = open(path)?;
    parse(&name, r, dim)
}

/// Parses scans from any reader; `name` labels errors.
pub fn parse_scans<R: BufRead>(name: &str, reader: R, dim: Option<usize>) -> Result<Vec<Scan>> {
    parse(name, reader, dim)
}

/// Reads a truth file; `dim` is the state dimension (`None`: taken from the first state).
pub fn read_truth(path: &Path, dim: Option<usize>) -> Result<Vec<TruthFrame>> {
    let (name, r) = open(path)?;
    parse(&name, r, dim)
}

/// Parses truth frames from any reader; `name` labels errors.
pub fn parse_truth<R: BufRead>(
    name: &str,
    reader: R,
    dim: Option<usize>,
) -> Result<Vec<TruthFrame>> {
    parse(name, reader, dim)
}

/// Reads an estimates file.
pub fn read_estimates(path: &Path, dim: Option<usize>) -> Result<Vec<EstimateFrame>> {
    let (name, r) = open(path)?;
    parse(&name, r, dim)
}

/// A JSON-lines writer that writes `path` atomically: lines go to a temporary file next to it, which
/// [`JsonlWriter::finish`] renames into place. Dropped unfinished, it removes the temporary file.
#[derive(Debug)]
pub struct JsonlWriter {
    path: PathBuf,
    tmp: PathBuf,
    out: Option<BufWriter<File>>,
    dim: Option<usize>,
    last_k: Option<u64>,
    line: usize,
}

impl JsonlWriter {
    /// Starts writing `path`.
    pub fn create(path: &Path) -> Result<Self> {
        let file_name = path
            .file_name()
            .ok_or_else(|| RfsError::Io {
                path: path.display().to_string(),
                problem: "not a file path".into(),
            })?
            .to_string_lossy()
            .into_owned();
        let tmp = path.with_file_name(format!(".{file_name}.tmp.{}", std::process::id()));
        let f = File::create(&tmp).map_err(|e| RfsError::Io {
            path: tmp.display().to_string(),
            problem: format!("cannot create: {e}"),
        })?;
        Ok(Self {
            path: path.to_path_buf(),
            tmp,
            out: Some(BufWriter::new(f)),
            dim: None,
            last_k: None,
            line: 0,
        })
    }

    fn write_record<T: Record + Serialize>(&mut self, rec: &T) -> Result<()> {
        self.line += 1;
        let name = self.path.display().to_string();
        if let Some(k0) = self.last_k
            && rec.k() <= k0
        {
            return Err(line_err(
                &name,
                self.line,
                format!("k {} does not follow k {k0}", rec.k()),
            ));
        }
        if !rec.t().is_finite() {
            return Err(line_err(&name, self.line, "t: value is not finite"));
        }
        rec.check(&mut self.dim)
            .map_err(|p| line_err(&name, self.line, p))?;
        let s = serde_json::to_string(rec)
            .map_err(|e| line_err(&name, self.line, format!("cannot encode: {e}")))?;
        let out = self.out.as_mut().ok_or_else(|| RfsError::Io {
            path: name.clone(),
            problem: "writer already finished".into(),
        })?;
        out.write_all(s.as_bytes())
            .and_then(|_| out.write_all(b"\n"))
            .map_err(|e| line_err(&name, self.line, format!("write failed: {e}")))?;
        self.last_k = Some(rec.k());
        Ok(())
    }

    /// Appends a scan line (validated: finite, consistent dimension, increasing `k`).
    pub fn write_scan(&mut self, scan: &Scan) -> Result<()> {
        self.write_record(scan)
    }
    /// Appends a truth line.
    pub fn write_truth(&mut self, frame: &TruthFrame) -> Result<()> {
        self.write_record(frame)
    }
    /// Appends an estimates line.
    pub fn write_estimate(&mut self, frame: &EstimateFrame) -> Result<()> {
        self.write_record(frame)
    }

    /// Flushes, syncs and renames the temporary file onto the target path.
    pub fn finish(mut self) -> Result<()> {
        let name = self.path.display().to_string();
        let io = |e: std::io::Error| RfsError::Io {
            path: name.clone(),
            problem: format!("cannot finish: {e}"),
        };
        if let Some(out) = self.out.take() {
            let f = out.into_inner().map_err(|e| io(e.into_error()))?;
            f.sync_all().map_err(io)?;
        }
        std::fs::rename(&self.tmp, &self.path).map_err(io)
    }
}

impl Drop for JsonlWriter {
    fn drop(&mut self) {
        if self.out.take().is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Writes a scans file atomically.
pub fn write_scans(path: &Path, scans: &[Scan]) -> Result<()> {
    let mut w = JsonlWriter::create(path)?;
    for s in scans {
        w.write_scan(s)?;
    }
    w.finish()
}

/// Writes a truth file atomically.
pub fn write_truth(path: &Path, frames: &[TruthFrame]) -> Result<()> {
    let mut w = JsonlWriter::create(path)?;
    for f in frames {
        w.write_truth(f)?;
    }
    w.finish()
}

/// Writes an estimates file atomically.
pub fn write_estimates(path: &Path, frames: &[EstimateFrame]) -> Result<()> {
    let mut w = JsonlWriter::create(path)?;
    for f in frames {
        w.write_estimate(f)?;
    }
    w.finish()
}
