//! /proc and /dev/shm.

use super::*;

/// The stage processes of the lap supervisor `sup`: (index in [`StageId::ALL`], pid), found
/// among its children by their command line `... stage NAME ...`.
pub(super) fn lap_stages(sup: i32) -> Vec<(usize, i32)> {
    let mut out = Vec::new();
    let Ok(tasks) = std::fs::read_dir(format!("/proc/{sup}/task")) else {
        return out;
    };
    for t in tasks.flatten() {
        let Ok(kids) = std::fs::read_to_string(t.path().join("children")) else {
            continue;
        };
        for pid in kids
            .split_whitespace()
            .filter_map(|p| p.parse::<i32>().ok())
        {
            if let Some(i) = stage_of(pid)
                && !out.contains(&(i, pid))
            {
                out.push((i, pid));
            }
        }
    }
    out
}

/// Which stage process `pid` runs, by its command line.
pub(super) fn stage_of(pid: i32) -> Option<usize> {
    let c = std::fs::read(format!("/proc/{pid}/cmdline")).ok()?;
    let args: Vec<&[u8]> = c.split(|&b| b == 0).collect();
    let name = args.windows(2).find(|w| w[0] == b"stage")?[1];
    StageId::ALL
        .iter()
        .position(|s| s.name().as_bytes() == name)
}

/// Resident memory of `pid` in KiB (None: gone, or a zombie).
pub(super) fn rss_kb(pid: i32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    s.lines()
        .find(|l| l.starts_with("VmRSS:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()
}

/// Open file descriptors of `pid`.
pub(super) fn fd_count(pid: i32) -> Option<u64> {
    Some(std::fs::read_dir(format!("/proc/{pid}/fd")).ok()?.count() as u64)
}

/// Files in /dev/shm starting with `prefix` and the bytes allocated to them.
pub(super) fn shm_usage(prefix: &str) -> (u64, u64) {
    use std::os::unix::fs::MetadataExt;
    let (mut files, mut bytes) = (0, 0);
    if let Ok(rd) = std::fs::read_dir("/dev/shm") {
        for e in rd.flatten() {
            if e.file_name().to_string_lossy().starts_with(prefix) {
                files += 1;
                bytes += e.metadata().map(|m| m.blocks() * 512).unwrap_or(0);
            }
        }
    }
    (files, bytes)
}

/// Files of runs whose id starts with `id` (hex digits) in /dev/shm, iceoryx2's directories
/// (also inside the per-node directories of /tmp/iceoryx2/nodes) and the temporary directory.
pub(super) fn leftovers(id: &str) -> Vec<PathBuf> {
    let (ipc, tmp) = (format!("rfs_{id}"), format!("rfs-run-{id}"));
    let mut out = Vec::new();
    let mut scan = |dir: &Path, pre: &str, depth: u32| {
        let Ok(rd) = std::fs::read_dir(dir) else {
            return Vec::new();
        };
        let mut subdirs = Vec::new();
        for e in rd.flatten() {
            if e.file_name().to_string_lossy().starts_with(pre) {
                out.push(e.path());
            } else if depth > 0 && e.file_type().is_ok_and(|t| t.is_dir()) {
                subdirs.push(e.path());
            }
        }
        subdirs
    };
    scan(Path::new("/dev/shm"), &ipc, 0);
    scan(Path::new("/tmp/iceoryx2/services"), &ipc, 0);
    for d in scan(Path::new("/tmp/iceoryx2/nodes"), &ipc, 1) {
        scan(&d, &ipc, 0);
    }
    scan(&std::env::temp_dir(), &tmp, 0);
    out
}
