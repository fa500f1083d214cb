//! Not retried: a stage that fails in a way a restart would repeat exits with status 3
//! (`wire::stage::EXIT_DETERMINISTIC`: its scenario, a buffer too small), and the supervisor
//! reports it once and stops the run with the same status, instead of restarting the stage
//! until `--max-restarts` is spent.
//!
//! The failure is injected as a user could cause it: the stage scenario copy the supervisor
//! wrote for the run (`$TMPDIR/rfs-run-<id>/<stem>.toml`) is removed once every stage has read it,
//! then the controller is SIGKILLed. The kill is an ordinary fault (restart 1); the restarted
//! controller cannot read its scenario, which every further restart would repeat.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use rfs_tests::{PipelineRun, config, run_files};

/// The process ids whose command line holds `stage NAME` and `--run ID`.
fn stage_pids(id: &str, name: &str) -> Vec<i32> {
    let mut pids = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<i32>() else {
            continue;
        };
        let Ok(c) = std::fs::read(e.path().join("cmdline")) else {
            continue;
        };
        let args: Vec<&[u8]> = c.split(|&b| b == 0).collect();
        let is = |a: &[u8], b: &[u8]| args.windows(2).any(|w| w[0] == a && w[1] == b);
        if is(b"stage", name.as_bytes()) && is(b"--run", id.as_bytes()) {
            pids.push(pid);
        }
    }
    pids
}

/// The iceoryx2 nodes of run `id` (the supervisor's and each stage's, once it has read its
/// scenario and connected).
fn nodes(id: &str) -> usize {
    let prefix = format!("rfs_{id}_");
    std::fs::read_dir("/tmp/iceoryx2/nodes")
        .map(|rd| {
            rd.flatten()
                .filter(|e| {
                    let n = e.file_name().to_string_lossy().into_owned();
                    n.starts_with(&prefix) && n.ends_with(".node_monitor")
                })
                .count()
        })
        .unwrap_or(0)
}

#[test]
fn a_failure_a_restart_would_repeat_is_reported_once_and_not_retried() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    // 50 ticks of 100 ms: the run is under way while the test acts.
    let run = PipelineRun::spawn(
        &config("case1_l2_near_qn.toml"),
        &out,
        &["--tick-delay-ms", "100"],
    );
    let id = run.id.clone();
    let copy: PathBuf = std::env::temp_dir()
        .join(format!("rfs-run-{id}"))
        .join("case1_l2_near_qn.toml");
    // Every stage has read the copy once all five nodes (the supervisor and four stages)
    // exist: a stage loads its scenario before it creates its node.
    let start = Instant::now();
    while nodes(&id) < 5 {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the stages of run {id} did not start"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    std::fs::remove_file(&copy).expect("the stage scenario copy exists while the run does");
    let pids = stage_pids(&id, "controller");
    assert_eq!(pids.len(), 1, "one controller process: {pids:?}");
    // SAFETY: kill(2) of the controller process this test's run started.
    assert_eq!(unsafe { libc::kill(pids[0], libc::SIGKILL) }, 0);

    let o = run.wait();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(3), "the supervisor's status:\n{err}");
    // The kill is restarted once; the restarted controller's failure is reported once.
    assert_eq!(err.matches("restart 1 of at most").count(), 1, "{err}");
    assert!(!err.contains("restart 2 of"), "retried:\n{err}");
    assert_eq!(err.matches("not retried").count(), 1, "{err}");
    assert!(
        err.contains("the controller stage failed at tick")
            && err.contains("in a way a restart would repeat")
            && err.contains("case1_l2_near_qn.toml"),
        "the message names the stage and its scenario file:\n{err}"
    );
    assert!(!out.exists(), "no run directory is written");
    assert_eq!(
        run_files(&id),
        Vec::<PathBuf>::new(),
        "files of run {id} left"
    );
}
