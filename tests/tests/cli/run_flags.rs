//! Flags that do nothing in a mode are errors there, and flag and `--set` values get messages
//! in the user's words.

use rfs_tests::{config, supervisor};

fn fails(args: &[&str], needle: &str) {
    let o = supervisor(args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{args:?} was accepted");
    assert!(
        err.contains(needle),
        "{args:?}: expected `{needle}` in:\n{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
}

fn run_args<'a>(f: &'a str, out: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut a = vec!["run", f, "--out", out, "--quiet"];
    a.extend_from_slice(extra);
    a
}

#[test]
fn pipeline_flags_are_errors_with_in_process() {
    let _serial = rfs_tests::serial();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let (f, out) = (
        config("case1_l2q_qn.toml"),
        out.to_str().unwrap().to_string(),
    );
    let f = f.to_str().unwrap();
    for (flag, extra) in [
        ("--attach", vec!["--attach"]),
        ("--window", vec!["--window", "4"]),
        ("--cpu", vec!["--cpu", "99"]),
        ("--max-restarts", vec!["--max-restarts", "5"]),
        ("--stall-timeout-ms", vec!["--stall-timeout-ms", "900"]),
    ] {
        let mut e = vec!["--in-process"];
        e.extend(extra);
        fails(
            &run_args(f, &out, &e),
            &format!("{flag} is an option of the pipeline: it does nothing with --in-process"),
        );
    }
    assert!(!tmp.path().join("run").exists());
}

#[test]
fn stall_timeout_zero_and_negative_counts_are_refused_in_words() {
    let _serial = rfs_tests::serial();
    let f = config("case1_l2q_qn.toml");
    let f = f.to_str().unwrap();
    fails(
        &run_args(f, "/nonexistent/run", &["--stall-timeout-ms", "0"]),
        "0 ms would call every stage stalled at once",
    );
    for flag in ["--max-restarts", "--stall-timeout-ms"] {
        let o = supervisor(&run_args(f, "/nonexistent/run", &[flag, "-1"]));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success());
        assert!(
            err.contains("`-1` is not a whole number of 0 or more"),
            "{err}"
        );
        assert!(!err.contains("-- -1"), "clap's `-- -1` tip: {err}");
    }
}

#[test]
fn set_out_of_range_number_and_index_into_a_missing_list() {
    let _serial = rfs_tests::serial();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let out = out.to_str().unwrap();
    let f = config("case1_l2q_qn.toml");
    let f = f.to_str().unwrap();
    fails(
        &run_args(
            f,
            out,
            &["--in-process", "--set", "steps=99999999999999999999"],
        ),
        "99999999999999999999 is out of range: a whole number is from",
    );
    fails(
        &run_args(f, out, &["--in-process", "--set", "plant.births.0.k=1"]),
        "plant.births.0.k: the scenario has no `plant.births`, so it has no element 0",
    );
    assert!(!tmp.path().join("run").exists());
}

#[test]
fn scans_of_too_many_steps_are_refused_up_front() {
    let _serial = rfs_tests::serial();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("scans");
    let f = config("vo_lgcv.toml");
    let (o, took) = super::bad_inputs::supervisor_within(
        &[
            "scans",
            f.to_str().unwrap(),
            "--set",
            "steps=1000000000000",
            "--out",
            out.to_str().unwrap(),
        ],
        std::time::Duration::from_secs(20),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("vo_lgcv.toml: steps: simulating its scans needs about"),
        "{err}"
    );
    assert!(took.as_secs() < 10, "{took:?}");
    assert!(!out.exists());
}

#[test]
fn clutter_too_large_for_the_pipeline_and_for_one_process() {
    let _serial = rfs_tests::serial();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let out = out.to_str().unwrap();
    let f = config("cw77_imperfect.toml");
    let f = f.to_str().unwrap();
    // In process it used to hang in the Poisson sampler; both modes now refuse it at once.
    fails(
        &run_args(
            f,
            out,
            &["--in-process", "--set", "sensor.clutter_rate=1e12"],
        ),
        "sensor.clutter_rate: running it in process needs about",
    );
    fails(
        &run_args(f, out, &["--set", "sensor.clutter_rate=1e12"]),
        "the scan buffer would need",
    );
    // The pipeline no longer sends the user to --in-process, which cannot run it either.
    let o = supervisor(&run_args(f, out, &["--set", "sensor.clutter_rate=1e12"]));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("run it with --in-process"), "{err}");
    assert!(err.contains("in one process: "), "{err}");
}
