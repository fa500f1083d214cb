//! Inputs that are no regular files (a FIFO would block for ever) are refused up front, a
//! `track` directory is not plotted as a run, and a pipeline run by a user who may not write
//! iceoryx2's directory says so and leaves no shared memory behind.

use rfs_tests::{bin, config, workspace_root};
use std::path::Path;
use std::time::Duration;

use super::bad_inputs::supervisor_within;

fn mkfifo(p: &Path) {
    let c = std::ffi::CString::new(p.to_str().unwrap()).unwrap();
    // SAFETY: mkfifo(3) on a valid NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0, "mkfifo");
}

#[test]
fn a_fifo_as_the_scenario_or_the_scans_is_refused_at_once() {
    let _serial = rfs_tests::serial();
    let tmp = tempfile::tempdir().unwrap();
    let fifo = tmp.path().join("pipe.toml");
    mkfifo(&fifo);
    let out = tmp.path().join("out");
    let (o, _) = supervisor_within(
        &[
            "run",
            fifo.to_str().unwrap(),
            "--in-process",
            "--out",
            out.to_str().unwrap(),
        ],
        Duration::from_secs(20),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("pipe.toml: is a FIFO (named pipe), not a regular file"),
        "{err}"
    );
    let f = config("vo_lgcv.toml");
    let (o, _) = supervisor_within(
        &[
            "track",
            f.to_str().unwrap(),
            "--scans",
            fifo.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        Duration::from_secs(20),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains("is a FIFO (named pipe)"), "{err}");
    // A device is refused the same way.
    let (o, _) = supervisor_within(
        &[
            "run",
            "/dev/zero",
            "--in-process",
            "--out",
            out.to_str().unwrap(),
        ],
        Duration::from_secs(20),
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("/dev/zero: is a device"));
    assert!(!out.exists());
}

#[test]
fn plot_of_a_track_directory_says_what_it_is() {
    let _serial = rfs_tests::serial();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("track");
    let scans = workspace_root().join("tests/data/bad/ok.scans");
    let f = config("vo_lgcv.toml");
    let (o, _) = supervisor_within(
        &[
            "track",
            f.to_str().unwrap(),
            "--scans",
            scans.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        Duration::from_secs(30),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (o, _) = supervisor_within(&["plot", out.to_str().unwrap()], Duration::from_secs(30));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains("is a `supervisor track` directory"), "{err}");
    assert!(!err.contains("position_indices"), "{err}");
}

/// Files in /dev/shm owned by `uid`.
fn shm_files_of(uid: u32) -> Vec<String> {
    use std::os::unix::fs::MetadataExt;
    std::fs::read_dir("/dev/shm")
        .map(|rd| {
            rd.flatten()
                .filter(|e| e.metadata().is_ok_and(|m| m.uid() == uid))
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default()
}

#[test]
fn a_user_without_access_to_the_iceoryx2_directory_gets_a_clear_message() {
    let _serial = rfs_tests::serial();
    use std::os::unix::fs::PermissionsExt;
    const NOBODY: u32 = 65534;
    let root = Path::new("/tmp/iceoryx2");
    // SAFETY: geteuid(2) has no preconditions.
    let euid = unsafe { libc::geteuid() };
    let setpriv = Path::new("/usr/bin/setpriv");
    if euid != 0 || !setpriv.exists() {
        eprintln!("skipped: needs root and setpriv to run the supervisor as another user");
        return;
    }
    if !root.exists() {
        // What iceoryx2 creates on a root's first run.
        std::fs::create_dir(root).unwrap();
        std::fs::set_permissions(root, std::fs::Permissions::from_mode(0o750)).unwrap();
    }
    if std::fs::metadata(root).unwrap().permissions().mode() & 0o002 != 0 {
        eprintln!("skipped: {} is writable by everyone here", root.display());
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    std::fs::set_permissions(tmp.path(), std::fs::Permissions::from_mode(0o777)).unwrap();
    let out = tmp.path().join("run");
    let before = shm_files_of(NOBODY);
    let o = std::process::Command::new(setpriv)
        .args(["--reuid=65534", "--regid=65534", "--clear-groups"])
        .arg(bin("supervisor"))
        .args([
            "run",
            config("case1_l2q_qn.toml").to_str().unwrap(),
            "--quiet",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("/tmp/iceoryx2") && err.contains("this user (uid 65534) may not"),
        "{err}"
    );
    assert!(!err.contains("InternalError"), "{err}");
    let after = shm_files_of(NOBODY);
    let new: Vec<_> = after.iter().filter(|f| !before.contains(f)).collect();
    assert!(new.is_empty(), "shared memory left behind: {new:?}");
    assert!(!out.exists());
}
