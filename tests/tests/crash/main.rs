//! Crash leftovers: after SIGKILL of the supervisor and every stage (what the OOM killer does),
//! the next run removes every file of the killed run, and `supervisor clean` does it on demand.
//!
//! A test binary of its own: every `supervisor run` removes the stale runs it finds, so a
//! pipeline test running beside these would remove the killed runs they look for (cargo runs
//! test binaries one after another).

use std::time::Duration;

use rfs_tests::{PipelineRun, config, run_files, supervisor};

const SCENARIO: &str = "cw77_imperfect.toml";
const SLOW: [&str; 4] = ["--set", "steps=40", "--tick-delay-ms", "50"];

/// Starts a slow run and SIGKILLs the supervisor and all its stages once it is under way.
fn killed_run(out: &std::path::Path) -> String {
    let run = PipelineRun::spawn(&config(SCENARIO), out, &SLOW);
    let id = run.id.clone();
    // Under way: the run's stage scenario directory and shared memory exist, and a few ticks ran.
    let start = std::time::Instant::now();
    while (run_files(&id).len() < 20 || !scenario_dir(&id).exists())
        && start.elapsed() < Duration::from_secs(60)
    {
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(500));
    let pid = run.pid();
    let children =
        std::fs::read_to_string(format!("/proc/{pid}/task/{pid}/children")).unwrap_or_default();
    for p in std::iter::once(pid.to_string()).chain(children.split_whitespace().map(String::from)) {
        let _ = std::process::Command::new("kill").args(["-9", &p]).status();
    }
    std::thread::sleep(Duration::from_millis(300));
    assert!(
        !run_files(&id).is_empty(),
        "the killed run left no files to clean"
    );
    // The guard would clean up after the test: forget it, the product must do it.
    std::mem::forget(run);
    id
}

fn scenario_dir(id: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!("rfs-run-{id}"))
}

/// One test, in order: runs of parallel tests would clean each other's killed runs.
#[test]
fn killed_runs_are_removed_by_clean_and_by_the_next_run() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");

    // `supervisor clean` on demand.
    let id = killed_run(&out);
    let dry = supervisor(&["clean", "--dry-run"]);
    let text = String::from_utf8_lossy(&dry.stdout);
    assert!(text.contains(&format!("stale run {id}")), "{text}");
    assert!(!run_files(&id).is_empty(), "--dry-run removed files");
    let o = supervisor(&["clean"]);
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stdout).contains(&format!("removed run {id}")));
    assert_eq!(run_files(&id), Vec::<std::path::PathBuf>::new());
    assert!(!scenario_dir(&id).exists());

    // The next run, into the same directory.
    let id = killed_run(&out);
    assert!(scenario_dir(&id).exists());
    let o = supervisor(&[
        "run",
        config(SCENARIO).to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
        "--set",
        "steps=2",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(run_files(&id), Vec::<std::path::PathBuf>::new());
    assert!(
        !scenario_dir(&id).exists(),
        "the stage scenario directory remains"
    );
    // Nothing but the finished run is left beside it (no partial directory of the killed one).
    let names: Vec<String> = std::fs::read_dir(tmp.path())
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains("partial"))
        .collect();
    assert!(names.is_empty(), "left beside the run: {names:?}");
}
