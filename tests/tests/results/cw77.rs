//! The paper's last results: 77 spacecraft under Clohessy-Wiltshire dynamics forming a rotating star,
//! with perfect information and with the GM-PHD filter in the loop; and the figures of a run.

use rfs_tests::{config, run_in_process, supervisor};
use serde_json::Value;
use std::path::Path;

fn ticks(dir: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(dir.join("ticks.csv")).unwrap();
    text.lines()
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

fn col(rows: &[Vec<String>], name: &str) -> Vec<f64> {
    let c = rows[0].iter().position(|h| h == name).unwrap();
    rows[1..].iter().map(|r| r[c].parse().unwrap()).collect()
}

#[test]
fn perfect_information_forms_the_star() {
    let dir = tempfile::tempdir().unwrap();
    let s: Value = run_in_process(&config("cw77_perfect.toml"), &dir.path().join("run"), &[]);
    let f = &s["final"];
    assert_eq!(f["agents"], 77);
    let covered = f["targets_covered"].as_u64().unwrap();
    let err = f["assignment_error_mean"].as_f64().unwrap();
    assert!(covered >= 70, "targets covered {covered} of 77");
    assert!(err < 0.25, "mean assignment error {err} m");
}

#[test]
fn imperfect_information_tracks_and_forms_the_star() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let s: Value = run_in_process(&config("cw77_imperfect.toml"), &out, &[]);
    let rows = ticks(&out);
    let truth = col(&rows, "true_count");
    let extracted = col(&rows, "extracted_count");
    // The true cardinality changes at least four times.
    let changes = truth.windows(2).filter(|w| w[0] != w[1]).count();
    assert!(changes >= 4, "true count changes {changes} times");
    let after: Vec<bool> = truth
        .iter()
        .zip(&extracted)
        .skip(5)
        .map(|(t, e)| (t - e).abs() <= 3.0)
        .collect();
    let share = after.iter().filter(|b| **b).count() as f64 / after.len() as f64;
    assert!(
        share >= 0.9,
        "extracted count within 3 of the truth on {share} of the ticks"
    );
    let f = &s["final"];
    let agents = f["agents"].as_u64().unwrap() as f64;
    let covered = f["targets_covered"].as_u64().unwrap() as f64;
    assert!(
        covered >= 0.6 * agents,
        "{covered} targets covered by {agents} agents"
    );
    for k in ["ospa_mean", "gospa_mean", "cardinality_mae"] {
        assert!(
            s["tracking"][k].as_f64().unwrap().is_finite(),
            "tracking.{k}"
        );
    }
    // agents.csv and estimates.csv hold per-tick rows with id, state and control.
    let agents_csv = std::fs::read_to_string(out.join("agents.csv")).unwrap();
    assert!(agents_csv.starts_with("k,t,id,alive,x,y,z,vx,vy,vz,ax,ay,az\n"));
    assert!(
        agents_csv.lines().count() > 75 * 81,
        "one row per tick and agent"
    );
}

#[test]
fn imperfect_runs_are_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    let short = ["--set", "steps=12"];
    let a = run_in_process(
        &config("cw77_imperfect.toml"),
        &dir.path().join("a"),
        &short,
    );
    let b = run_in_process(
        &config("cw77_imperfect.toml"),
        &dir.path().join("b"),
        &short,
    );
    assert_eq!(a["digest"], b["digest"]);
}

fn check_figures(dir: &Path, expect: &[&str]) {
    let o = supervisor(&["plot", dir.to_str().unwrap()]);
    assert!(
        o.status.success(),
        "plot failed:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    for name in expect {
        for ext in ["png", "svg"] {
            let p = dir.join("figures").join(format!("{name}.{ext}"));
            let len = std::fs::metadata(&p)
                .unwrap_or_else(|_| panic!("{} missing", p.display()))
                .len();
            assert!(len > 2000, "{} is only {len} bytes", p.display());
        }
    }
    let svg = std::fs::read_to_string(dir.join("figures/trajectories.svg")).unwrap();
    assert!(
        svg.contains("x [m]") && svg.contains("targets"),
        "axes and legend are labelled"
    );
}

#[test]
fn plots_of_a_case_run_and_a_cw_run() {
    let dir = tempfile::tempdir().unwrap();
    let case = dir.path().join("case1");
    run_in_process(&config("case1_l2q_ilqr.toml"), &case, &[]);
    check_figures(
        &case,
        &["trajectories", "positions", "controls", "cardinality"],
    );
    let cw = dir.path().join("cw");
    run_in_process(&config("cw77_imperfect.toml"), &cw, &["--set", "steps=10"]);
    check_figures(
        &cw,
        &[
            "trajectories",
            "positions",
            "controls",
            "cardinality",
            "ospa",
        ],
    );
    // A directory that is not a run gives a clear error.
    let o = supervisor(&["plot", dir.path().to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("not a run directory"));
}
