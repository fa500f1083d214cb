//! The closed loop with the GM-PHD filter in the loop: births and deaths change what the filter
//! believes, and runs are deterministic.

use rfs_tests::run_in_process;
use serde_json::Value;
use std::path::Path;

/// A small double-integrator swarm with a GM-PHD filter; `plant` is the `[plant]` section.
fn scenario(dir: &Path, plant: &str) -> std::path::PathBuf {
    let text = format!(
        r#"
name = "di_phd"
seed = 3
dt = 0.1
steps = 40
[model]
kind = "double_integrator"
[initial]
cov = 0.01
components = [ {{ mean = [2.0, 2.0, 0.0, 0.0] }}, {{ mean = [-2.0, 2.0, 0.0, 0.0] }}, {{ mean = [-2.0, -2.0, 0.0, 0.0] }},
               {{ mean = [2.0, -2.0, 0.0, 0.0] }}, {{ mean = [3.0, 0.0, 0.0, 0.0] }}, {{ mean = [-3.0, 0.0, 0.0, 0.0] }} ]
[plant]
process_noise = [1e-6, 1e-6, 1e-6, 1e-6]
{plant}
[sensor]
p_detect = 0.98
noise = 0.0025
clutter_rate = 3.0
region = [[-5.0, 5.0], [-5.0, 5.0]]
[filter]
kind = "phd"
p_survive = 0.99
process_noise = [1e-4, 1e-4, 1e-3, 1e-3]
births = [ {{ mean = [0.0, 0.0, 0.0, 0.0], cov = [0.05, 0.05, 0.01, 0.01], weight = 0.1 }} ]
ospa_cutoff = 1.0
[desired]
cov = 0.25
points = [[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0], [0.0, 1.0], [0.0, -1.0], [1.0, 0.0], [-1.0, 0.0]]
[distance]
kind = "l2q"
self_weight = 600.0
alpha = 1.0
[controller]
kind = "qn_mpc"
r = 1.0
"#
    );
    let p = dir.join("scenario.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn column(dir: &Path, name: &str) -> Vec<f64> {
    let text = std::fs::read_to_string(dir.join("ticks.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let c = header.iter().position(|h| *h == name).unwrap();
    lines
        .map(|l| l.split(',').nth(c).unwrap().parse().unwrap())
        .collect()
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

#[test]
fn births_only_grow_the_estimated_count() {
    let dir = tempfile::tempdir().unwrap();
    let scen = scenario(
        dir.path(),
        "births = [ { k = 10, count = 2, mean = [0.0, 0.0, 0.0, 0.0], cov = 0.01 }, { k = 20, count = 1, mean = [0.0, 0.0, 0.0, 0.0], cov = 0.01 } ]",
    );
    let out = dir.path().join("run");
    let s: Value = run_in_process(&scen, &out, &[]);
    let truth = column(&out, "true_count");
    let est = column(&out, "extracted_count");
    assert_eq!((truth[0], truth[40]), (6.0, 9.0));
    let (before, after) = (mean(&est[2..10]), mean(&est[30..]));
    assert!(
        after > before + 2.0,
        "extracted count should grow by about 3: {before} -> {after}"
    );
    assert!(
        s["tracking"]["cardinality_mae"].as_f64().unwrap() < 1.0,
        "{s}"
    );
}

#[test]
fn deaths_only_shrink_the_estimated_count() {
    let dir = tempfile::tempdir().unwrap();
    let scen = scenario(
        dir.path(),
        "deaths = [ { k = 10, ids = [0, 1] }, { k = 20, count = 1 } ]",
    );
    let out = dir.path().join("run");
    let s: Value = run_in_process(&scen, &out, &[]);
    let truth = column(&out, "true_count");
    let expected = column(&out, "expected_count");
    assert_eq!((truth[0], truth[40]), (6.0, 3.0));
    let (before, after) = (mean(&expected[2..10]), mean(&expected[30..]));
    assert!(
        after < before - 2.0,
        "expected count should shrink by about 3: {before} -> {after}"
    );
    assert_eq!(s["final"]["agents"], 3);
}

#[test]
fn tracking_runs_are_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    let scen = scenario(
        dir.path(),
        "births = [ { k = 5, count = 1, mean = [0.0, 0.0, 0.0, 0.0], cov = 0.01 } ]",
    );
    let a = run_in_process(&scen, &dir.path().join("a"), &[]);
    let b = run_in_process(&scen, &dir.path().join("b"), &[]);
    assert_eq!(a["digest"], b["digest"]);
    let c = run_in_process(&scen, &dir.path().join("c"), &["--set", "seed=4"]);
    assert_ne!(
        a["digest"], c["digest"],
        "the seed changes the noise and the clutter"
    );
}
