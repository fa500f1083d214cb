//! The run directory: written under a temporary name beside the target and renamed into place by
//! [`RunWriter::finish`], so a failed or interrupted run never leaves a partial or corrupted directory.
//!
//! Files: `summary.json`, `ticks.csv` (one row per tick), `agents.csv` (per tick and true agent),
//! `estimates.csv` (per tick and extracted estimate), `targets.csv` (per tick and target point),
//! `timing.csv` (per-tick wall times; the only file
//! that differs between two runs of one scenario), `scenario.toml` (the scenario as run, with
//! overrides applied) and [`MANIFEST`] (what wrote the directory and which files). The tables
//! ([`run_tables`]) go through a [`TableFormat`]: [`Csv`] by default; another format (the
//! supervisor's Parquet) writes the same tables and values as `ticks.parquet` and so on. The
//! digest and `summary.json` do not depend on the format.
//!
//! # What an output replaces
//! Every output directory ([`AtomicDir`]: `run`, `track`, `scans`) carries a manifest,
//! [`MANIFEST`], naming the kind of output, the program and version, and every file it wrote. An
//! existing `--out` is replaced only when it is an empty directory, or when its manifest says it is
//! an output of the same kind and it holds nothing but the files that manifest lists (plus, for a
//! run, a `figures/` directory of `.png`/`.svg` files, which `supervisor plot` adds). Anything else
//! is refused with the directory and the reason, and left as it was. Replacing removes only the
//! files the old manifest lists (and those figures), one by one, never a whole tree.
//!
//! While an output is being written, `.NAME.lock` beside it is locked (`flock`): a second writer of
//! the same `--out` is refused at once ("in use"). The lock file is removed when the writer is done.

use super::record::TickRecord;
use crate::error::{Result, RfsError};
use crate::scenario::Scenario;
use serde::{Deserialize, Serialize};
use std::fs::{self, File};
use std::io::{BufWriter, Write};
use std::path::{Component, Path, PathBuf};

/// The manifest every output directory carries.
pub const MANIFEST: &str = ".rfs-output.json";
/// The program named in manifests.
const PROGRAM: &str = "rfs-swarm";
/// How many offending names an error lists.
const NAMES_SHOWN: usize = 6;

/// What kind of output a directory holds; an output replaces only one of its own kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutputKind {
    /// `supervisor run`: a run directory (and `figures/` from `supervisor plot`).
    Run,
    /// `supervisor track`: a tracker's estimates and summary.
    Track,
    /// `supervisor scans`: simulated scans and truth.
    Scans,
}

impl OutputKind {
    /// The name used in manifests and messages.
    pub fn name(self) -> &'static str {
        match self {
            OutputKind::Run => "run",
            OutputKind::Track => "track",
            OutputKind::Scans => "scans",
        }
    }
}

/// The content of [`MANIFEST`].
#[derive(Debug, Serialize, Deserialize)]
struct Manifest {
    program: String,
    version: String,
    kind: String,
    /// Every file of the directory as written, sorted (the manifest itself excluded).
    files: Vec<String>,
}

/// Is `name` a plain file name (one normal path component)?
fn plain_name(name: &str) -> bool {
    let mut c = Path::new(name).components();
    matches!((c.next(), c.next()), (Some(Component::Normal(n)), None) if n == name)
}

/// What is at an output's place before it is written.
enum Existing {
    Nothing,
    Empty,
    /// A previous output of the same kind: the files its manifest lists.
    Ours(Manifest),
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> RfsError {
    RfsError::Io {
        path: path.display().to_string(),
        problem: e.to_string(),
    }
}

/// "a, b, c and 4 more".
fn list_names(names: &[String]) -> String {
    let shown = names[..names.len().min(NAMES_SHOWN)].join(", ");
    if names.len() > NAMES_SHOWN {
        format!("{shown} and {} more", names.len() - NAMES_SHOWN)
    } else {
        shown
    }
}

/// A `figures/` directory as `supervisor plot` writes it: regular `.png`/`.svg` files only.
/// Returns the entries that are not (as `figures/NAME`).
fn foreign_figures(dir: &Path) -> Result<Vec<String>> {
    let mut bad = Vec::new();
    for e in fs::read_dir(dir).map_err(|e| io_err(dir, e))? {
        let e = e.map_err(|e| io_err(dir, e))?;
        let name = e.file_name().to_string_lossy().into_owned();
        let ty = e.file_type().map_err(|err| io_err(&e.path(), err))?;
        let figure = ty.is_file() && (name.ends_with(".png") || name.ends_with(".svg"));
        if !figure {
            bad.push(format!(
                "figures/{name}{}",
                if ty.is_dir() { "/" } else { "" }
            ));
        }
    }
    Ok(bad)
}

/// Looks at what is at `out` and decides whether an output of `kind` may replace it.
fn inspect(out: &Path, kind: OutputKind) -> Result<Existing> {
    let meta = match fs::symlink_metadata(out) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Existing::Nothing),
        Err(e) => return Err(io_err(out, e)),
    };
    if meta.file_type().is_symlink() {
        return Err(io_err(
            out,
            "is a symbolic link; refusing to replace it (give the directory itself or another --out)",
        ));
    }
    if !meta.is_dir() {
        return Err(io_err(
            out,
            "exists and is not a directory; refusing to replace it",
        ));
    }
    let mut entries = Vec::new();
    for e in fs::read_dir(out).map_err(|e| io_err(out, e))? {
        let e = e.map_err(|e| io_err(out, e))?;
        let ty = e.file_type().map_err(|err| io_err(&e.path(), err))?;
        entries.push((e.file_name().to_string_lossy().into_owned(), ty));
    }
    if entries.is_empty() {
        return Ok(Existing::Empty);
    }
    let refuse = |why: String| {
        Err(io_err(
            out,
            format!("{why}; refusing to replace it: remove it yourself or choose another --out"),
        ))
    };
    let Some((_, mty)) = entries.iter().find(|(n, _)| n == MANIFEST) else {
        let old = ["summary.json", "scans.jsonl"]
            .iter()
            .any(|f| entries.iter().any(|(n, _)| n == f));
        return refuse(format!(
            "is not empty and has no {MANIFEST}, so it is not an output {PROGRAM} can vouch for{}",
            if old {
                " (outputs written before manifests have none)"
            } else {
                ""
            }
        ));
    };
    if !mty.is_file() {
        return refuse(format!("{MANIFEST} is not a regular file"));
    }
    let mpath = out.join(MANIFEST);
    let text = fs::read_to_string(&mpath).map_err(|e| io_err(&mpath, e))?;
    let m: Manifest = match serde_json::from_str(&text) {
        Ok(m) => m,
        Err(e) => return refuse(format!("its {MANIFEST} is not a valid manifest ({e})")),
    };
    if m.program != PROGRAM {
        return refuse(format!(
            "its {MANIFEST} names another program (`{}`)",
            m.program
        ));
    }
    if let Some(bad) = m.files.iter().find(|f| !plain_name(f) || *f == MANIFEST) {
        return refuse(format!(
            "its {MANIFEST} lists `{bad}`, which is not a plain file name"
        ));
    }
    if m.kind != kind.name() {
        return Err(io_err(
            out,
            format!(
                "holds a `{}` output, and a `{}` output never replaces it; choose another --out",
                m.kind,
                kind.name()
            ),
        ));
    }
    let mut foreign = Vec::new();
    for (name, ty) in &entries {
        if name == MANIFEST {
            continue;
        }
        if kind == OutputKind::Run && name == "figures" && ty.is_dir() {
            foreign.extend(foreign_figures(&out.join(name))?);
        } else if !(ty.is_file() && m.files.contains(name)) {
            foreign.push(format!("{name}{}", if ty.is_dir() { "/" } else { "" }));
        }
    }
    if !foreign.is_empty() {
        foreign.sort();
        return refuse(format!(
            "holds {} that {PROGRAM} did not write (not in its {MANIFEST})",
            list_names(&foreign)
        ));
    }
    Ok(Existing::Ours(m))
}

/// Checks, before anything starts, that an output of `kind` may be written at `out`: nothing is
/// there, an empty directory, or a previous output of the same kind (see the module docs).
/// [`AtomicDir::create`] checks again, under the lock.
pub fn check_output(out: &Path, kind: OutputKind) -> Result<()> {
    out.file_name()
        .ok_or_else(|| io_err(out, "has no directory name"))?;
    inspect(out, kind).map(|_| ())
}

/// The parent directory of `out` (`.` for a bare name).
fn parent_of(out: &Path) -> PathBuf {
    match out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// The first name `.NAME.WHAT-PID[-N]` in `parent` that does not exist yet, created as a directory.
/// Removes the temporary directories `.NAME.partial-PID[-N]` that a killed writer of `NAME`
/// left (SIGKILL, the OOM killer): those whose process is gone. Called under the lock of
/// `NAME`, so no live writer of it can own one; a live process's partial directory is kept.
fn remove_dead_partials(parent: &Path, name: &str) {
    let prefix = format!(".{name}.partial-");
    let Ok(rd) = fs::read_dir(parent) else {
        return;
    };
    for e in rd.flatten() {
        let file = e.file_name().to_string_lossy().into_owned();
        let Some(rest) = file.strip_prefix(&prefix) else {
            continue;
        };
        let Ok(pid) = rest.split('-').next().unwrap_or("").parse::<u32>() else {
            continue;
        };
        // A zombie (killed, not yet reaped by its parent) is gone too.
        let alive = fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|s| {
            s.rsplit_once(") ")
                .and_then(|(_, r)| r.chars().next())
                .is_some_and(|state| state != 'Z' && state != 'X')
        });
        let is_dir = e.file_type().is_ok_and(|t| t.is_dir());
        if !alive && is_dir {
            match fs::remove_dir_all(e.path()) {
                Ok(()) => tracing::info!(
                    "removed {} (left by a writer that was killed)",
                    e.path().display()
                ),
                Err(err) => tracing::warn!("cannot remove {}: {err}", e.path().display()),
            }
        }
    }
}

fn fresh_dir(parent: &Path, name: &str, what: &str) -> Result<PathBuf> {
    let pid = std::process::id();
    for n in 0..1000 {
        let p = if n == 0 {
            parent.join(format!(".{name}.{what}-{pid}"))
        } else {
            parent.join(format!(".{name}.{what}-{pid}-{n}"))
        };
        match fs::create_dir(&p) {
            Ok(()) => return Ok(p),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(io_err(&p, e)),
        }
    }
    Err(io_err(
        parent,
        format!("no free name for .{name}.{what}-{pid}"),
    ))
}

/// The lock of one output place: `.NAME.lock` beside it, `flock`ed. Removed (then unlocked) on drop.
struct OutputLock {
    path: PathBuf,
    file: File,
}

impl OutputLock {
    /// Takes the lock of `out` or says who holds it.
    fn take(out: &Path, parent: &Path, name: &str) -> Result<Self> {
        let path = parent.join(format!(".{name}.lock"));
        // The lock file is removed by whoever held it, so a file opened here may be unlinked
        // before it is locked: lock, then check that the file at `path` is still this one.
        for _ in 0..100 {
            let mut file = fs::OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(&path)
                .map_err(|e| io_err(&path, e))?;
            match file.try_lock() {
                Ok(()) => {}
                Err(fs::TryLockError::WouldBlock) => {
                    let holder = fs::read_to_string(&path).unwrap_or_default();
                    let holder = holder.trim();
                    return Err(io_err(
                        out,
                        format!(
                            "in use: another {PROGRAM} process{} is writing it (lock {}); wait for it to finish or choose another --out",
                            if holder.is_empty() {
                                String::new()
                            } else {
                                format!(" (pid {holder})")
                            },
                            path.display()
                        ),
                    ));
                }
                Err(fs::TryLockError::Error(e)) => return Err(io_err(&path, e)),
            }
            if same_file(&file, &path) {
                file.set_len(0).map_err(|e| io_err(&path, e))?;
                writeln!(file, "{}", std::process::id()).map_err(|e| io_err(&path, e))?;
                return Ok(Self { path, file });
            }
        }
        Err(io_err(
            &path,
            "could not be locked (it keeps being replaced)",
        ))
    }
}

#[cfg(unix)]
fn same_file(f: &File, path: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (f.metadata(), fs::metadata(path)) {
        (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
        _ => false,
    }
}

#[cfg(not(unix))]
fn same_file(_: &File, path: &Path) -> bool {
    path.exists()
}

impl Drop for OutputLock {
    fn drop(&mut self) {
        // Unlinked while still locked, so no one can lock this file and then lose it.
        let _ = fs::remove_file(&self.path);
        let _ = self.file.unlock();
    }
}

/// A directory written under a temporary name beside its destination and moved into place by
/// [`AtomicDir::commit`]; dropped without a commit (an error, a stop, a panic), it removes itself.
/// It holds the destination's lock from creation to commit or drop.
pub struct AtomicDir {
    out: PathBuf,
    tmp: PathBuf,
    kind: OutputKind,
    committed: bool,
    /// Dropped after the temporary directory is removed.
    _lock: OutputLock,
}

impl AtomicDir {
    /// Starts writing an output of `kind` at `out`: takes the lock of `out` (refused "in use"
    /// when another process holds it), checks that `out` may be replaced (see the module docs)
    /// and creates the temporary directory `.NAME.partial-PID` beside it.
    pub fn create(out: &Path, kind: OutputKind) -> Result<Self> {
        let name = out
            .file_name()
            .ok_or_else(|| io_err(out, "has no directory name"))?
            .to_string_lossy()
            .into_owned();
        let parent = parent_of(out);
        fs::create_dir_all(&parent).map_err(|e| io_err(&parent, e))?;
        let lock = OutputLock::take(out, &parent, &name)?;
        remove_dead_partials(&parent, &name);
        inspect(out, kind)?;
        let tmp = fresh_dir(&parent, &name, "partial")?;
        Ok(Self {
            out: out.to_path_buf(),
            tmp,
            kind,
            committed: false,
            _lock: lock,
        })
    }

    /// Where to write the files for now.
    pub fn path(&self) -> &Path {
        &self.tmp
    }

    /// Writes the manifest of what is in the temporary directory (regular files only).
    fn write_manifest(&self) -> Result<()> {
        let mut files = Vec::new();
        for e in fs::read_dir(&self.tmp).map_err(|e| io_err(&self.tmp, e))? {
            let e = e.map_err(|e| io_err(&self.tmp, e))?;
            let name = e.file_name().to_string_lossy().into_owned();
            let ty = e.file_type().map_err(|err| io_err(&e.path(), err))?;
            if !ty.is_file() || !plain_name(&name) || name == MANIFEST {
                return Err(io_err(
                    &e.path(),
                    "is not a regular file written by this output",
                ));
            }
            files.push(name);
        }
        files.sort();
        let m = Manifest {
            program: PROGRAM.into(),
            version: env!("CARGO_PKG_VERSION").into(),
            kind: self.kind.name().into(),
            files,
        };
        let text = serde_json::to_string_pretty(&m).map_err(|e| io_err(&self.tmp, e))?;
        let p = self.tmp.join(MANIFEST);
        fs::write(&p, text + "\n").map_err(|e| io_err(&p, e))
    }

    /// Writes the manifest and moves the directory into place, replacing a previous output of the
    /// same kind (checked again here). The previous output is moved aside first, so `out` is at
    /// every moment either the old output or the new one, and then only its own files are removed.
    pub fn commit(mut self) -> Result<PathBuf> {
        self.write_manifest()?;
        let parent = parent_of(&self.out);
        match inspect(&self.out, self.kind)? {
            // rename(2) replaces an empty directory; one that is no longer empty makes it fail.
            Existing::Nothing | Existing::Empty => {
                fs::rename(&self.tmp, &self.out).map_err(|e| {
                    // Something turned up there meanwhile: say what.
                    inspect(&self.out, self.kind)
                        .err()
                        .unwrap_or_else(|| io_err(&self.out, e))
                })?;
            }
            Existing::Ours(old) => {
                let name = self
                    .out
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default();
                let aside_slot = fresh_dir(&parent, &name, "old")?;
                // A directory renames onto an empty one: the slot just reserved the name.
                if let Err(e) = fs::rename(&self.out, &aside_slot) {
                    let _ = fs::remove_dir(&aside_slot);
                    return Err(io_err(&self.out, e));
                }
                if let Err(e) = fs::rename(&self.tmp, &self.out) {
                    let _ = fs::rename(&aside_slot, &self.out);
                    return Err(io_err(&self.out, e));
                }
                remove_output(&aside_slot, &old);
            }
        }
        self.committed = true;
        Ok(self.out.clone())
    }
}

/// Removes a previous output moved aside to `dir`: the files its manifest lists, the figures,
/// the manifest, then the (now empty) directories. Whatever else turned up there is kept, and
/// so is `dir`, with a warning.
fn remove_output(dir: &Path, m: &Manifest) {
    let is_file = |p: &Path| fs::symlink_metadata(p).is_ok_and(|t| t.file_type().is_file());
    for f in &m.files {
        let p = dir.join(f);
        if is_file(&p) {
            let _ = fs::remove_file(&p);
        }
    }
    let figures = dir.join("figures");
    if m.kind == OutputKind::Run.name()
        && fs::symlink_metadata(&figures).is_ok_and(|t| t.is_dir())
        && let Ok(rd) = fs::read_dir(&figures)
    {
        for e in rd.flatten() {
            let n = e.file_name().to_string_lossy().into_owned();
            if e.file_type().is_ok_and(|t| t.is_file())
                && (n.ends_with(".png") || n.ends_with(".svg"))
            {
                let _ = fs::remove_file(e.path());
            }
        }
        let _ = fs::remove_dir(&figures);
    }
    let _ = fs::remove_file(dir.join(MANIFEST));
    if let Err(e) = fs::remove_dir(dir) {
        tracing::warn!(
            "the previous output was moved to {} and kept: it holds files {PROGRAM} did not write ({e})",
            dir.display()
        );
    }
}

impl Drop for AtomicDir {
    fn drop(&mut self) {
        if !self.committed {
            // Our own temporary directory (created fresh by `create`), before the lock goes.
            let _ = fs::remove_dir_all(&self.tmp);
        }
    }
}

// ---- Output size ----

/// Roughly how many bytes a run of `s` writes: the CSV rows per tick (about 20 bytes per number,
/// as f64 values print at full precision) times the ticks, with every agent the scenario starts
/// or gives birth to alive throughout (so an estimate from above, within a factor of about 1.5).
pub fn estimate_run_bytes(s: &Scenario) -> f64 {
    const F: f64 = 20.0; // a full-precision f64 and its comma
    const SMALL: f64 = 5.0; // an id, a count, a flag
    let ticks = s.spec.steps as f64 + 1.0;
    let kw = (s.spec.steps.max(1) as f64).log10().floor() + 2.0; // k and its comma
    let n0 = s.initial.len() as f64;
    let births: usize = s
        .spec
        .plant
        .as_ref()
        .map(|p| p.births.iter().map(|b| b.count).sum())
        .unwrap_or(0);
    let agents = n0 + births as f64;
    let nx = s.model.nx() as f64;
    let nu = s.model.nu().max(3) as f64;
    let npos = s.model.position_indices.len() as f64;
    let axes = npos.min(3.0);
    let targets = s.targets.len() as f64;
    let row = kw + F; // k, t
    let per_tick = (row + 8.0 * F + 4.0 * SMALL + n0 * axes * F) // ticks.csv
        + agents * (row + 2.0 * SMALL + (nx + nu) * F) // agents.csv
        + agents * (row + SMALL + nx * F) // estimates.csv (about one estimate per agent)
        + targets * (row + SMALL + npos * F) // targets.csv
        + (kw + 2.0 * F); // timing.csv
    ticks * per_tick + 64.0 * 1024.0 // summary.json, scenario.toml, manifest
}

/// Bytes free for an unprivileged writer on the filesystem of `dir` (`None` when unknown).
#[cfg(unix)]
pub fn available_space(dir: &Path) -> Option<u64> {
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(dir.as_os_str().as_bytes()).ok()?;
    let mut st: libc::statvfs = unsafe { std::mem::zeroed() };
    // SAFETY: `c` is a NUL-terminated path and `st` a valid statvfs to fill.
    if unsafe { libc::statvfs(c.as_ptr(), &mut st) } != 0 {
        return None;
    }
    Some((st.f_bavail as u64).saturating_mul(st.f_frsize as u64))
}

/// Bytes free on the filesystem of `dir` (unknown off Unix).
#[cfg(not(unix))]
pub fn available_space(_dir: &Path) -> Option<u64> {
    None
}

/// "2.1 TB", "80 GB", "512 B" (decimal units).
pub fn human_bytes(b: f64) -> String {
    let units = ["B", "kB", "MB", "GB", "TB", "PB", "EB", "ZB", "YB"];
    let mut v = b.max(0.0);
    let mut u = 0;
    while v >= 1000.0 && u + 1 < units.len() {
        v /= 1000.0;
        u += 1;
    }
    if v < 10.0 && u > 0 {
        format!("{v:.1} {}", units[u])
    } else {
        format!("{v:.0} {}", units[u])
    }
}

/// The nearest directory at or above `out`'s parent that exists (where the output will live).
fn existing_ancestor(out: &Path) -> PathBuf {
    let mut p = parent_of(out);
    loop {
        if p.is_dir() {
            return p;
        }
        match p.parent() {
            Some(q) if !q.as_os_str().is_empty() => p = q.to_path_buf(),
            _ => return PathBuf::from("."),
        }
    }
}

/// Checks, before a run of `s` starts, that `out` may be written (see [`check_output`]) and that
/// its filesystem has room for the run's estimated output ([`estimate_run_bytes`]).
pub fn check_run_output(s: &Scenario, out: &Path) -> Result<()> {
    check_output(out, OutputKind::Run)?;
    let need = estimate_run_bytes(s);
    let fs_dir = existing_ancestor(out);
    let fs_dir = fs::canonicalize(&fs_dir).unwrap_or(fs_dir);
    if let Some(free) = available_space(&fs_dir)
        && need > free as f64
    {
        return Err(io_err(
            out,
            format!(
                "run needs about {} for {} ticks; {} has {} free (lower `steps` or choose another --out)",
                human_bytes(need),
                s.spec.steps,
                fs_dir.display(),
                human_bytes(free as f64)
            ),
        ));
    }
    Ok(())
}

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
            .map_err(|e| io_err(&self.path, e))
    }

    fn close(mut self: Box<Self>) -> Result<()> {
        self.w.flush().map_err(|e| io_err(&self.path, e))
    }
}

impl TableFormat for Csv {
    fn extension(&self) -> &'static str {
        "csv"
    }

    fn create(&self, path: &Path, spec: &TableSpec) -> Result<Box<dyn TableSink>> {
        let mut w = BufWriter::new(File::create(path).map_err(|e| io_err(path, e))?);
        writeln!(w, "{}", spec.column_names().join(",")).map_err(|e| io_err(path, e))?;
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
        let f = File::open(path).map_err(|e| io_err(path, e))?;
        let mut lines = std::io::BufReader::new(f).lines();
        let header = lines
            .next()
            .ok_or_else(|| io_err(path, "empty file (no header)"))?
            .map_err(|e| io_err(path, e))?;
        let header: Vec<&str> = header.split(',').collect();
        let mut want = Vec::new();
        for n in names {
            let i = header
                .iter()
                .position(|h| h == n)
                .ok_or_else(|| io_err(path, format!("no column `{n}`")))?;
            let kind = spec
                .columns
                .iter()
                .find(|(c, _)| c == n)
                .map_or(ColumnKind::Float, |c| c.1);
            want.push((i, kind));
        }
        let mut cells = Vec::with_capacity(names.len());
        for (ln, line) in lines.enumerate() {
            let line = line.map_err(|e| io_err(path, e))?;
            let fields: Vec<&str> = line.split(',').collect();
            if fields.len() != header.len() {
                return Err(io_err(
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
                let bad = || io_err(path, format!("line {}: `{f}` is not a number", ln + 2));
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
        fs::write(tmp.join("scenario.toml"), scenario_toml).map_err(|e| io_err(&tmp, e))?;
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
            return Err(io_err(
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
                return Err(io_err(&path, "a row without an agent id"));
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
        let text = serde_json::to_string_pretty(summary).map_err(|e| io_err(&tmp, e))?;
        fs::write(tmp.join("summary.json"), text + "\n").map_err(|e| io_err(&tmp, e))?;
        self.dir.commit()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::record::AgentRecord;

    fn cols() -> Columns {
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

    /// Every path under `dir` with its type and contents, sorted: equal before and after means
    /// byte for byte untouched.
    fn snapshot(dir: &Path) -> Vec<(String, String)> {
        fn walk(base: &Path, d: &Path, out: &mut Vec<(String, String)>) {
            for e in fs::read_dir(d).unwrap().flatten() {
                let p = e.path();
                let rel = p.strip_prefix(base).unwrap().display().to_string();
                let ty = e.file_type().unwrap();
                if ty.is_dir() {
                    out.push((rel, "dir".into()));
                    walk(base, &p, out);
                } else if ty.is_symlink() {
                    out.push((rel, format!("link {:?}", fs::read_link(&p).unwrap())));
                } else {
                    out.push((rel, format!("{:?}", fs::read(&p).unwrap())));
                }
            }
        }
        let mut v = Vec::new();
        walk(dir, dir, &mut v);
        v.sort();
        v
    }

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = fs::read_dir(dir)
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    /// A finished output of `kind` at `out` holding `files`.
    fn output(out: &Path, kind: OutputKind, files: &[&str]) {
        let d = AtomicDir::create(out, kind).unwrap();
        for f in files {
            fs::write(d.path().join(f), format!("{f} of {}", kind.name())).unwrap();
        }
        d.commit().unwrap();
    }

    fn err_of<T>(r: Result<T>) -> String {
        match r {
            Ok(_) => panic!("expected an error"),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn a_user_directory_with_a_summary_is_refused_and_left_byte_for_byte() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path().join("D");
        fs::create_dir_all(d.join("sub")).unwrap();
        fs::write(d.join("notes.txt"), "x\n").unwrap();
        fs::write(d.join("summary.json"), "{}\n").unwrap();
        fs::write(d.join("sub/keep.bin"), [0u8, 1, 2]).unwrap();
        let before = snapshot(dir.path());
        for kind in [OutputKind::Run, OutputKind::Track, OutputKind::Scans] {
            let e = err_of(AtomicDir::create(&d, kind));
            assert!(e.contains(&d.display().to_string()), "{e}");
            assert!(e.contains(MANIFEST) && e.contains("refusing"), "{e}");
            assert!(check_output(&d, kind).is_err());
        }
        let e = err_of(RunWriter::create(&d, &cols(), ""));
        assert!(e.contains("refusing"), "{e}");
        assert_eq!(
            snapshot(dir.path()),
            before,
            "nothing changed, nothing left beside it"
        );
    }

    #[test]
    fn a_previous_output_is_replaced_with_its_figures_and_only_them() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("run");
        output(
            &out,
            OutputKind::Run,
            &["summary.json", "ticks.csv", "old.csv"],
        );
        let m: Manifest =
            serde_json::from_str(&fs::read_to_string(out.join(MANIFEST)).unwrap()).unwrap();
        assert_eq!(m.kind, "run");
        assert_eq!(m.program, PROGRAM);
        assert_eq!(m.version, env!("CARGO_PKG_VERSION"));
        assert_eq!(m.files, ["old.csv", "summary.json", "ticks.csv"]);
        // `supervisor plot` adds figures/.
        fs::create_dir(out.join("figures")).unwrap();
        fs::write(out.join("figures/positions.png"), "png").unwrap();
        fs::write(out.join("figures/positions.svg"), "svg").unwrap();
        output(&out, OutputKind::Run, &["summary.json", "ticks.csv"]);
        assert_eq!(names(&out), [MANIFEST, "summary.json", "ticks.csv"]);
        assert_eq!(
            names(dir.path()),
            ["run"],
            "no lock, partial or old directory left"
        );
        // An empty directory is replaced too.
        let empty = dir.path().join("empty");
        fs::create_dir(&empty).unwrap();
        output(&empty, OutputKind::Track, &["summary.json"]);
        assert_eq!(names(&empty), [MANIFEST, "summary.json"]);
    }

    #[test]
    fn anything_not_in_the_manifest_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("run");
        type Spoil = Box<dyn Fn(&Path)>;
        let cases: Vec<(&str, Spoil, &str)> = vec![
            (
                "an extra file",
                Box::new(|o| fs::write(o.join("notes.txt"), "mine").unwrap()),
                "notes.txt",
            ),
            (
                "an extra directory",
                Box::new(|o| fs::create_dir(o.join("sub")).unwrap()),
                "sub/",
            ),
            (
                "a listed name that is a directory now",
                Box::new(|o| {
                    fs::remove_file(o.join("ticks.csv")).unwrap();
                    fs::create_dir(o.join("ticks.csv")).unwrap();
                }),
                "ticks.csv/",
            ),
            (
                "a non-figure in figures/",
                Box::new(|o| {
                    fs::create_dir(o.join("figures")).unwrap();
                    fs::write(o.join("figures/a.png"), "png").unwrap();
                    fs::write(o.join("figures/notes.txt"), "mine").unwrap();
                }),
                "figures/notes.txt",
            ),
            (
                "a directory in figures/",
                Box::new(|o| fs::create_dir_all(o.join("figures/mine")).unwrap()),
                "figures/mine/",
            ),
            (
                "a manifest of another kind",
                Box::new(|o| {
                    let p = o.join(MANIFEST);
                    let t = fs::read_to_string(&p)
                        .unwrap()
                        .replace("\"run\"", "\"scans\"");
                    fs::write(p, t).unwrap();
                }),
                "holds a `scans` output",
            ),
            (
                "a manifest naming a path outside",
                Box::new(|o| {
                    let p = o.join(MANIFEST);
                    let t = fs::read_to_string(&p)
                        .unwrap()
                        .replace("\"ticks.csv\"", "\"../ticks.csv\"");
                    fs::write(p, t).unwrap();
                }),
                "not a plain file name",
            ),
            (
                "a broken manifest",
                Box::new(|o| fs::write(o.join(MANIFEST), "{").unwrap()),
                "not a valid manifest",
            ),
            (
                "a manifest of another program",
                Box::new(|o| {
                    let p = o.join(MANIFEST);
                    let t = fs::read_to_string(&p).unwrap().replace(PROGRAM, "other");
                    fs::write(p, t).unwrap();
                }),
                "another program",
            ),
        ];
        for (what, spoil, needle) in cases {
            if out.exists() {
                fs::remove_dir_all(&out).unwrap();
            }
            output(&out, OutputKind::Run, &["summary.json", "ticks.csv"]);
            spoil(&out);
            let before = snapshot(dir.path());
            let e = err_of(AtomicDir::create(&out, OutputKind::Run));
            assert!(e.contains(needle), "{what}: {e}");
            assert!(e.contains(&out.display().to_string()), "{what}: {e}");
            assert_eq!(snapshot(dir.path()), before, "{what}: left as it was");
        }
    }

    #[test]
    fn an_output_never_replaces_one_of_another_kind() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("D");
        output(&out, OutputKind::Run, &["summary.json"]);
        let before = snapshot(dir.path());
        for kind in [OutputKind::Track, OutputKind::Scans] {
            let e = err_of(AtomicDir::create(&out, kind));
            assert!(e.contains("holds a `run` output"), "{e}");
            assert!(
                e.contains(&format!("a `{}` output never replaces it", kind.name())),
                "{e}"
            );
        }
        assert_eq!(snapshot(dir.path()), before);
    }

    #[test]
    fn symlinks_and_files_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("file");
        fs::write(&file, "x").unwrap();
        assert!(err_of(AtomicDir::create(&file, OutputKind::Run)).contains("not a directory"));
        #[cfg(unix)]
        {
            let real = dir.path().join("real");
            output(&real, OutputKind::Run, &["summary.json"]);
            let link = dir.path().join("link");
            std::os::unix::fs::symlink(&real, &link).unwrap();
            let before = snapshot(dir.path());
            let e = err_of(AtomicDir::create(&link, OutputKind::Run));
            assert!(e.contains("symbolic link"), "{e}");
            assert_eq!(snapshot(dir.path()), before);
        }
    }

    #[test]
    fn a_second_writer_is_refused_while_the_first_writes() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("run");
        let first = AtomicDir::create(&out, OutputKind::Run).unwrap();
        let e = err_of(AtomicDir::create(&out, OutputKind::Run));
        assert!(e.contains("in use"), "{e}");
        assert!(e.contains(&format!("pid {}", std::process::id())), "{e}");
        // Another place in the same parent is not affected.
        drop(AtomicDir::create(&dir.path().join("other"), OutputKind::Run).unwrap());
        fs::write(first.path().join("summary.json"), "{}").unwrap();
        first.commit().unwrap();
        assert_eq!(names(dir.path()), ["run"], "the lock file is gone");
        // Free again.
        output(&out, OutputKind::Run, &["summary.json"]);
    }

    #[test]
    fn errors_and_panics_remove_the_partial_directory_and_the_lock() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("run");
        output(&out, OutputKind::Run, &["summary.json"]);
        let before = snapshot(dir.path());
        let r = std::panic::catch_unwind(|| {
            let d = AtomicDir::create(&out, OutputKind::Run).unwrap();
            fs::write(d.path().join("ticks.csv"), "half").unwrap();
            assert_eq!(
                names(dir.path()).len(),
                3,
                "run, its lock, the partial directory"
            );
            panic!("mid-run");
        });
        assert!(r.is_err());
        assert_eq!(
            snapshot(dir.path()),
            before,
            "the previous output is untouched"
        );
        // A commit that is refused (the place changed meanwhile) leaves nothing either.
        let d = AtomicDir::create(&out, OutputKind::Run).unwrap();
        fs::write(out.join("notes.txt"), "written during the run").unwrap();
        let before = snapshot(dir.path());
        let e = err_of(d.commit());
        assert!(e.contains("notes.txt"), "{e}");
        assert_ne!(snapshot(dir.path()), before);
        let mut left = names(dir.path());
        left.retain(|n| n != "run");
        assert!(left.is_empty(), "{left:?}");
        assert!(out.join("notes.txt").exists() && out.join("summary.json").exists());
    }

    #[test]
    fn the_size_estimate_is_close_from_above_and_reads_well() {
        let cfg = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/case1_l2q_qn.toml");
        let s = Scenario::load(&cfg, &[]).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("run");
        crate::run::run_in_process(&s, &out, &mut |_, _| {}).unwrap();
        let written: u64 = fs::read_dir(&out)
            .unwrap()
            .flatten()
            .map(|e| e.metadata().unwrap().len())
            .sum();
        let est = estimate_run_bytes(&s);
        assert!(
            est >= written as f64 && est < 3.0 * written as f64 + 65536.0,
            "estimate {est} for {written} bytes written"
        );
        let big = Scenario::load(&cfg, &["steps=1000000000000".into()]).unwrap();
        let e = estimate_run_bytes(&big);
        assert!(e > 1e14, "{e}");
        assert_eq!(human_bytes(2.1e12), "2.1 TB");
        assert_eq!(human_bytes(80.4e9), "80 GB");
        assert_eq!(human_bytes(512.0), "512 B");
        assert_eq!(human_bytes(999.6e3), "1000 kB");
        assert!(available_space(dir.path()).is_some_and(|b| b > 0));
        let e = err_of(check_run_output(&big, &out));
        assert!(
            e.contains("run needs about") && e.contains("for 1000000000000 ticks"),
            "{e}"
        );
        assert!(e.contains("free"), "{e}");
    }
}
