//! The pipeline (four stage processes over iceoryx2) writes the same run directory as the
//! in-process loop: the same digest and byte-identical record files.

use rfs_tests::{config, run_in_process, run_pipeline};

fn same_run(scenario: &str, extra: &[&str]) {
    same_run_with(scenario, extra, &[]);
}

/// `pipeline_only`: options of the pipeline run alone (e.g. `--window`).
fn same_run_with(scenario: &str, extra: &[&str], pipeline_only: &[&str]) {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("in_process"), tmp.path().join("pipeline"));
    let sa = run_in_process(&config(scenario), &a, extra);
    let all: Vec<&str> = extra.iter().chain(pipeline_only).copied().collect();
    let sb = run_pipeline(&config(scenario), &b, &all);
    assert_eq!(sb["mode"], "pipeline");
    assert_eq!(
        sa["digest"], sb["digest"],
        "{scenario} {extra:?}: digests differ"
    );
    for f in [
        "ticks.csv",
        "agents.csv",
        "estimates.csv",
        "targets.csv",
        "scenario.toml",
    ] {
        let (x, y) = (
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
        );
        assert!(x == y, "{scenario}: {f} differs between the modes");
    }
    assert_eq!(sb["pipeline"]["restarts"]["plant"], 0);
}

#[test]
fn case1_pipeline_equals_in_process() {
    same_run("case1_l2_near_qn.toml", &[]);
}

#[test]
fn case1_with_stages_running_ahead_equals_in_process() {
    // A window of 16 ticks: the stages run ahead of what the supervisor has collected.
    same_run_with("case1_l2_near_qn.toml", &[], &["--window", "16"]);
    same_run_with(
        "soak_small.toml",
        &["--set", "steps=600"],
        &["--window", "5"],
    );
}

#[test]
fn cw77_perfect_pipeline_equals_in_process() {
    same_run("cw77_perfect.toml", &["--set", "steps=5"]);
}

#[test]
fn cw77_imperfect_pipeline_equals_in_process() {
    same_run("cw77_imperfect.toml", &["--set", "steps=5"]);
}

#[test]
fn cw77_with_the_labeled_filter_pipeline_equals_in_process() {
    // Through the births at tick 10: the tracks they start travel in the snapshot.
    same_run("cw77_imperfect_lmb.toml", &["--set", "steps=12"]);
}

#[test]
fn cw77_with_the_safety_filter_pipeline_equals_in_process() {
    // The filter changes controls from tick 0 (the closest pair is 0.508 m at tick 1).
    same_run("cw77_safe.toml", &["--set", "steps=5"]);
    // On estimates: the labeled filter's tracks, with the births at tick 10.
    same_run("cw77_imperfect_safe.toml", &["--set", "steps=12"]);
}
