//! The stepping API the Python package uses: a scenario's filter stepped scan by scan
//! ([`Tracker`]) gives what `track` writes, a scenario built from a table is the file's, and a
//! scenario of `[model]`, `[sensor]` and `[filter]` alone can be tracked but not run.

use rfs::phd::io::{Scan, read_estimates};
use rfs::run::tracking::{Tracker, simulate_scans, track};
use rfs::scenario::Scenario;

fn vo() -> Scenario {
    Scenario::load(&crate::support::config("vo_lgcv.toml"), &[]).unwrap()
}

#[test]
fn the_tracker_stepped_scan_by_scan_gives_what_track_writes() {
    let s = vo();
    let (mut scans, truth) = simulate_scans(&s).unwrap();
    scans.truncate(40);
    // Two scans lost: the scan after them comes three steps after the one before.
    scans.drain(20..22);
    let dir = tempfile::tempdir().unwrap();
    let truth: Vec<_> = truth
        .into_iter()
        .filter(|t| scans.iter().any(|s| s.k == t.k))
        .collect();
    track(&s, &scans, Some(&truth), &dir.path().join("t")).unwrap();
    let written = read_estimates(&dir.path().join("t/estimates.jsonl"), Some(4)).unwrap();
    let mut tracker = Tracker::new(&s).unwrap();
    let mut prev_t = -s.spec.dt;
    for (scan, want) in scans.iter().zip(&written) {
        let steps = ((scan.t - prev_t) / s.spec.dt).round() as u64;
        prev_t = scan.t;
        let got = tracker.step(steps, scan).unwrap();
        assert_eq!(got.x, want.x, "scan k = {}", scan.k);
        assert_eq!(got.cardinality, want.cardinality);
    }
    assert_eq!(
        tracker.expected_cardinality(),
        written.last().unwrap().cardinality
    );
    assert_eq!(
        tracker.intensity().total_weight(),
        tracker.expected_cardinality()
    );
}

#[test]
fn a_bad_step_count_or_scan_leaves_the_tracker_unchanged() {
    let s = vo();
    let mut tracker = Tracker::new(&s).unwrap();
    let scan = |z: Vec<Vec<f64>>| Scan { k: 0, t: 1.0, z };
    let e = tracker.step(0, &scan(vec![])).unwrap_err().to_string();
    assert!(e.contains("steps since the previous scan: 0"), "{e}");
    let e = tracker
        .step(1, &scan(vec![vec![1.0, f64::NAN]]))
        .unwrap_err()
        .to_string();
    assert!(e.contains("NaN") || e.contains("finite"), "{e}");
    assert_eq!(tracker.expected_cardinality(), 0.0);
    tracker.step(1, &scan(vec![vec![1.0, 2.0]])).unwrap();
    assert!(tracker.expected_cardinality() > 0.0);
}

#[test]
fn a_scenario_from_its_table_is_the_files() {
    let path = crate::support::config("case1_l2q_qn.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let from_text = Scenario::parse("f.toml", &text, &["steps=7".into()], None).unwrap();
    let from_table =
        Scenario::from_table("f.toml", text.parse().unwrap(), &["steps=7".into()], None).unwrap();
    assert_eq!(from_text.spec, from_table.spec);
    assert_eq!(from_text.initial, from_table.initial);
    assert_eq!(from_table.spec.steps, 7);
}

const TRACK_ONLY: &str = r#"
dt = 1.0
[model]
kind = "constant_velocity"
[sensor]
p_detect = 0.9
noise = 1.0
clutter_rate = 2.0
region = [[-100.0, 100.0], [-100.0, 100.0]]
[filter]
kind = "phd"
process_noise = 0.01
births = [ { mean = [0.0, 0.0, 0.0, 0.0], cov = [100.0, 4.0, 100.0, 4.0] } ]
"#;

#[test]
fn a_scenario_of_model_sensor_and_filter_alone_tracks_but_does_not_run() {
    let s = Scenario::parse("track.toml", TRACK_ONLY, &[], None).unwrap();
    assert_eq!(s.spec.steps, 0);
    let e = s.require_swarm().unwrap_err().to_string();
    assert!(
        e.starts_with("track.toml: initial: no agents") && e.contains("supervisor track"),
        "{e}"
    );
    let e = simulate_scans(&s).err().unwrap().to_string();
    assert!(e.contains("initial: no agents"), "{e}");
    let e = rfs::stages::build::stages(&s).err().unwrap().to_string();
    assert!(e.contains("initial: no agents"), "{e}");
    let scans: Vec<Scan> = (0..10)
        .map(|k| Scan {
            k,
            t: k as f64,
            z: vec![vec![2.0 * k as f64, 5.0]],
        })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let summary = track(&s, &scans, None, &dir.path().join("t")).unwrap();
    let n = summary["tracking"]["final_expected_cardinality"]
        .as_f64()
        .unwrap();
    assert!((n - 1.0).abs() < 0.2, "{summary}");
    // With agents but no steps, the swarm cannot be simulated: the steps are named.
    let with_agents = format!(
        "{TRACK_ONLY}\n[initial]\ncomponents = [ {{ mean = [0.0, 0.0, 0.0, 0.0] }} ]\ncov = 1.0\n"
    );
    let s = Scenario::parse("agents.toml", &with_agents, &[], None).unwrap();
    let e = s.require_swarm().unwrap_err().to_string();
    assert!(e.starts_with("agents.toml: steps: missing"), "{e}");
    // A scenario with a plant still needs its steps when it is loaded.
    let with_plant = format!("{TRACK_ONLY}\n[plant]\nprocess_noise = 0.01\n");
    let e = Scenario::parse("plant.toml", &with_plant, &[], None)
        .unwrap_err()
        .to_string();
    assert_eq!(e, "plant.toml: steps: must be at least 1");
}
