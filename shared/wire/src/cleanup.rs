//! Crash leftovers: the files of runs whose processes are all gone (the OOM killer, `kill -9`
//! of the supervisor and its stages). `supervisor run` removes them as it starts and
//! `supervisor clean` on demand.
//!
//! A run `r` owns the files named `rfs_<r:016x>_*` in `/dev/shm` and in iceoryx2's directories,
//! and `rfs-run-<r:016x>/` (the resolved scenario for its stages) in the temporary directory. It
//! is stale when none of its iceoryx2 nodes is alive and its newest file is older than
//! [`GRACE`] (a run that is starting has files before its first node).

use std::path::PathBuf;
use std::time::{Duration, SystemTime};

use crate::error::Result;
use crate::service::RunId;
use crate::sync::{NodeHealth, list_nodes, remove_run};

/// A run without live nodes is left alone while one of its files is younger than this.
pub const GRACE: Duration = Duration::from_secs(30);

/// The directories where a run's files live.
fn dirs() -> Vec<PathBuf> {
    use iceoryx2::prelude::*;
    let cfg = iceoryx2::config::Config::default();
    let p = |b: &[u8]| PathBuf::from(String::from_utf8_lossy(b).into_owned());
    let mut v = vec![
        PathBuf::from("/dev/shm"),
        p(cfg.global.service_dir().as_bytes()),
        p(cfg.global.node_dir().as_bytes()),
    ];
    v.dedup();
    v
}

fn run_of(name: &str) -> Option<RunId> {
    let rest = name
        .strip_prefix("rfs_")
        .or_else(|| name.strip_prefix("rfs-run-"))?;
    let id = rest.get(..16)?;
    (rest.len() == 16 || rest.as_bytes().get(16) == Some(&b'_'))
        .then(|| u64::from_str_radix(id, 16).ok().map(RunId))
        .flatten()
}

/// Every file or directory of run `run` on this machine.
pub fn run_paths(run: RunId) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut scan = |dir: PathBuf| {
        if let Ok(rd) = std::fs::read_dir(&dir) {
            for e in rd.flatten() {
                if run_of(&e.file_name().to_string_lossy()) == Some(run) {
                    out.push(e.path());
                }
            }
        }
    };
    for d in dirs() {
        scan(d);
    }
    scan(std::env::temp_dir());
    out
}

/// The runs that have files on this machine, sorted.
pub fn runs_with_files() -> Vec<RunId> {
    let mut runs = Vec::new();
    for d in dirs().into_iter().chain([std::env::temp_dir()]) {
        if let Ok(rd) = std::fs::read_dir(&d) {
            runs.extend(
                rd.flatten()
                    .filter_map(|e| run_of(&e.file_name().to_string_lossy())),
            );
        }
    }
    runs.sort();
    runs.dedup();
    runs
}

fn newest(paths: &[PathBuf]) -> Option<SystemTime> {
    paths
        .iter()
        .filter_map(|p| std::fs::symlink_metadata(p).and_then(|m| m.modified()).ok())
        .max()
}

/// Whether `run` has no live node and no file younger than [`GRACE`].
pub fn is_stale(run: RunId) -> Result<bool> {
    let nodes = list_nodes(&run.config()?)?;
    if nodes
        .iter()
        .any(|n| matches!(n.health, NodeHealth::Alive | NodeHealth::Undefined))
    {
        return Ok(false);
    }
    let young = newest(&run_paths(run))
        .and_then(|t| t.elapsed().ok())
        .is_none_or(|age| age < GRACE);
    Ok(nodes.iter().any(|n| n.health == NodeHealth::Dead) || !young)
}

/// What [`remove_stale`] removed of one run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Removed {
    /// The run.
    pub run: RunId,
    /// Files and directories removed.
    pub files: usize,
}

/// Removes the files of every stale run (or only lists them with `dry_run`).
pub fn remove_stale(dry_run: bool) -> Result<Vec<Removed>> {
    let mut out = Vec::new();
    for run in runs_with_files() {
        if !is_stale(run)? {
            continue;
        }
        let paths = run_paths(run);
        if !dry_run {
            // iceoryx2's own clean-up first (dead nodes' ports, orphan services), then whatever
            // files it left.
            let _ = remove_run(&run.config()?);
            for p in run_paths(run) {
                let _ = if p.is_dir() {
                    std::fs::remove_dir_all(&p)
                } else {
                    std::fs::remove_file(&p)
                };
            }
        }
        out.push(Removed {
            run,
            files: paths.len(),
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_ids_are_read_from_file_names() {
        let id = RunId(0x0123_4567_89ab_cdef);
        assert_eq!(run_of("rfs_0123456789abcdef_abc.service"), Some(id));
        assert_eq!(run_of("rfs-run-0123456789abcdef"), Some(id));
        assert_eq!(run_of("rfs_0123456789abcdefg"), None);
        assert_eq!(run_of("rfs_01234567"), None);
        assert_eq!(run_of("other_0123456789abcdef_x"), None);
    }
}
