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
    kill_all(run.pid());
    std::thread::sleep(Duration::from_millis(300));
    assert!(
        !run_files(&id).is_empty(),
        "the killed run left no files to clean"
    );
    // The guard would clean up after the test: forget it, the product must do it.
    std::mem::forget(run);
    id
}

/// SIGKILLs the supervisor `pid` and every stage it started, as the OOM killer would. It is
/// stopped first, so it cannot start a stage between the listing of its children and its death
/// (a stage started then would live on, and its run would rightly not be stale).
fn kill_all(pid: u32) {
    // SAFETY: kill(2) on our own child and its children.
    unsafe { libc::kill(pid as i32, libc::SIGSTOP) };
    let start = std::time::Instant::now();
    while !std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .is_ok_and(|s| s.rsplit_once(") ").is_some_and(|(_, r)| r.starts_with('T')))
        && start.elapsed() < Duration::from_secs(5)
    {
        std::thread::sleep(Duration::from_millis(2));
    }
    let children =
        std::fs::read_to_string(format!("/proc/{pid}/task/{pid}/children")).unwrap_or_default();
    for p in children
        .split_whitespace()
        .filter_map(|p| p.parse::<i32>().ok())
    {
        // SAFETY: as above.
        unsafe { libc::kill(p, libc::SIGKILL) };
    }
    // SAFETY: as above.
    unsafe { libc::kill(pid as i32, libc::SIGKILL) };
}

fn scenario_dir(id: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!("rfs-run-{id}"))
}

/// Tests in order: runs of parallel tests would clean each other's killed runs.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// `clean` and the next run remove a killed run.
#[test]
fn killed_runs_are_removed_by_clean_and_by_the_next_run() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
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

/// Every file of run `id` (in `/dev/shm`, anywhere under iceoryx2's directory, its stage
/// scenario directory) and the node directories that hold its files.
fn everything_of(id: &str) -> Vec<std::path::PathBuf> {
    let prefix = format!("rfs_{id}_");
    fn walk(d: &std::path::Path, prefix: &str, out: &mut Vec<std::path::PathBuf>) -> bool {
        let mut any = false;
        for e in std::fs::read_dir(d).into_iter().flatten().flatten() {
            let p = e.path();
            if p.is_dir() {
                // A node's own directory (`nodes/<id>/`, named by the id in decimal).
                let node_dir = e
                    .file_name()
                    .to_string_lossy()
                    .bytes()
                    .all(|b| b.is_ascii_digit());
                if walk(&p, prefix, out) && node_dir {
                    out.push(p);
                }
            } else if e.file_name().to_string_lossy().starts_with(prefix) {
                out.push(p);
                any = true;
            }
        }
        any
    }
    let mut out = Vec::new();
    walk(std::path::Path::new("/tmp/iceoryx2"), &prefix, &mut out);
    walk(std::path::Path::new("/dev/shm"), &prefix, &mut out);
    if scenario_dir(id).exists() {
        out.push(scenario_dir(id));
    }
    out
}

/// Runs SIGKILLed (supervisor and stages) at every moment of their start-up and run: after
/// `supervisor clean`, nothing of them is left in the iceoryx2 directory (node directories,
/// tags, event sockets included), `/dev/shm` or the temporary directory.
#[test]
fn clean_leaves_nothing_of_runs_killed_at_any_moment() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let tmp = tempfile::tempdir().unwrap();
    let mut killed_with_files = 0;
    for (i, delay_ms) in [20u64, 60, 120, 200, 350, 600, 1000, 2000]
        .into_iter()
        .enumerate()
    {
        let out = tmp.path().join(format!("run{i}"));
        let run = PipelineRun::spawn(&config(SCENARIO), &out, &SLOW);
        let id = run.id.clone();
        std::thread::sleep(Duration::from_millis(delay_ms));
        kill_all(run.pid());
        std::thread::sleep(Duration::from_millis(200));
        let had = everything_of(&id);
        if !had.is_empty() {
            killed_with_files += 1;
        }
        std::mem::forget(run);
        let o = supervisor(&["clean"]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let left: Vec<_> = had.iter().filter(|p| p.exists()).collect();
        assert!(
            left.is_empty(),
            "killed after {delay_ms} ms: clean left {} of its {} files, e.g. {:?}",
            left.len(),
            had.len(),
            &left[..left.len().min(5)]
        );
        assert_eq!(everything_of(&id), Vec::<std::path::PathBuf>::new());
    }
    // Most kills hit a run that had made files (the first ones may come before any).
    assert!(killed_with_files >= 6, "{killed_with_files}");
}
