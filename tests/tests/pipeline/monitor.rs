//! Monitors attach read-only at any time: a late joiner gets the current tick; several at once;
//! a clear message when no run matches.

use std::time::{Duration, Instant};

use rfs_tests::{PipelineRun, config, monitor};

#[test]
fn late_monitor_gets_the_current_tick_and_several_can_watch() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let run = PipelineRun::spawn(
        &config("case1_l2_near_qn.toml"),
        &out,
        &["--tick-delay-ms", "40"],
    );
    let id = run.id.clone();
    let start = Instant::now();
    let snapshot = || loop {
        let o = monitor(&["--once", "--json", "--run", &id, "--wait", "5"]);
        if o.status.success() {
            break serde_json::from_slice::<serde_json::Value>(&o.stdout).expect("one JSON object");
        }
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
    };
    // Once the run is under way (however long its start took on this machine), a monitor
    // that joins later gets the tick of that moment, not the run's first.
    let mut first = snapshot();
    while first["tick"].as_u64().unwrap() < 2 {
        assert!(start.elapsed() < Duration::from_secs(30), "{first}");
        std::thread::sleep(Duration::from_millis(50));
        first = snapshot();
    }
    // Two JSON monitors at once, started now (the run has about 2 s to go), each sees
    // consecutive later ticks to the end.
    let a = std::process::Command::new(rfs_tests::bin("monitor"))
        .args(["--json", "--run", &id])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let b = std::process::Command::new(rfs_tests::bin("monitor"))
        .args(["--json", "--run", &id])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(300));
    let snap = snapshot();
    assert_eq!(snap["run"], id);
    assert_eq!(snap["scenario"], "case1_l2_near_qn");
    assert_eq!(snap["true_count"], 4);
    let (k0, k) = (
        first["tick"].as_u64().unwrap(),
        snap["tick"].as_u64().unwrap(),
    );
    assert!(
        k > k0 && k <= 50,
        "a late joiner sees the current tick: {k} after {k0} 300 ms earlier"
    );
    let o = run.wait();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // The monitor's closest pair is the run's, at the same tick.
    let ticks = std::fs::read_to_string(out.join("ticks.csv")).unwrap();
    let header: Vec<&str> = ticks.lines().next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "min_separation").unwrap();
    let row: Vec<&str> = ticks
        .lines()
        .nth(k as usize + 1)
        .unwrap()
        .split(',')
        .collect();
    let want: f64 = row[col].parse().unwrap();
    let got = snap["min_separation"].as_f64().expect("a closest pair");
    assert!(
        want > 0.0 && (got - want).abs() <= 1e-9 * want,
        "{got} against {want}"
    );
    for m in [a, b] {
        let o = m.wait_with_output().unwrap();
        let ticks: Vec<u64> = String::from_utf8_lossy(&o.stdout)
            .lines()
            .map(|l| {
                serde_json::from_str::<serde_json::Value>(l).unwrap()["tick"]
                    .as_u64()
                    .unwrap()
            })
            .collect();
        assert!(ticks.len() >= 5, "{ticks:?}");
        assert!(ticks.windows(2).all(|w| w[1] > w[0]), "{ticks:?}");
        assert_eq!(
            *ticks.last().unwrap(),
            50,
            "the monitor follows the run to its end"
        );
    }
    assert_eq!(rfs_tests::read_summary(&out)["mode"], "pipeline");
}

#[test]
fn no_run_found_is_said_clearly() {
    let o = monitor(&["--once", "--run", "0123456789abcdef"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("no running run matches") && err.contains("Runs on this machine"),
        "{err}"
    );
}
