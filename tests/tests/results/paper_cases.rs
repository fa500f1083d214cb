//! The paper's Section VI.A, Cases 1-3, run from the scenario files exactly as a user runs them:
//! `supervisor run config/<case>.toml --out DIR --in-process`. Each test checks the case's
//! qualitative result.

use rfs_tests::{config, f64s, run_in_process};
use serde_json::Value;

fn run(case: &str) -> (Value, tempfile::TempDir) {
    let dir = tempfile::tempdir().unwrap();
    let s = run_in_process(
        &config(&format!("{case}.toml")),
        &dir.path().join("run"),
        &[],
    );
    (s, dir)
}

fn axis_errors(s: &Value) -> Vec<Vec<f64>> {
    s["final"]["error_axis"]
        .as_array()
        .unwrap()
        .iter()
        .map(f64s)
        .collect()
}

fn max_axis(e: &[f64]) -> f64 {
    e.iter().copied().fold(0.0, f64::max)
}

fn settling(s: &Value) -> Vec<Option<f64>> {
    s["final"]["settling_time_s"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64())
        .collect()
}

#[test]
fn case1_pure_l2_fails_from_far() {
    let (s, _d) = run("case1_l2_far_qn");
    for e in s["final"]["error_euclid"].as_array().unwrap() {
        assert!(
            e.as_f64().unwrap() > 1.0,
            "pure L2^2 from (+-3, +-3) should not converge: {s}"
        );
    }
}

#[test]
fn case1_pure_l2_converges_from_near() {
    let (s, _d) = run("case1_l2_near_qn");
    for e in s["final"]["error_euclid"].as_array().unwrap() {
        assert!(e.as_f64().unwrap() < 0.05, "{s}");
    }
}

#[test]
fn case1_l2_quadratic_qn_mpc_converges_and_settles() {
    let (s, _d) = run("case1_l2q_qn");
    for e in axis_errors(&s) {
        assert!(max_axis(&e) < 0.03, "per-axis error {e:?}");
    }
    for t in settling(&s) {
        let t = t.expect("settled");
        assert!(t <= 0.25, "settling time {t}");
    }
}

#[test]
fn case1_l2_quadratic_ilqr_converges_fast() {
    let (s, d) = run("case1_l2q_ilqr");
    for e in axis_errors(&s) {
        assert!(max_axis(&e) < 0.03, "per-axis error {e:?}");
    }
    for t in settling(&s) {
        let t = t.expect("settled");
        assert!(t <= 0.1, "settling time {t}");
    }
    // The whole-horizon solve happens at tick 0: its iteration count is in the first row.
    let ticks = std::fs::read_to_string(d.path().join("run/ticks.csv")).unwrap();
    let header: Vec<&str> = ticks.lines().next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "iterations").unwrap();
    let iters: u64 = ticks
        .lines()
        .nth(1)
        .unwrap()
        .split(',')
        .nth(col)
        .unwrap()
        .parse()
        .unwrap();
    assert!(iters > 0 && iters < 50, "iLQR iterations {iters}");
}

#[test]
fn case1_cauchy_schwarz_runs() {
    let (s, _d) = run("case1_cs_qn");
    assert_eq!(s["final"]["positions"].as_array().unwrap().len(), 4);
    assert!(s["final"]["distance"].as_f64().unwrap().is_finite());
}

/// Case 2: components 1 and 3 reach their own targets; 2 and 4 share the third and stay apart.
fn check_case2(s: &Value) {
    let e = axis_errors(s);
    let eu = f64s(&s["final"]["error_euclid"]);
    assert!(eu[0] < 0.15 && eu[2] < 0.15, "components 1 and 3: {eu:?}");
    for i in [1, 3] {
        let m = max_axis(&e[i]);
        assert!(
            (0.2..=0.6).contains(&m),
            "component {} per-axis offset {:?}",
            i + 1,
            e[i]
        );
    }
    let p: Vec<Vec<f64>> = s["final"]["positions"]
        .as_array()
        .unwrap()
        .iter()
        .map(f64s)
        .collect();
    let gap = ((p[1][0] - p[3][0]).powi(2) + (p[1][1] - p[3][1]).powi(2)).sqrt();
    assert!(gap > 0.4, "components 2 and 4 should stay apart: {gap}");
}

#[test]
fn case2_qn_mpc() {
    check_case2(&run("case2_qn").0);
}

#[test]
fn case2_ilqr() {
    check_case2(&run("case2_ilqr").0);
}

/// Case 3: the fifth target at the origin pulls every component in: per-axis offsets 0.1 to 0.25.
fn check_case3(s: &Value) {
    for e in axis_errors(s) {
        for v in e {
            assert!((0.1..=0.25).contains(&v), "per-axis offset {v}");
        }
    }
}

#[test]
fn case3_qn_mpc() {
    check_case3(&run("case3_qn").0);
}

#[test]
fn case3_ilqr() {
    check_case3(&run("case3_ilqr").0);
}

#[test]
fn two_runs_give_the_same_digest() {
    let (a, _d1) = run("case2_ilqr");
    let (b, _d2) = run("case2_ilqr");
    assert_eq!(a["digest"], b["digest"]);
    assert_eq!(a["digest"].as_str().unwrap().len(), 64);
    // A different scenario gives a different digest.
    let (c, _d3) = run("case2_qn");
    assert_ne!(a["digest"], c["digest"]);
}
