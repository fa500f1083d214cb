//! Output directories (`run`, `track`, `scans`): written under a temporary name beside the target
//! and renamed into place ([`AtomicDir`]), so a failed or interrupted output never leaves a
//! partial or corrupted directory; and whether a run's directory fits on its filesystem.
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

use crate::error::{Result, RfsError};
use crate::scenario::Scenario;
use serde::{Deserialize, Serialize};
use std::fs::{self, File};
use std::io::Write;
use std::path::{Component, Path, PathBuf};

/// The manifest every output directory carries.
pub const MANIFEST: &str = ".rfs-output.json";
/// The program named in manifests.
#[doc(hidden)] // not API: public for the unit tests
pub const PROGRAM: &str = "rfs-swarm";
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
#[doc(hidden)] // not API: public for the unit tests
pub struct Manifest {
    pub program: String,
    pub version: String,
    pub kind: String,
    /// Every file of the directory as written, sorted (the manifest itself excluded).
    pub files: Vec<String>,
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
    for e in fs::read_dir(dir).map_err(|e| RfsError::io(dir, e))? {
        let e = e.map_err(|e| RfsError::io(dir, e))?;
        let name = e.file_name().to_string_lossy().into_owned();
        let ty = e.file_type().map_err(|err| RfsError::io(&e.path(), err))?;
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
        Err(e) => return Err(RfsError::io(out, e)),
    };
    if meta.file_type().is_symlink() {
        return Err(RfsError::io(
            out,
            "is a symbolic link; refusing to replace it (give the directory itself or another --out)",
        ));
    }
    if !meta.is_dir() {
        return Err(RfsError::io(
            out,
            "exists and is not a directory; refusing to replace it",
        ));
    }
    let mut entries = Vec::new();
    for e in fs::read_dir(out).map_err(|e| RfsError::io(out, e))? {
        let e = e.map_err(|e| RfsError::io(out, e))?;
        let ty = e.file_type().map_err(|err| RfsError::io(&e.path(), err))?;
        entries.push((e.file_name().to_string_lossy().into_owned(), ty));
    }
    if entries.is_empty() {
        return Ok(Existing::Empty);
    }
    let refuse = |why: String| {
        Err(RfsError::io(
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
    let text = fs::read_to_string(&mpath).map_err(|e| RfsError::io(&mpath, e))?;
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
        return Err(RfsError::io(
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
        .ok_or_else(|| RfsError::io(out, "has no directory name"))?;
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
            Err(e) => return Err(RfsError::io(&p, e)),
        }
    }
    Err(RfsError::io(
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
                .map_err(|e| RfsError::io(&path, e))?;
            match file.try_lock() {
                Ok(()) => {}
                Err(fs::TryLockError::WouldBlock) => {
                    let holder = fs::read_to_string(&path).unwrap_or_default();
                    let holder = holder.trim();
                    return Err(RfsError::io(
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
                Err(fs::TryLockError::Error(e)) => return Err(RfsError::io(&path, e)),
            }
            if same_file(&file, &path) {
                file.set_len(0).map_err(|e| RfsError::io(&path, e))?;
                writeln!(file, "{}", std::process::id()).map_err(|e| RfsError::io(&path, e))?;
                return Ok(Self { path, file });
            }
        }
        Err(RfsError::io(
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
            .ok_or_else(|| RfsError::io(out, "has no directory name"))?
            .to_string_lossy()
            .into_owned();
        let parent = parent_of(out);
        fs::create_dir_all(&parent).map_err(|e| RfsError::io(&parent, e))?;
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
        for e in fs::read_dir(&self.tmp).map_err(|e| RfsError::io(&self.tmp, e))? {
            let e = e.map_err(|e| RfsError::io(&self.tmp, e))?;
            let name = e.file_name().to_string_lossy().into_owned();
            let ty = e.file_type().map_err(|err| RfsError::io(&e.path(), err))?;
            if !ty.is_file() || !plain_name(&name) || name == MANIFEST {
                return Err(RfsError::io(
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
        let text = serde_json::to_string_pretty(&m).map_err(|e| RfsError::io(&self.tmp, e))?;
        let p = self.tmp.join(MANIFEST);
        fs::write(&p, text + "\n").map_err(|e| RfsError::io(&p, e))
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
                        .unwrap_or_else(|| RfsError::io(&self.out, e))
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
                    return Err(RfsError::io(&self.out, e));
                }
                if let Err(e) = fs::rename(&self.tmp, &self.out) {
                    let _ = fs::rename(&aside_slot, &self.out);
                    return Err(RfsError::io(&self.out, e));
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
        return Err(RfsError::io(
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
