//! `supervisor soak`: short soaks of config/soak_small.toml write soak.csv, laps.csv, soak.json
//! and the figures; every lap's digest equals lap 1's (and the in-process run's), also with
//! stages killed at any moment; a stuck lap is reported and ended; `--duration` bounds the soak;
//! SIGTERM ends a soak with what it measured; bad options are named.

use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use rfs_tests::{bin, config, run_in_process, supervisor};
use serde_json::Value;

/// Starts `supervisor soak config/soak_small.toml --out <out> <extra..>`.
fn spawn_soak(out: &Path, extra: &[&str]) -> std::process::Child {
    Command::new(bin("supervisor"))
        .arg("soak")
        .arg(config("soak_small.toml"))
        .arg("--out")
        .arg(out)
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("starting the soak")
}

/// Waits for `child`, at most `limit` (then SIGTERM and a failed test).
fn wait(child: std::process::Child, limit: Duration) -> Output {
    let pid = child.id() as i32;
    let done = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let watchdog = {
        let done = done.clone();
        std::thread::spawn(move || {
            let start = Instant::now();
            while !done.load(std::sync::atomic::Ordering::Relaxed) {
                if start.elapsed() > limit {
                    // SAFETY: kill(2) on our own child.
                    unsafe { libc::kill(pid, libc::SIGTERM) };
                    return true;
                }
                std::thread::sleep(Duration::from_millis(50));
            }
            false
        })
    };
    let out = child.wait_with_output().expect("waiting for the soak");
    done.store(true, std::sync::atomic::Ordering::Relaxed);
    assert!(
        !watchdog.join().unwrap(),
        "the soak did not end within {limit:?}; stderr:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Runs a soak to its end and checks it passed; returns soak.json.
fn soak_ok(out: &Path, extra: &[&str]) -> Value {
    let o = wait(spawn_soak(out, extra), Duration::from_secs(180));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "soak {extra:?} failed:\n{stderr}");
    read_json(&out.join("soak.json"))
}

fn read_json(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).expect("soak.json")).expect("JSON")
}

/// Checks soak.csv, laps.csv, the verdicts and the figures of a passed soak; returns the digests
/// of laps.csv.
fn check_soak_dir(out: &Path, j: &Value) -> Vec<String> {
    let csv = std::fs::read_to_string(out.join("soak.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    for c in [
        "t_s",
        "lap",
        "ticks_per_s",
        "restarts",
        "rss_kb_supervisor",
        "rss_kb_plant",
        "rss_kb_sensor",
        "rss_kb_filter",
        "rss_kb_controller",
        "rss_kb_soak",
        "shm_files",
        "shm_bytes",
        "fds_supervisor",
    ] {
        assert!(
            header.contains(&c),
            "soak.csv has no column {c}: {header:?}"
        );
    }
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert!(rows.len() >= 20, "{} samples", rows.len());
    assert!(rows.iter().all(|r| r.len() == header.len()));
    // The stages were seen running.
    let plant = header.iter().position(|h| *h == "rss_kb_plant").unwrap();
    assert!(
        rows.iter()
            .any(|r| r[plant].parse::<u64>().is_ok_and(|kb| kb > 0))
    );

    let laps = std::fs::read_to_string(out.join("laps.csv")).unwrap();
    let digests: Vec<String> = laps
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(8).unwrap().to_string())
        .collect();
    assert_eq!(digests.len() as u64, j["laps"].as_u64().unwrap());
    assert!(digests.len() >= 2, "{} laps", digests.len());
    assert!(digests.iter().all(|d| *d == digests[0]), "{digests:?}");
    assert_eq!(j["digest"], digests[0].as_str());
    assert_eq!(
        rfs_tests::read_summary(&out.join("laps").join("1"))["digest"],
        j["digest"]
    );
    assert_eq!(j["mismatched_laps"], serde_json::json!([]));
    assert_eq!(j["leftover_files"], serde_json::json!([]));
    assert_eq!(j["verdict"], "pass", "{j:#}");
    for (name, v) in j["verdicts"].as_object().unwrap() {
        assert_ne!(v["verdict"], "growing", "{name}: {v}");
    }
    for f in ["rss.png", "rate.png", "shm_fds.png"] {
        let p = out.join("figures").join(f);
        assert!(
            std::fs::metadata(&p).is_ok_and(|m| m.len() > 1000),
            "{}",
            p.display()
        );
    }
    digests
}

#[test]
fn short_soak_records_and_every_lap_has_the_same_digest() {
    let _serial = rfs_tests::serial();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("soak");
    // Laps of 1,001 ticks (about 0.6 s, six samples each): 8 s give 14-16 laps.
    let short = ["--set", "steps=1000"];
    let j = soak_ok(
        &out,
        &[&["--duration", "8s", "--sample-every", "100ms"][..], &short].concat(),
    );
    check_soak_dir(&out, &j);
    // Enough laps to judge each lap's peaks (8).
    assert!(j["laps"].as_u64().unwrap() >= 8, "{j:#}");
    assert_eq!(j["verdicts_by"], "laps.csv: each lap's peaks");
    for name in [
        "rss_kb_supervisor",
        "rss_kb_plant",
        "fds_supervisor",
        "shm_files",
    ] {
        assert_eq!(j["verdicts"][name]["verdict"], "flat", "{name}");
    }
    assert_eq!(j["ended_by"], "duration");
    assert_eq!(j["kills"], 0);
    assert_eq!(j["restarts"], 0);
    assert_eq!(j["ticks"], j["laps"].as_u64().unwrap() * 1001);
    // The laps are the scenario's run: the in-process digest.
    let s = run_in_process(&config("soak_small.toml"), &tmp.path().join("ip"), &short);
    assert_eq!(s["digest"], j["digest"]);
    // A second soak replaces the first one's directory. Two to seven laps of about 0.7 s: a
    // single lap would be judged on its samples (start-up ramp included), and eight or more laps
    // of 0.2 s are judged on peaks of only two samples per lap, which swing with the sampling
    // phase under load (a lap's supervisor holds about 100 or 146 descriptors depending on
    // whether a sample falls in its start-up or its run).
    let j2 = soak_ok(
        &out,
        &[
            "--duration",
            "3s",
            "--sample-every",
            "100ms",
            "--set",
            "steps=1000",
        ],
    );
    assert_eq!(j2["laps"].as_u64().map(|l| l >= 2), Some(true), "{j2:#}");
}

#[test]
fn killed_stages_are_restarted_and_the_digest_holds() {
    let _serial = rfs_tests::serial();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("soak");
    let j = soak_ok(
        &out,
        &[
            "--duration",
            "5s",
            "--kill-every",
            "1500ms",
            "--sample-every",
            "200ms",
            "--seed",
            "3",
        ],
    );
    check_soak_dir(&out, &j);
    assert!(j["kills"].as_u64().unwrap() >= 1, "{j:#}");
    assert!(j["restarts"].as_u64().unwrap() >= 1, "{j:#}");
    let csv = std::fs::read_to_string(out.join("soak.csv")).unwrap();
    let last: Vec<&str> = csv.lines().last().unwrap().split(',').collect();
    assert!(
        last[4].parse::<u64>().unwrap() >= 1,
        "kills column: {last:?}"
    );
}

#[test]
fn sigterm_ends_the_soak_with_what_it_measured() {
    let _serial = rfs_tests::serial();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("soak");
    let child = spawn_soak(
        &out,
        &[
            "--duration",
            "1h",
            "--sample-every",
            "100ms",
            "--set",
            "steps=1000",
        ],
    );
    let deadline = Instant::now() + Duration::from_secs(60);
    // Until a lap has finished.
    while std::fs::read_to_string(out.join("laps.csv"))
        .map(|t| t.lines().count() < 2)
        .unwrap_or(true)
    {
        assert!(Instant::now() < deadline, "no lap finished within 60 s");
        std::thread::sleep(Duration::from_millis(50));
    }
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let o = wait(child, Duration::from_secs(60));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    let j = read_json(&out.join("soak.json"));
    assert_eq!(j["ended_by"], "SIGTERM", "{j:#}");
    assert!(j["laps"].as_u64().unwrap() >= 1);
    assert_eq!(j["mismatched_laps"], serde_json::json!([]));
    assert_eq!(j["leftover_files"], serde_json::json!([]));
}

#[test]
fn bad_options_are_named() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("soak");
    let scenario = config("soak_small.toml");
    let args = |extra: &[&str]| {
        let mut a = vec!["soak", scenario.to_str().unwrap(), "--out"];
        a.push(out.to_str().unwrap());
        a.extend_from_slice(extra);
        supervisor(&a)
    };
    for (opt, value, says) in [
        ("--duration", "10 parsecs", "parsecs"),
        ("--duration", "10", "no unit"),
        ("--kill-every", "0s", "longer than zero"),
        ("--stuck-after", "1s", "at least 5s"),
        ("--sample-every", "fast", "number"),
    ] {
        let o = args(&[opt, value]);
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{opt} {value} was accepted");
        assert!(e.contains(opt) && e.contains(says), "{opt} {value}: {e}");
        assert!(!out.exists(), "{opt} {value} created the soak directory");
    }
    // A directory that is not a soak's is left alone.
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("precious.txt"), "keep").unwrap();
    let o = args(&["--duration", "1s"]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(e.contains("not a soak directory"), "{e}");
    assert_eq!(
        std::fs::read_to_string(out.join("precious.txt")).unwrap(),
        "keep"
    );
}

/// Kills at any moment (start-up, port creation, the first tick, restores, shut-down): every
/// killed stage is restarted, every lap has lap 1's digest and nothing is left behind.
#[test]
fn stages_killed_at_any_moment_every_300ms_change_nothing() {
    let _serial = rfs_tests::serial();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("soak");
    let j = soak_ok(
        &out,
        &[
            "--duration",
            "6s",
            "--kill-every",
            "300ms",
            "--sample-every",
            "200ms",
            "--seed",
            "5",
        ],
    );
    check_soak_dir(&out, &j);
    assert_eq!(j["kill_mode"], "anytime", "{j:#}");
    assert!(j["kills"].as_u64().unwrap() >= 10, "{j:#}");
    assert!(j["restart_ms"]["count"].as_u64().unwrap() >= 1, "{j:#}");
    assert_eq!(j["failed_lap"], Value::Null, "{j:#}");
    assert_eq!(j["leaky_laps"], serde_json::json!([]), "{j:#}");
    assert_eq!(j["leftover_files"], serde_json::json!([]), "{j:#}");
}

/// The lap supervisor's pid (the soak's child `supervisor run`), once it exists.
fn lap_pid(soak: u32, limit: Duration) -> i32 {
    let start = Instant::now();
    loop {
        let kids = std::fs::read_to_string(format!("/proc/{soak}/task/{soak}/children"))
            .unwrap_or_default();
        if let Some(p) = kids.split_whitespace().next() {
            return p.parse().unwrap();
        }
        assert!(start.elapsed() < limit, "no lap started within {limit:?}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A lap that makes no progress (its supervisor SIGSTOPped) is reported stuck, with the tick,
/// and ended; the soak fails and leaves nothing behind.
#[test]
fn a_stuck_lap_is_reported_and_ended() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("soak");
    let child = spawn_soak(
        &out,
        &[
            "--duration",
            "1h",
            "--stuck-after",
            "5s",
            "--set",
            "steps=200000",
        ],
    );
    let lap = lap_pid(child.id(), Duration::from_secs(60));
    // Under way: a progress line (every 2 s) has been read, then no tick advances.
    std::thread::sleep(Duration::from_secs(4));
    // SAFETY: kill(2) on our grandchild.
    unsafe { libc::kill(lap, libc::SIGSTOP) };
    let o = wait(child, Duration::from_secs(120));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{stderr}");
    let j = read_json(&out.join("soak.json"));
    assert_eq!(j["ended_by"], "failed lap", "{j:#}");
    assert_eq!(j["failed_lap"]["stuck"], true, "{j:#}");
    assert_eq!(j["failed_lap"]["lap"], 1, "{j:#}");
    assert!(j["failed_lap"]["tick"].as_u64().unwrap() > 0, "{j:#}");
    let why = j["failed_lap"]["error"].as_str().unwrap();
    assert!(why.contains("stuck at tick"), "{why}");
    assert!(stderr.contains("stuck at tick"), "{stderr}");
    assert_eq!(j["leftover_files"], serde_json::json!([]), "{j:#}");
}

/// `--duration` bounds the whole soak: a lap still under way a grace period (`--stuck-after`)
/// after it is stopped and not counted.
#[test]
fn duration_bounds_the_soak_with_a_lap_under_way() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("soak");
    let child = spawn_soak(
        &out,
        &[
            "--duration",
            "2s",
            "--stuck-after",
            "5s",
            "--set",
            "steps=2000000",
        ],
    );
    let o = wait(child, Duration::from_secs(120));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(out.join("soak.json").exists(), "{stderr}");
    let j = read_json(&out.join("soak.json"));
    assert_eq!(j["ended_by"], "duration", "{j:#}\n{stderr}");
    assert_eq!(j["laps"], 0, "{j:#}");
    assert!(stderr.contains("after --duration: stopped"), "{stderr}");
    // 2 s, then 5 s of grace; the rest is start-up and shut-down.
    let elapsed = j["elapsed_s"].as_f64().unwrap();
    assert!(elapsed < 60.0, "{elapsed} s");
    assert_eq!(j["leftover_files"], serde_json::json!([]), "{j:#}");
}
