//! `run --rerun` and `export DIR --rerun` from the command line. The recording's contents are
//! checked by the supervisor's own tests with the SDK's reader (`--features rerun`); here, the
//! options of a default build: they fail before anything is written and say how to get the export.

use rfs_tests::{config, supervisor};

#[test]
fn rerun_options_fail_cleanly_or_write_the_recording() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let rrd = tmp.path().join("run.rrd");
    let o = supervisor(&[
        "run",
        config("cw77_imperfect.toml").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--in-process",
        "--set",
        "steps=2",
        "--rerun",
        rrd.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("panicked"), "{err}");
    if o.status.success() {
        // A supervisor built with `--features rerun`.
        assert!(rrd.is_file() && out.join("summary.json").is_file());
    } else {
        assert!(
            err.contains("--rerun: this supervisor was built without the Rerun export")
                && err.contains("--features rerun"),
            "{err}"
        );
        assert!(
            !out.exists() && !rrd.exists(),
            "a refused run wrote something"
        );
    }

    // `export` needs a destination, and the two destinations exclude each other.
    let o = supervisor(&["export", out.to_str().unwrap()]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("give --rerun FILE.rrd or --rerun-connect"),
        "{err}"
    );
    let o = supervisor(&["export", "x", "--rerun", "a.rrd", "--rerun-connect"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("cannot be used with"), "{err}");
}
