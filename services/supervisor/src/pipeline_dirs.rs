//! The directories a pipeline run writes into iceoryx2's root (`/tmp/iceoryx2` by default: its
//! nodes and services), checked before the run creates anything: a user who may not write
//! there gets a message naming the directory and its owner, instead of iceoryx2's
//! `InternalError` after the run's shared memory was created (and left behind).

use anyhow::{Result, bail};
use std::ffi::CString;
use std::os::unix::ffi::OsStrExt;
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};

/// Checks every directory of iceoryx2's configuration: it exists and this user may create
/// files in it, or it does not exist and its parent allows creating it.
pub fn check() -> Result<()> {
    let cfg = wire::iox::Config::default();
    let root = PathBuf::from(cfg.global.root_path().to_string());
    let dirs = [
        root.clone(),
        PathBuf::from(cfg.global.node_dir().to_string()),
        PathBuf::from(cfg.global.service_dir().to_string()),
    ];
    for dir in &dirs {
        let (at, creating) = match std::fs::metadata(dir) {
            Ok(_) => (dir.as_path(), false),
            Err(_) => match dir.parent() {
                Some(p) if dir != &root || p.exists() => (p, true),
                _ => continue,
            },
        };
        if !at.exists() {
            // Its parent is the root, checked (or about to be created) above.
            continue;
        }
        if !writable(at) {
            let owner = std::fs::metadata(at)
                .map(|m| format!("owned by uid {}, mode {:o}", m.uid(), m.mode() & 0o7777))
                .unwrap_or_default();
            // SAFETY: getuid(2) has no preconditions.
            let uid = unsafe { libc::getuid() };
            bail!(
                "{}: this user (uid {uid}) may not {} there ({owner}); the pipeline keeps its iceoryx2 files in {}: run as its owner, ask them to remove it, or run with --in-process",
                at.display(),
                if creating {
                    format!("create {}", dir.display())
                } else {
                    "create files".into()
                },
                root.display()
            );
        }
    }
    Ok(())
}

/// Whether this process may create entries in directory `dir` (access(2): write and search).
fn writable(dir: &Path) -> bool {
    let Ok(c) = CString::new(dir.as_os_str().as_bytes()) else {
        return false;
    };
    // SAFETY: access(2) on a valid NUL-terminated path.
    unsafe { libc::access(c.as_ptr(), libc::W_OK | libc::X_OK) == 0 }
}
