//! Crash leftovers: the files of runs whose processes are all gone (the OOM killer, `kill -9`
//! of the supervisor and its stages). `supervisor run` removes them as it starts and
//! `supervisor clean` on demand.
//!
//! A run `r` owns the files named `rfs_<r:016x>_*` in `/dev/shm`, in iceoryx2's directories (its
//! root, `services/`, `nodes/` and each node's own `nodes/<id>/`), and `rfs-run-<r:016x>/` (the resolved scenario for its stages) in the temporary directory. It
//! is stale when none of its iceoryx2 nodes is alive and its newest file is older than
//! [`GRACE`] (a run that is starting has files before its first node).

use std::path::PathBuf;
use std::time::{Duration, SystemTime};

use crate::error::Result;
use crate::service::RunId;
use crate::sync::{NodeHealth, list_nodes, remove_run};

/// A run without live nodes is left alone while one of its files is younger than this.
pub const GRACE: Duration = Duration::from_secs(30);

/// iceoryx2's directories: its root (event sockets), services and nodes.
fn iceoryx2_dirs(cfg: &iceoryx2::config::Config) -> Vec<PathBuf> {
    use iceoryx2::prelude::*;
    let p = |b: &[u8]| PathBuf::from(String::from_utf8_lossy(b).into_owned());
    let mut v = vec![
        p(cfg.global.root_path().as_bytes()),
        p(cfg.global.service_dir().as_bytes()),
        p(cfg.global.node_dir().as_bytes()),
    ];
    v.dedup();
    v
}

/// The directories where a run's files live: `/dev/shm`, iceoryx2's directories, and each
/// node's own directory (`<node dir>/<node id>/`, details and tags), found by listing.
fn dirs() -> Vec<PathBuf> {
    let cfg = iceoryx2::config::Config::default();
    let mut v = vec![PathBuf::from("/dev/shm")];
    v.extend(iceoryx2_dirs(&cfg));
    v.extend(node_subdirs(&cfg));
    v
}

/// The nodes' own directories (named by the node id in decimal).
fn node_subdirs(cfg: &iceoryx2::config::Config) -> Vec<PathBuf> {
    use iceoryx2::prelude::*;
    let node_dir =
        PathBuf::from(String::from_utf8_lossy(cfg.global.node_dir().as_bytes()).into_owned());
    let Ok(rd) = std::fs::read_dir(&node_dir) else {
        return Vec::new();
    };
    rd.flatten()
        .filter(|e| {
            e.file_name()
                .to_string_lossy()
                .bytes()
                .all(|b| b.is_ascii_digit())
        })
        .map(|e| e.path())
        .filter(|p| p.is_dir())
        .collect()
}

/// Whether file `name` belongs to the processes whose iceoryx2 prefix is `prefix`
/// (`rfs_<run>_`, or `rfs_<run>_<domain>_` in a named domain). The files of the same run in a
/// named domain also start with `rfs_<run>_`, followed by the domain (1-16 lowercase letters or
/// digits) and `_`; iceoryx2's own names after the prefix are 40-digit hashes, node ids of
/// about 30 digits or `node.details`, so they are never taken for a domain.
pub fn has_prefix(name: &str, prefix: &str) -> bool {
    let Some(rest) = name.strip_prefix(prefix) else {
        return false;
    };
    let seg = rest
        .bytes()
        .take_while(|b| b.is_ascii_lowercase() || b.is_ascii_digit())
        .count();
    !((1..=16).contains(&seg) && rest.as_bytes().get(seg) == Some(&b'_'))
}

/// Removes every file of iceoryx2 prefix `prefix` from `/dev/shm` and iceoryx2's directories,
/// and the nodes' own directories it empties: what is left of a run once none of its nodes is
/// alive (a node killed between writing its details and its monitor is not even listed by
/// iceoryx2). Returns how many files it removed.
pub fn sweep_prefix(cfg: &iceoryx2::config::Config) -> usize {
    use iceoryx2::prelude::*;
    let prefix = String::from_utf8_lossy(cfg.global.prefix.as_bytes()).into_owned();
    let mut removed = 0;
    let subdirs = node_subdirs(cfg);
    let mut all = vec![PathBuf::from("/dev/shm")];
    all.extend(iceoryx2_dirs(cfg));
    all.extend(subdirs.iter().cloned());
    for d in all {
        let Ok(rd) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in rd.flatten() {
            if has_prefix(&e.file_name().to_string_lossy(), &prefix)
                && std::fs::remove_file(e.path()).is_ok()
            {
                removed += 1;
            }
        }
    }
    if removed > 0 {
        // Fails while another node's files are in it.
        for d in subdirs {
            let _ = std::fs::remove_dir(d);
        }
    }
    removed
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

/// The file in a run's stage scenario directory (`rfs-run-<r:016x>/`) that holds its
/// supervisor's process id: a run whose supervisor is gone is stale at once, even one killed
/// before its first node.
pub const PID_FILE: &str = "supervisor.pid";

/// Writes [`PID_FILE`] into the run's stage scenario directory `dir`.
pub fn write_pid_file(dir: &std::path::Path) -> std::io::Result<()> {
    std::fs::write(dir.join(PID_FILE), std::process::id().to_string())
}

/// Whether the supervisor that wrote the run's [`PID_FILE`] is gone (false without the file, or
/// if another process has its id now: the age rule of [`is_stale`] decides then).
fn supervisor_gone(run: RunId) -> bool {
    let dir = std::env::temp_dir().join(format!("rfs-run-{}", run.env_value()));
    let Some(pid) = std::fs::read_to_string(dir.join(PID_FILE))
        .ok()
        .and_then(|t| t.trim().parse::<i32>().ok())
        .filter(|&p| p > 0)
    else {
        return false;
    };
    // SAFETY: kill(2) with signal 0 only checks that the process exists.
    let alive = unsafe { libc::kill(pid, 0) } == 0
        || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM);
    !alive
}

/// Whether `run` has no live node and either a dead node, a supervisor that is gone, or no
/// file younger than [`GRACE`].
pub fn is_stale(run: RunId) -> Result<bool> {
    let nodes = list_nodes(&run.config()?)?;
    if nodes
        .iter()
        .any(|n| matches!(n.health, NodeHealth::Alive | NodeHealth::Undefined))
    {
        return Ok(false);
    }
    if supervisor_gone(run) {
        return Ok(true);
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
            // The nodes' own directories that held only this run's files.
            for d in node_subdirs(&iceoryx2::config::Config::default()) {
                let _ = std::fs::remove_dir(d);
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

    #[test]
    fn a_named_domain_is_not_taken_for_the_default_one() {
        let p = "rfs_0123456789abcdef_";
        assert!(has_prefix("rfs_0123456789abcdef_node.details", p));
        assert!(has_prefix(
            "rfs_0123456789abcdef_5fd1c6ab01c3f7b8e35b2f67f5e0c3f1a6c9d2e7_12.data",
            p
        ));
        assert!(has_prefix(
            "rfs_0123456789abcdef_316913185513383069937519569906.node_monitor",
            p
        ));
        assert!(!has_prefix("rfs_0123456789abcdef_b_node.details", p));
        assert!(!has_prefix("rfs_0123456789abcdef_host2_node.details", p));
        assert!(has_prefix(
            "rfs_0123456789abcdef_b_node.details",
            "rfs_0123456789abcdef_b_"
        ));
        assert!(!has_prefix("rfs_0123456789abcdeg_node.details", p));
    }
}
