//! Faults: a stage killed (SIGKILL) or stopped (SIGSTOP) mid-run is detected, restarted and
//! restored, and the run's digest equals the uninterrupted run's; too many restarts stop the run
//! with an error naming the stage; SIGTERM stops everything and leaves no shared memory; bad input
//! on the wire is rejected with an error naming the topic and the run directory stays readable.
//!
//! Fault injection uses the supervisor's hidden `--kill-at STAGE:TICK` / `--stall-at STAGE:TICK`
//! (a real SIGKILL / SIGSTOP to the stage's process right after step TICK is sent),
//! `--hang-at STAGE:TICK` (the stage's main thread blocks inside the tick, its heartbeat thread
//! lives on) and
//! `--tick-delay-ms` (a pause before every tick, so the test can act at a known point).

use std::time::{Duration, Instant};

use rfs_tests::{PipelineRun, config, read_summary, run_files, run_in_process, run_pipeline};

const SCENARIO: &str = "cw77_imperfect.toml";
const SHORT: [&str; 2] = ["--set", "steps=8"];

fn reference_digest() -> serde_json::Value {
    static REF: std::sync::OnceLock<serde_json::Value> = std::sync::OnceLock::new();
    REF.get_or_init(|| {
        let tmp = tempfile::tempdir().unwrap();
        run_in_process(&config(SCENARIO), &tmp.path().join("ref"), &SHORT)["digest"].clone()
    })
    .clone()
}

/// Stage processes of run `id` alive now (their command line holds `--run <id>`).
fn stage_processes(id: &str) -> usize {
    std::fs::read_dir("/proc")
        .unwrap()
        .flatten()
        .filter(|e| {
            std::fs::read(e.path().join("cmdline")).is_ok_and(|c| {
                let args: Vec<&[u8]> = c.split(|&b| b == 0).collect();
                args.windows(2)
                    .any(|w| w[0] == b"--run" && w[1] == id.as_bytes())
            })
        })
        .count()
}

fn faulty_run(faults: &[&str]) -> serde_json::Value {
    let tmp = tempfile::tempdir().unwrap();
    let mut extra: Vec<&str> = SHORT.to_vec();
    extra.extend_from_slice(faults);
    let s = run_pipeline(&config(SCENARIO), &tmp.path().join("run"), &extra);
    assert_eq!(s["digest"], reference_digest(), "digest after {faults:?}");
    s
}

#[test]
fn killed_plant_recovers_with_equal_digest() {
    let s = faulty_run(&["--kill-at", "plant:3"]);
    assert_eq!(s["pipeline"]["restarts"]["plant"], 1);
}

#[test]
fn killed_sensor_recovers_with_equal_digest() {
    let s = faulty_run(&["--kill-at", "sensor:2"]);
    assert_eq!(s["pipeline"]["restarts"]["sensor"], 1);
}

#[test]
fn killed_filter_recovers_with_equal_digest() {
    let s = faulty_run(&["--kill-at", "filter:4", "--kill-at", "filter:6"]);
    assert_eq!(s["pipeline"]["restarts"]["filter"], 2);
}

#[test]
fn a_killed_labeled_filter_recovers_its_tracks_with_equal_digest() {
    let tmp = tempfile::tempdir().unwrap();
    let lmb = config("cw77_imperfect_lmb.toml");
    let reference = run_in_process(&lmb, &tmp.path().join("ref"), &SHORT)["digest"].clone();
    let mut extra: Vec<&str> = SHORT.to_vec();
    extra.extend_from_slice(&["--kill-at", "filter:5"]);
    let s = run_pipeline(&lmb, &tmp.path().join("run"), &extra);
    assert_eq!(s["digest"], reference);
    assert_eq!(s["pipeline"]["restarts"]["filter"], 1);
}

#[test]
fn killed_controller_recovers_with_equal_digest() {
    let s = faulty_run(&["--kill-at", "controller:0", "--kill-at", "controller:5"]);
    assert_eq!(s["pipeline"]["restarts"]["controller"], 2);
}

#[test]
fn stalled_stage_is_detected_and_recovers() {
    let s = faulty_run(&["--stall-at", "filter:3"]);
    assert_eq!(s["pipeline"]["restarts"]["filter"], 1);
    let events = s["pipeline"]["events"].as_array().unwrap();
    assert_eq!(events.len(), 1, "one stall, one restart: {events:?}");
    let ev = events[0].as_str().unwrap().to_string();
    assert!(ev.contains("stalled"), "{ev}");
    // Counted, not timed: a stall is the stall timeout (700 ms) of silence. The bound is loose
    // on purpose (a loaded CI machine); the detection goal (< 1 s) is measured in BENCHMARKS.md.
    assert!(quiet_ms(&ev) >= 700.0 && quiet_ms(&ev) < 10_000.0, "{ev}");
}

/// The `no heartbeat for X ms` of a stall event.
fn quiet_ms(ev: &str) -> f64 {
    ev.split("no heartbeat for ")
        .nth(1)
        .and_then(|r| r.split(" ms").next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no stall time in {ev:?}"))
}

#[test]
fn kills_while_stages_run_ahead_recover_with_equal_digest() {
    // With a window the stages are several ticks ahead when one dies: the restore abandons them
    // all and the run still gives the uninterrupted digest.
    let tmp = tempfile::tempdir().unwrap();
    let scenario = config("soak_small.toml");
    let steps = ["--set", "steps=400"];
    let reference = run_in_process(&scenario, &tmp.path().join("ref"), &steps);
    let mut extra: Vec<&str> = steps.to_vec();
    extra.extend_from_slice(&[
        "--window",
        "16",
        "--kill-at",
        "plant:50",
        "--kill-at",
        "controller:120",
        "--kill-at",
        "filter:200",
    ]);
    let s = run_pipeline(&scenario, &tmp.path().join("run"), &extra);
    assert_eq!(s["digest"], reference["digest"]);
    assert_eq!(s["pipeline"]["window"], 16);
    for st in ["plant", "controller", "filter"] {
        assert_eq!(s["pipeline"]["restarts"][st], 1, "{}", s["pipeline"]);
    }
}

#[test]
fn hung_main_thread_with_a_live_heartbeat_is_detected_and_recovers() {
    // The controller's main thread blocks inside tick 3; its heartbeat thread runs on but stops
    // beating once the main thread has used no CPU for a while.
    let s = faulty_run(&["--hang-at", "controller:3"]);
    assert_eq!(s["pipeline"]["restarts"]["controller"], 1);
    let events = s["pipeline"]["events"].as_array().unwrap();
    assert_eq!(events.len(), 1, "one hang, one restart: {events:?}");
    let ev = events[0].as_str().unwrap().to_string();
    assert!(ev.contains("controller") && ev.contains("stalled"), "{ev}");
    // The beats stop HUNG_AFTER after the main thread's last CPU use; the supervisor notices
    // after the stall timeout. Loose bound for loaded machines; the goal is in BENCHMARKS.md.
    assert!(quiet_ms(&ev) >= 700.0 && quiet_ms(&ev) < 10_000.0, "{ev}");
}

#[test]
fn too_many_restarts_stop_with_an_error_naming_the_stage() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let run = PipelineRun::spawn(
        &config(SCENARIO),
        &out,
        &[
            "--set",
            "steps=8",
            "--max-restarts",
            "1",
            "--kill-at",
            "sensor:2",
            "--kill-at",
            "sensor:4",
        ],
    );
    let id = run.id.clone();
    let o = run.wait();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("the sensor stage failed 2 times") && err.contains("--max-restarts 1"),
        "{err}"
    );
    assert!(!out.exists(), "no run directory after a failed run");
    assert!(
        run_files(&id).is_empty(),
        "shared memory left: {:?}",
        run_files(&id)
    );
}

#[test]
fn sigterm_stops_every_stage_and_leaves_no_shared_memory() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let run = PipelineRun::spawn(
        &config("case1_l2_near_qn.toml"),
        &out,
        &["--tick-delay-ms", "20"],
    );
    let id = run.id.clone();
    // Wait until the run is under way (ticks are being summarised).
    let start = Instant::now();
    loop {
        let o = rfs_tests::monitor(&["--once", "--json", "--run", &id, "--wait", "5"]);
        if o.status.success() {
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "run never started: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    assert!(!run_files(&id).is_empty());
    let st = std::process::Command::new("kill")
        .args(["-TERM", &run.pid().to_string()])
        .status()
        .unwrap();
    assert!(st.success());
    let o = run.wait();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "a terminated run exits non-zero");
    assert!(err.contains("SIGTERM"), "{err}");
    assert!(!out.exists(), "no half-written run directory");
    let partial: Vec<_> = std::fs::read_dir(tmp.path())
        .unwrap()
        .flatten()
        .map(|e| e.file_name())
        .collect();
    assert!(partial.is_empty(), "temporary files left: {partial:?}");
    assert_eq!(
        run_files(&id),
        Vec::<std::path::PathBuf>::new(),
        "shared memory left behind"
    );
    // No stage process of the run survives.
    let alive = std::fs::read_dir("/proc")
        .unwrap()
        .flatten()
        .filter(|e| {
            std::fs::read(e.path().join("cmdline"))
                .is_ok_and(|c| c.windows(id.len()).any(|w| w == id.as_bytes()))
        })
        .count();
    assert_eq!(alive, 0, "stage processes of run {id} still alive");
}

#[test]
fn nan_on_the_wire_is_rejected_naming_the_topic_and_the_run_directory_stays() {
    use wire::*;
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    // A previous good run in the same directory.
    let before = run_in_process(&config(SCENARIO), &out, &SHORT)["digest"].clone();
    let run = PipelineRun::spawn(
        &config(SCENARIO),
        &out,
        &["--set", "steps=40", "--tick-delay-ms", "300"],
    );
    let id = RunId::parse(&run.id).unwrap();
    // Play a foreign process: learn the current tick from the summaries, then publish a scan with
    // NaN for a tick ahead, while the stages idle in the supervisor's pause.
    let cfg = id.config().unwrap();
    let node = wire::service::retry_open("test", || create_node(&cfg, "intruder")).unwrap();
    let summary =
        wire::service::retry_open("test", || open_summary(&node, id, OpenMode::OpenOnly)).unwrap();
    let r = summary.reader(ReaderKind::Monitor).unwrap();
    let scan = open_scan(&node, id, OpenMode::OpenOnly).unwrap();
    let tx = scan.sender(4).unwrap();
    // A foreign type on an existing service is refused, naming the service.
    match open_fixed::<TickSummary>(&node, id, Topic::Scan, OpenMode::OpenOnly) {
        Err(e @ WireError::Incompatible { .. }) => assert!(
            e.to_string().contains(&format!("rfs/{}/scan", run.id)),
            "{e}"
        ),
        Err(e) => panic!("expected an incompatible-type error, got {e}"),
        Ok(_) => panic!("a foreign payload type opened the scan service"),
    }
    let start = Instant::now();
    let k = loop {
        if let Some(s) = r.try_recv().unwrap() {
            break s.tick;
        }
        assert!(start.elapsed() < Duration::from_secs(30), "no tick summary");
        std::thread::sleep(Duration::from_millis(5));
    };
    // The first sample may be the history (the tick before); take the newest.
    std::thread::sleep(Duration::from_millis(100));
    let mut k = k;
    while let Some(s) = r.try_recv().unwrap() {
        k = k.max(s.tick);
    }
    let bad = [Measurement {
        z: [f64::NAN, 0.0, 0.0],
    }];
    tx.publish_slice(Header::new(id.0, k + 2, 3, 1), &bad)
        .unwrap();
    // Stay connected (a dropped publisher takes its undelivered samples with it) until the
    // stages are gone, then leave so the supervisor can remove the run.
    let start = Instant::now();
    while stage_processes(&run.id) > 0 && start.elapsed() < Duration::from_secs(30) {
        std::thread::sleep(Duration::from_millis(20));
    }
    drop((tx, scan, r, summary, node));
    let o = run.wait();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains(&format!("rfs/{}/scan", id.env_value())) && err.contains("not finite"),
        "{err}"
    );
    assert!(err.contains("filter"), "{err}");
    assert_eq!(
        read_summary(&out)["digest"],
        before,
        "the previous run directory is intact"
    );
}
