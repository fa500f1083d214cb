//! JSON-lines files, one record a line: scans `{"k": 0, "t": 0.0, "z": [[x, y], ...]}`, truth
//! `{"k": 0, "t": 0.0, "x": [[...], ...], "id": [3, 7]}` (`id` optional), estimates
//! `{"k": 0, "t": 0.0, "cardinality": 2.9, "components": 14, "x": [[...], ...], "w": [...],
//! "P": [[[...], ...], ...]}` (per extracted state its component's weight and covariance, as rows).
//!
//! Readers reject a line with bad JSON, an unknown or repeated key, a non-finite value, a vector of
//! the wrong dimension or a `k` that does not strictly increase, with an [`RfsError::Io`] whose path
//! is `file:line`. Writers write a
//! temporary file in the same directory and rename it into place, so no partial file is left behind.
//! Numbers are written in shortest round-trip form and read with a correctly rounded parser, so a
//! written file reads back bit for bit.

use super::json::{Json, parse_line};
use crate::error::{Problem, Result, RfsError, problem};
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
    /// The weight of the posterior component each estimate was extracted from (aligned with `x`;
    /// a component of weight `w` gives `round(w)` estimates, each with weight `w`).
    pub w: Vec<f64>,
    /// The covariance of that component, as rows (aligned with `x`).
    #[serde(rename = "P")]
    pub p: Vec<Vec<Vec<f64>>>,
    /// The labeled filter: each estimate's track label `[birth step, index]` (aligned with `x`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub label: Option<Vec<[u64; 2]>>,
    /// The labeled filter: each estimate's existence probability (aligned with `x`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub r: Option<Vec<f64>>,
    /// The labeled filter: the variance of the cardinality (`cardinality` is its mean).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cardinality_var: Option<f64>,
    /// The labeled filter: the cardinality distribution, `P(n = offset + i) = p[i]` (tails below
    /// 1e-15 trimmed).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cardinality_dist: Option<CardinalityDist>,
    /// The labeled filter: association groups over the hypothesis budget, sampled (Gibbs) rather
    /// than enumerated.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sampled_groups: Option<usize>,
}

/// A cardinality distribution in `estimates.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CardinalityDist {
    /// The smallest cardinality listed.
    pub offset: usize,
    /// `P(n = offset + i)`.
    pub p: Vec<f64>,
}

impl EstimateFrame {
    /// The estimates line of a filter step: `report` is what [`super::GmPhd::step`] returned and
    /// `filter` the filter after it (its posterior gives each estimate's weight and covariance).
    pub fn from_step(
        k: u64,
        t: f64,
        report: &super::StepReport,
        filter: &super::GmPhd,
    ) -> Result<Self> {
        let post = filter.posterior();
        let threshold = filter.params().extraction_threshold;
        let n = post.dim();
        let (mut x, mut w, mut p) = (Vec::new(), Vec::new(), Vec::new());
        // The rule of `super::extract`: round(w) copies of each component above the threshold.
        for i in 0..post.len() {
            let wi = post.weight(i);
            if wi > threshold {
                let rows: Vec<Vec<f64>> = post.cov(i).chunks(n).map(<[f64]>::to_vec).collect();
                for _ in 0..(wi.round() as usize) {
                    x.push(post.mean(i).to_vec());
                    w.push(wi);
                    p.push(rows.clone());
                }
            }
        }
        if x != report.estimates {
            return Err(RfsError::invalid(
                format!("estimates of step k = {k}"),
                "the filter's report does not match its posterior",
            ));
        }
        Ok(Self {
            k,
            t,
            cardinality: report.expected_cardinality,
            components: report.components,
            x,
            w,
            p,
            label: None,
            r: None,
            cardinality_var: None,
            cardinality_dist: None,
            sampled_groups: None,
        })
    }

    /// The estimates line of a labeled filter step: each extracted track's estimate (the mean of its
    /// heaviest component, with that component's covariance), its existence as the weight `w` and
    /// as `r`, and its label.
    pub fn from_lmb(
        k: u64,
        t: f64,
        report: &crate::lmb::LmbReport,
        filter: &crate::lmb::Lmb,
    ) -> Self {
        let st = filter.state();
        let n = st.density.dim();
        let (mut p, mut label, mut r) = (vec![], vec![], vec![]);
        for &i in &report.tracks_extracted {
            let best = st
                .components(i)
                .max_by(|&a, &b| {
                    st.density
                        .weight(a)
                        .total_cmp(&st.density.weight(b))
                        .then(b.cmp(&a))
                })
                .expect("a track has a component");
            p.push(
                st.density
                    .cov(best)
                    .chunks(n)
                    .map(<[f64]>::to_vec)
                    .collect(),
            );
            label.push([st.labels[i].birth, u64::from(st.labels[i].index)]);
            r.push(st.existence[i]);
        }
        Self {
            k,
            t,
            cardinality: report.cardinality.mean,
            components: report.components,
            x: report.estimates.clone(),
            w: r.clone(),
            p,
            label: Some(label),
            r: Some(r),
            cardinality_var: Some(report.cardinality.variance),
            cardinality_dist: Some(CardinalityDist {
                offset: report.cardinality.offset,
                p: report.cardinality.pmf.clone(),
            }),
            sampled_groups: Some(report.groups.sampled),
        }
    }
}

/// Records read from a file, with the line each one came from (blank lines are skipped, so the
/// index of a record and its line differ).
#[derive(Debug, Clone, PartialEq)]
pub struct Recorded<T> {
    /// The file, as named in errors.
    pub name: String,
    /// The records, in file order.
    pub records: Vec<T>,
    /// The 1-based line of each record.
    pub lines: Vec<usize>,
}

impl<T> Recorded<T> {
    /// Records held in memory: `name` labels them, record `i` is "line" `i + 1`.
    pub fn in_memory(name: &str, records: Vec<T>) -> Self {
        let lines = (1..=records.len()).collect();
        Self {
            name: name.into(),
            records,
            lines,
        }
    }
    /// `file:line` of record `i`.
    pub fn location(&self, i: usize) -> String {
        match self.lines.get(i) {
            Some(l) => format!("{}:{l}", self.name),
            None => self.name.clone(),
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
) -> std::result::Result<(), Problem> {
    for (i, x) in v.iter().enumerate() {
        let d = *dim.get_or_insert(x.len());
        if x.len() != d || d == 0 {
            return Err(problem!(
                "{what} {i}: dimension mismatch (expected {d}, got {})",
                x.len()
            ));
        }
        if x.iter().any(|a| !a.is_finite()) {
            return Err(problem!("{what} {i}: value is not finite"));
        }
    }
    Ok(())
}

/// A record of a JSON-lines file: a scan, a truth frame or an estimate frame.
trait LineRecord: Sized {
    /// The keys a line may hold.
    const KEYS: &'static [&'static str];
    fn from_json(j: &Json) -> std::result::Result<Self, Problem>;
    fn k(&self) -> u64;
    fn t(&self) -> f64;
    fn check(&self, dim: &mut Option<usize>) -> std::result::Result<(), Problem>;
}

impl LineRecord for Scan {
    const KEYS: &'static [&'static str] = &["k", "t", "z"];
    fn from_json(j: &Json) -> std::result::Result<Self, Problem> {
        j.check_keys(Self::KEYS)?;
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
    fn check(&self, dim: &mut Option<usize>) -> std::result::Result<(), Problem> {
        check_vectors("measurement", &self.z, dim)
    }
}

impl LineRecord for TruthFrame {
    const KEYS: &'static [&'static str] = &["k", "t", "x", "id"];
    fn from_json(j: &Json) -> std::result::Result<Self, Problem> {
        j.check_keys(Self::KEYS)?;
        let id = match j.get("id") {
            None | Some(Json::Null) => None,
            Some(v) => Some(
                v.as_array("id")?
                    .iter()
                    .map(|x| x.as_index("id"))
                    .collect::<std::result::Result<Vec<u64>, Problem>>()?,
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
    fn check(&self, dim: &mut Option<usize>) -> std::result::Result<(), Problem> {
        if let Some(id) = &self.id
            && id.len() != self.x.len()
        {
            return Err(problem!(
                "id: {} identities for {} states",
                id.len(),
                self.x.len()
            ));
        }
        if let Some(id) = &self.id {
            let mut seen = std::collections::BTreeSet::new();
            if let Some(d) = id.iter().find(|i| !seen.insert(**i)) {
                return Err(problem!(
                    "id: {d} is listed twice: every agent of a frame has its own id"
                ));
            }
        }
        check_vectors("state", &self.x, dim)
    }
}

impl LineRecord for EstimateFrame {
    const KEYS: &'static [&'static str] = &[
        "k",
        "t",
        "cardinality",
        "components",
        "x",
        "w",
        "P",
        "label",
        "r",
        "cardinality_var",
        "cardinality_dist",
        "sampled_groups",
    ];
    fn from_json(j: &Json) -> std::result::Result<Self, Problem> {
        j.check_keys(Self::KEYS)?;
        Ok(Self {
            k: j.field("k")?.as_index("k")?,
            t: j.field("t")?.as_f64("t")?,
            cardinality: j.field("cardinality")?.as_f64("cardinality")?,
            components: j.field("components")?.as_index("components")? as usize,
            x: j.field("x")?.as_vectors("x")?,
            w: j.field("w")?
                .as_array("w")?
                .iter()
                .map(|v| v.as_f64("w"))
                .collect::<std::result::Result<_, _>>()?,
            p: j.field("P")?.as_matrices("P")?,
            label: match j.get("label") {
                None | Some(Json::Null) => None,
                Some(v) => Some(
                    v.as_array("label")?
                        .iter()
                        .map(|l| {
                            let a = l.as_array("label")?;
                            match a {
                                [b, i] => Ok([b.as_index("label")?, i.as_index("label")?]),
                                _ => Err("label: not a [birth step, index] pair".into()),
                            }
                        })
                        .collect::<std::result::Result<_, Problem>>()?,
                ),
            },
            r: match j.get("r") {
                None | Some(Json::Null) => None,
                Some(v) => Some(
                    v.as_array("r")?
                        .iter()
                        .map(|x| x.as_f64("r"))
                        .collect::<std::result::Result<_, _>>()?,
                ),
            },
            cardinality_var: match j.get("cardinality_var") {
                None | Some(Json::Null) => None,
                Some(v) => Some(v.as_f64("cardinality_var")?),
            },
            cardinality_dist: match j.get("cardinality_dist") {
                None | Some(Json::Null) => None,
                Some(v) => Some(CardinalityDist {
                    offset: v.field("offset")?.as_index("cardinality_dist.offset")? as usize,
                    p: v.field("p")?
                        .as_array("cardinality_dist.p")?
                        .iter()
                        .map(|x| x.as_f64("cardinality_dist.p"))
                        .collect::<std::result::Result<_, _>>()?,
                }),
            },
            sampled_groups: match j.get("sampled_groups") {
                None | Some(Json::Null) => None,
                Some(v) => Some(v.as_index("sampled_groups")? as usize),
            },
        })
    }
    fn k(&self) -> u64 {
        self.k
    }
    fn t(&self) -> f64 {
        self.t
    }
    fn check(&self, dim: &mut Option<usize>) -> std::result::Result<(), Problem> {
        if !(self.cardinality.is_finite() && self.cardinality >= 0.0) {
            return Err("cardinality: not a finite non-negative number".into());
        }
        check_vectors("estimate", &self.x, dim)?;
        let n = self.x.len();
        if self.w.len() != n || self.p.len() != n {
            return Err(problem!(
                "w, P: {} weights and {} covariances for {n} estimates",
                self.w.len(),
                self.p.len()
            ));
        }
        if let Some(i) = self.w.iter().position(|w| !(w.is_finite() && *w > 0.0)) {
            return Err(problem!("w {i}: not a finite positive weight"));
        }
        if let Some(l) = &self.label
            && l.len() != n
        {
            return Err(problem!("label: {} labels for {n} estimates", l.len()));
        }
        if let Some(r) = &self.r {
            if r.len() != n {
                return Err(problem!("r: {} existences for {n} estimates", r.len()));
            }
            if let Some(i) = r.iter().position(|v| !(0.0..=1.0).contains(v)) {
                return Err(problem!("r {i}: not a probability"));
            }
        }
        if let Some(d) = &self.cardinality_dist
            && let Some(i) = d.p.iter().position(|v| !(0.0..=1.0).contains(v))
        {
            return Err(problem!("cardinality_dist.p {i}: not a probability"));
        }
        if let Some(d) = *dim {
            for (i, p) in self.p.iter().enumerate() {
                if p.len() != d || p.iter().any(|r| r.len() != d) {
                    return Err(problem!("P {i}: not a {d} x {d} matrix"));
                }
                if p.iter().flatten().any(|v| !v.is_finite()) {
                    return Err(problem!("P {i}: value is not finite"));
                }
            }
        }
        Ok(())
    }
}

fn parse<T: LineRecord, R: BufRead>(
    name: &str,
    reader: R,
    dim: Option<usize>,
) -> Result<Recorded<T>> {
    let mut dim = dim;
    let mut out: Vec<T> = Vec::new();
    let mut lines = Vec::new();
    let mut last: Option<(u64, f64)> = None;
    for (n, line) in reader.lines().enumerate() {
        if n % 4096 == 0 {
            crate::stop::check(name)?;
        }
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
        lines.push(ln);
    }
    Ok(Recorded {
        name: name.to_string(),
        records: out,
        lines,
    })
}

/// Refuses what is not a regular file (a FIFO or a device would block or never end) and a file
/// over `max_bytes`, before opening it. A missing file passes (opening it says so).
pub fn check_regular_file(path: &Path, max_bytes: u64) -> Result<()> {
    use std::os::unix::fs::FileTypeExt;
    let Ok(meta) = std::fs::metadata(path) else {
        return Ok(());
    };
    let t = meta.file_type();
    let kind = if t.is_fifo() {
        "a FIFO (named pipe)"
    } else if t.is_char_device() || t.is_block_device() {
        "a device"
    } else if t.is_socket() {
        "a socket"
    } else if t.is_dir() {
        "a directory"
    } else {
        ""
    };
    let err = |problem: String| RfsError::Io {
        path: path.display().to_string(),
        problem,
    };
    if !kind.is_empty() {
        return Err(err(format!(
            "is {kind}, not a regular file: only regular files are read (copy the data to a file first)"
        )));
    }
    if meta.len() > max_bytes {
        return Err(err(format!(
            "is {}, over the limit of {} for this input",
            crate::run::output_dir::human_bytes(meta.len() as f64),
            crate::run::output_dir::human_bytes(max_bytes as f64)
        )));
    }
    Ok(())
}

/// The largest scans or truth file read: its records are held in memory (the memory of the
/// machine bounds it further, see the supervisor's `track`).
pub const MAX_RECORDED_BYTES: u64 = 64 << 30;

fn open(path: &Path) -> Result<(String, BufReader<File>)> {
    check_regular_file(path, MAX_RECORDED_BYTES)?;
    let name = path.display().to_string();
    let f = File::open(path).map_err(|e| RfsError::Io {
        path: name.clone(),
        problem: format!("cannot open: {e}"),
    })?;
    Ok((name, BufReader::new(f)))
}

/// Reads a scans file; `dim` is the measurement dimension (`None`: taken from the first measurement).
pub fn read_scans(path: &Path, dim: Option<usize>) -> Result<Vec<Scan>> {
    Ok(read_scans_recorded(path, dim)?.records)
}

/// [`read_scans`], keeping the file's name and each scan's line (for `track`'s messages).
pub fn read_scans_recorded(path: &Path, dim: Option<usize>) -> Result<Recorded<Scan>> {
    let (name, r) = open(path)?;
    parse(&name, r, dim)
}

/// Parses scans from any reader; `name` labels errors.
pub fn parse_scans<R: BufRead>(name: &str, reader: R, dim: Option<usize>) -> Result<Vec<Scan>> {
    Ok(parse(name, reader, dim)?.records)
}

/// Reads a truth file; `dim` is the state dimension (`None`: taken from the first state).
pub fn read_truth(path: &Path, dim: Option<usize>) -> Result<Vec<TruthFrame>> {
    Ok(read_truth_recorded(path, dim)?.records)
}

/// [`read_truth`], keeping the file's name and each frame's line.
pub fn read_truth_recorded(path: &Path, dim: Option<usize>) -> Result<Recorded<TruthFrame>> {
    let (name, r) = open(path)?;
    parse(&name, r, dim)
}

/// Parses truth frames from any reader; `name` labels errors.
pub fn parse_truth<R: BufRead>(
    name: &str,
    reader: R,
    dim: Option<usize>,
) -> Result<Vec<TruthFrame>> {
    Ok(parse(name, reader, dim)?.records)
}

/// Reads an estimates file.
pub fn read_estimates(path: &Path, dim: Option<usize>) -> Result<Vec<EstimateFrame>> {
    let (name, r) = open(path)?;
    Ok(parse(&name, r, dim)?.records)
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

    fn write_record<T: LineRecord + Serialize>(&mut self, rec: &T) -> Result<()> {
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
