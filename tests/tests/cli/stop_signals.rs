//! SIGTERM ends a run within a second in every mode, also inside a tick that takes many seconds
//! (the solvers and the long loops ask the stop flag), and leaves nothing behind. Each test
//! measures the time from the signal to the exit and prints it; it asserts a generous bound
//! (the 1 s, with room for a loaded machine), the exit status 143 (128 + SIGTERM) and
//! the message. They hold `rfs_tests::serial()`: their solves load every CPU, which the soak
//! tests of this binary would judge as growth.

use rfs_tests::{bin, cleanup_run, config, run_files, unique_run_id};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Bound on the time from SIGTERM to the exit (the goal is 1 s; CI machines are shared).
const STOP_BOUND: Duration = Duration::from_secs(5);

/// iLQR over a receding horizon of 100000 steps: one tick takes over 10 s.
const LONG_TICK: [&str; 4] = [
    "--set",
    "controller.mode=receding",
    "--set",
    "controller.horizon=100000",
];

fn spawn(args: &[&str]) -> Child {
    Command::new(bin("supervisor"))
        .args(args)
        .env("IOX2_LOG_LEVEL", "Error")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("starting the supervisor")
}

/// Sends SIGTERM to `child` after `after`; waits (at most 30 s) for its exit; returns its
/// stderr and the time from the signal to the exit.
fn terminate(mut child: Child, after: Duration) -> (std::process::Output, Duration) {
    std::thread::sleep(after);
    assert!(
        child.try_wait().unwrap().is_none(),
        "the run ended before the signal: it is not long enough to test"
    );
    let sent = Instant::now();
    // SAFETY: kill(2) on our own child's process id.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    loop {
        if child.try_wait().unwrap().is_some() {
            break;
        }
        if sent.elapsed() > Duration::from_secs(30) {
            let _ = child.kill();
            panic!("SIGTERM was ignored for 30 s");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let took = sent.elapsed();
    (child.wait_with_output().unwrap(), took)
}

fn assert_stopped(what: &str, o: &std::process::Output, took: Duration, dir: &Path) {
    let err = String::from_utf8_lossy(&o.stderr);
    eprintln!("{what}: SIGTERM to exit {:.3} s", took.as_secs_f64());
    assert_eq!(o.status.code(), Some(143), "{what}: {err}");
    assert!(err.contains("stopped by SIGTERM"), "{what}: {err}");
    assert!(
        took < STOP_BOUND,
        "{what}: {took:?} from SIGTERM to the exit"
    );
    let left: Vec<_> = std::fs::read_dir(dir).unwrap().collect();
    assert!(left.is_empty(), "{what}: left behind {left:?}");
}

#[test]
fn sigterm_inside_a_long_tick_in_process() {
    let _serial = rfs_tests::serial();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let f = config("case1_l2q_ilqr.toml");
    let mut args = vec![
        "run",
        f.to_str().unwrap(),
        "--in-process",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend(LONG_TICK);
    let (o, took) = terminate(spawn(&args), Duration::from_millis(1500));
    assert_stopped("in process", &o, took, tmp.path());
}

#[test]
fn sigterm_inside_a_long_tick_of_the_pipeline() {
    let _serial = rfs_tests::serial();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let f = config("case1_l2q_ilqr.toml");
    let id = unique_run_id();
    let mut args = vec![
        "run",
        f.to_str().unwrap(),
        "--quiet",
        "--run-id",
        &id,
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend(LONG_TICK);
    // The stages start within a few hundred ms; the controller is then inside tick 0's solve.
    let (o, took) = terminate(spawn(&args), Duration::from_millis(2500));
    let left = run_files(&id);
    cleanup_run(&id);
    assert_stopped("pipeline", &o, took, tmp.path());
    assert!(left.is_empty(), "files of the run left behind: {left:?}");
}

#[test]
fn sigterm_while_simulating_scans() {
    let _serial = rfs_tests::serial();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("scans");
    let f = config("vo_lgcv.toml");
    // About 10 s of simulation on an idle machine.
    let args = [
        "scans",
        f.to_str().unwrap(),
        "--set",
        "steps=1000000",
        "--out",
        out.to_str().unwrap(),
    ];
    let (o, took) = terminate(spawn(&args), Duration::from_millis(1000));
    assert_stopped("scans", &o, took, tmp.path());
}

#[test]
fn sigterm_while_tracking() {
    let _serial = rfs_tests::serial();
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let f = config("vo_lgcv.toml");
    let (o, _) = super::bad_inputs::supervisor_within(
        &[
            "scans",
            f.to_str().unwrap(),
            "--set",
            "steps=100000",
            "--out",
            data.to_str().unwrap(),
        ],
        Duration::from_secs(60),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let work = tmp.path().join("work");
    std::fs::create_dir(&work).unwrap();
    let out = work.join("track");
    let scans = data.join("scans.jsonl");
    let args = [
        "track",
        f.to_str().unwrap(),
        "--scans",
        scans.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    let (o, took) = terminate(spawn(&args), Duration::from_millis(2000));
    assert_stopped("track", &o, took, &work);
}
