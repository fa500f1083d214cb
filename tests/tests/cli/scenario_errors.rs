//! Bad scenarios exit non-zero with a message naming the file, the key and the problem, and leave
//! no run directory behind.

use rfs_tests::{config, supervisor};

fn fails_with(args: &[&str], needles: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let mut a = vec!["run"];
    a.extend_from_slice(args);
    a.extend_from_slice(&["--out", out.to_str().unwrap(), "--in-process", "--quiet"]);
    let o = supervisor(&a);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "expected failure for {a:?}");
    for n in needles {
        assert!(err.contains(n), "message should contain `{n}`:\n{err}");
    }
    assert!(!out.exists(), "no run directory after a failure");
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        0,
        "nothing partial left behind"
    );
}

#[test]
fn unknown_key() {
    let f = config("case1_l2q_qn.toml");
    fails_with(
        &[f.to_str().unwrap(), "--set", "controller.horizn=3"],
        &["case1_l2q_qn.toml", "controller.horizn", "unknown field"],
    );
}

#[test]
fn wrong_dimension() {
    let f = config("case1_l2q_qn.toml");
    fails_with(
        &[
            f.to_str().unwrap(),
            "--set",
            "initial.components.1.mean=[1.0, 2.0, 3.0]",
        ],
        &[
            "case1_l2q_qn.toml",
            "initial.components[1].mean",
            "4 states",
        ],
    );
}

#[test]
fn non_spd_covariance() {
    let f = config("case1_l2q_qn.toml");
    fails_with(
        &[f.to_str().unwrap(), "--set", "desired.cov=-1.0"],
        &["desired.cov", "positive definite"],
    );
}

#[test]
fn malformed_file() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("broken.toml");
    std::fs::write(&f, "dt = 0.1\nsteps = [\n").unwrap();
    fails_with(&[f.to_str().unwrap()], &["broken.toml", "line"]);
}

#[test]
fn missing_file() {
    fails_with(
        &["/nonexistent/scenario.toml"],
        &["/nonexistent/scenario.toml"],
    );
}

#[test]
fn overrides_change_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let f = config("case1_l2q_qn.toml");
    let a = rfs_tests::run_in_process(&f, &dir.path().join("a"), &[]);
    let b = rfs_tests::run_in_process(&f, &dir.path().join("b"), &["--set", "steps=10"]);
    assert_eq!(a["ticks"], 50);
    assert_eq!(b["ticks"], 10);
    let scen = std::fs::read_to_string(dir.path().join("b/scenario.toml")).unwrap();
    assert!(
        scen.contains("steps = 10"),
        "the run directory records the scenario as run"
    );
}
