//! Signals that are not a stop: SIGCONT (what Ctrl-Z then `fg`, a debugger or a process manager
//! send) and SIGSTOP/SIGCONT pairs, to the supervisor and to every stage, leave the run's digest
//! equal to the uninterrupted run's. Only SIGINT and SIGTERM stop a run, with the signal named and
//! the shell's exit status (130, 143).

use std::time::Duration;

use rfs_tests::{PipelineRun, config, run_files, run_in_process};

const SCENARIO: &str = "cw77_imperfect.toml";
/// Slow ticks, so the signals land while the loop is under way.
const SLOW: [&str; 4] = ["--set", "steps=12", "--tick-delay-ms", "60"];

fn reference_digest() -> serde_json::Value {
    let tmp = tempfile::tempdir().unwrap();
    run_in_process(&config(SCENARIO), &tmp.path().join("ref"), &SLOW[..2])["digest"].clone()
}

/// The supervisor and its stage processes (its children), as pids.
fn family(pid: u32) -> Vec<i32> {
    let children =
        std::fs::read_to_string(format!("/proc/{pid}/task/{pid}/children")).unwrap_or_default();
    std::iter::once(pid as i32)
        .chain(children.split_whitespace().filter_map(|p| p.parse().ok()))
        .collect()
}

fn signal(pid: i32, sig: i32) {
    // SAFETY: kill(2) on a process of this test's own run.
    unsafe {
        libc::kill(pid, sig);
    }
}

/// Runs the slow scenario as a pipeline while `poke` is applied to every process of the run.
fn poked_run(poke: impl Fn(i32)) -> (std::process::Output, serde_json::Value, String) {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let run = PipelineRun::spawn(&config(SCENARIO), &out, &SLOW);
    let id = run.id.clone();
    std::thread::sleep(Duration::from_millis(700));
    for _ in 0..4 {
        for p in family(run.pid()) {
            poke(p);
        }
        std::thread::sleep(Duration::from_millis(120));
    }
    let o = run.wait();
    let summary = std::fs::read_to_string(out.join("summary.json"))
        .map(|t| serde_json::from_str(&t).unwrap())
        .unwrap_or(serde_json::Value::Null);
    (o, summary, id)
}

#[test]
fn sigcont_to_every_process_leaves_the_digest_unchanged() {
    let (o, s, id) = poked_run(|p| signal(p, libc::SIGCONT));
    assert!(
        o.status.success(),
        "run failed after SIGCONT:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(s["digest"], reference_digest());
    // A SIGCONT is not a fault: no stage was restarted.
    for st in ["plant", "sensor", "filter", "controller"] {
        assert_eq!(s["pipeline"]["restarts"][st], 0, "{st} restarted");
    }
    assert!(run_files(&id).is_empty());
}

#[test]
fn sigstop_then_sigcont_of_every_process_leaves_the_digest_unchanged() {
    let (o, s, id) = poked_run(|p| {
        signal(p, libc::SIGSTOP);
        std::thread::sleep(Duration::from_millis(30));
        signal(p, libc::SIGCONT);
    });
    assert!(
        o.status.success(),
        "run failed after SIGSTOP/SIGCONT:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(s["digest"], reference_digest());
    assert!(run_files(&id).is_empty());
}

fn stopped_by(sig: i32, name: &str, code: i32) {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let run = PipelineRun::spawn(&config(SCENARIO), &out, &SLOW);
    let id = run.id.clone();
    std::thread::sleep(Duration::from_millis(900));
    signal(run.pid() as i32, sig);
    let o = run.wait();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(code), "{err}");
    assert!(err.contains(&format!("stopped by {name}")), "{err}");
    assert!(!out.exists(), "a stopped run wrote its directory");
    assert!(run_files(&id).is_empty(), "files of run {id} left behind");
}

#[test]
fn sigint_stops_with_130_and_sigterm_with_143() {
    stopped_by(libc::SIGINT, "SIGINT", 130);
    stopped_by(libc::SIGTERM, "SIGTERM", 143);
}
