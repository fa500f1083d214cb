//! `supervisor scans` / `track` on bad or incomplete input: every problem is an error naming the
//! file, line or key (nothing silently skipped or clamped), and a gap in the scans is predicted over
//! the time that elapsed.

use rfs_tests::{config, supervisor};
use serde_json::Value;
use std::path::Path;

fn run(args: &[&str]) -> (bool, String) {
    let o = supervisor(args);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(!err.contains("panicked"), "{err}");
    (o.status.success(), err)
}

fn scans(scen: &Path, out: &Path, set: &[&str]) -> (bool, String) {
    let mut a = vec![
        "scans",
        scen.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    for s in set {
        a.extend_from_slice(&["--set", s]);
    }
    run(&a)
}

fn track(scen: &Path, scans: &Path, truth: Option<&Path>, out: &Path) -> (bool, String) {
    let mut a = vec![
        "track",
        scen.to_str().unwrap(),
        "--scans",
        scans.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    if let Some(t) = truth {
        a.extend_from_slice(&["--truth", t.to_str().unwrap()]);
    }
    run(&a)
}

/// The lines of `file` whose `k` is outside `gap`, written to `to`.
fn drop_steps(file: &Path, to: &Path, gap: std::ops::RangeInclusive<u64>) {
    let text = std::fs::read_to_string(file).unwrap();
    let kept: Vec<&str> = text
        .lines()
        .filter(|l| {
            let v: Value = serde_json::from_str(l).unwrap();
            !gap.contains(&v["k"].as_u64().unwrap())
        })
        .collect();
    std::fs::write(to, kept.join("\n") + "\n").unwrap();
}

#[test]
fn scheduled_births_and_deaths_that_cannot_happen_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let scen = config("vo_lgcv.toml");
    let cases: [(&str, &str); 3] = [
        (
            "plant.births.3.k=150",
            "vo_lgcv.toml: plant.births[3].k: tick 150 is after the last step (99)",
        ),
        (
            "plant.deaths.0.ids=[0, 42]",
            "vo_lgcv.toml: plant.deaths[0].ids: agent 42 does not exist at tick 70",
        ),
        (
            "plant.deaths.0.count=20",
            "vo_lgcv.toml: plant.deaths[0].count: 20 agents cannot die at tick 70: 8 are alive then",
        ),
    ];
    for (i, (set, msg)) in cases.iter().enumerate() {
        let out = dir.path().join(format!("out{i}"));
        let (ok, err) = scans(&scen, &out, &[set]);
        assert!(!ok, "{set} should fail");
        assert!(err.contains(msg), "expected `{msg}` in:\n{err}");
        assert!(!out.exists());
    }
}

#[test]
fn scan_and_truth_lines_with_unknown_keys_are_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let scen = config("vo_lgcv.toml");
    let s = dir.path().join("scans.jsonl");
    std::fs::write(
        &s,
        "{\"k\": 0, \"t\": 0.0, \"z\": [[1.0, 2.0]]}\n{\"k\": 1, \"t\": 1.0, \"z\": [], \"clutter\": 3}\n",
    )
    .unwrap();
    let out = dir.path().join("out");
    let (ok, err) = track(&scen, &s, None, &out);
    assert!(!ok);
    assert!(
        err.contains("scans.jsonl:2: unknown key \"clutter\""),
        "{err}"
    );
    std::fs::write(&s, "{\"k\": 0, \"t\": 0.0, \"z\": [[1.0, 2.0]]}\n").unwrap();
    let t = dir.path().join("truth.jsonl");
    std::fs::write(
        &t,
        "{\"k\": 0, \"t\": 0.0, \"x\": [[1.0, 0.0, 2.0, 0.0]], \"idx\": [0]}\n",
    )
    .unwrap();
    let (ok, err) = track(&scen, &s, Some(&t), &out);
    assert!(!ok);
    assert!(err.contains("truth.jsonl:1: unknown key \"idx\""), "{err}");
    assert!(!out.exists());
}

#[test]
fn truth_not_matching_the_scans_names_the_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let scen = config("vo_lgcv.toml");
    let data = dir.path().join("data");
    assert!(scans(&scen, &data, &[]).0);
    let t = dir.path().join("truth_short.jsonl");
    drop_steps(&data.join("truth.jsonl"), &t, 40..=40);
    let out = dir.path().join("out");
    let (ok, err) = track(&scen, &data.join("scans.jsonl"), Some(&t), &out);
    assert!(!ok);
    assert!(
        err.contains("truth_short.jsonl:41: k 41 does not match the scan on")
            && err.contains("scans.jsonl:41 (k 40)"),
        "{err}"
    );
    // Empty scans with truth: the message says the scans are empty.
    let empty = dir.path().join("empty.jsonl");
    std::fs::write(&empty, "").unwrap();
    let (ok, err) = track(&scen, &empty, Some(&data.join("truth.jsonl")), &out);
    assert!(!ok);
    assert!(
        err.contains("empty.jsonl: no scans: the scans are empty"),
        "{err}"
    );
    assert!(!out.exists());
}

#[test]
fn a_gap_in_the_scans_keeps_the_targets() {
    let dir = tempfile::tempdir().unwrap();
    let scen = config("vo_lgcv.toml");
    let data = dir.path().join("data");
    assert!(scans(&scen, &data, &[]).0);
    let (s, t) = (dir.path().join("s.jsonl"), dir.path().join("t.jsonl"));
    drop_steps(&data.join("scans.jsonl"), &s, 10..=14);
    drop_steps(&data.join("truth.jsonl"), &t, 10..=14);
    let out = dir.path().join("out");
    let (ok, err) = track(&scen, &s, Some(&t), &out);
    assert!(ok, "{err}");
    let est: Vec<Value> = std::fs::read_to_string(out.join("estimates.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(est.len(), 95);
    assert_eq!(est[10]["k"], 15);
    for e in &est[10..14] {
        let c = e["cardinality"].as_f64().unwrap();
        assert!(c > 2.5 && c < 4.5, "k {}: expected cardinality {c}", e["k"]);
    }
    // Scans 1.5 steps apart cannot be predicted in whole steps: the line is named.
    let bad = dir.path().join("bad.jsonl");
    std::fs::write(
        &bad,
        "{\"k\": 0, \"t\": 0.0, \"z\": []}\n{\"k\": 1, \"t\": 1.5, \"z\": []}\n",
    )
    .unwrap();
    let out2 = dir.path().join("out2");
    let (ok, err) = track(&scen, &bad, None, &out2);
    assert!(!ok);
    assert!(
        err.contains("bad.jsonl:2: t = 1.5 is 1.5 steps of dt = 1 s"),
        "{err}"
    );
    assert!(!out2.exists());
}
