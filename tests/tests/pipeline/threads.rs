//! Determinism with threads: the controllers split their work over rayon's pool (the steps' costs
//! and derivatives, the per-component backward pass) with fixed-order reductions, so a run's
//! digest does not depend on `RAYON_NUM_THREADS`.

use rfs_tests::{bin, config, read_summary};
use std::process::Command;

fn digest_with_threads(scenario: &str, extra: &[&str], threads: usize) -> String {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = Command::new(bin("supervisor"))
        .args(["run", config(scenario).to_str().unwrap(), "--out"])
        .arg(&out)
        .args(["--in-process", "--quiet"])
        .args(extra)
        .env("RAYON_NUM_THREADS", threads.to_string())
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{scenario} on {threads} threads: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    read_summary(&out)["digest"].as_str().unwrap().to_string()
}

#[test]
fn digests_do_not_depend_on_the_thread_count() {
    for (scenario, extra) in [
        // The first 30 of 80 ticks: births (tick 10) and deaths (tick 25), the filter's merging
        // and pruning, the controller's parallel passes; the rest of the run adds no code path.
        ("cw77_imperfect.toml", &["--set", "steps=30"][..]),
        ("cw1000_perfect.toml", &["--set", "steps=3"][..]),
    ] {
        let one = digest_with_threads(scenario, extra, 1);
        for threads in [2, 3] {
            assert_eq!(
                digest_with_threads(scenario, extra, threads),
                one,
                "{scenario}: 1 vs {threads} threads"
            );
        }
    }
}
