//! Buffers sized from the scenario: a 400-agent imperfect-information run (over the old fixed
//! snapshot cap) and a few ticks of the 1,000-agent scale scenario give the in-process digest as a
//! pipeline, and a scenario whose buffers cannot
//! fit fails before any stage starts, naming the buffer and the size it needs.

use rfs_tests::{PipelineRun, config, run_files, run_in_process, run_pipeline};

const SCENARIO: &str = "cw77_imperfect.toml";

#[test]
fn four_hundred_agents_under_imperfect_information_give_the_in_process_digest() {
    let tmp = tempfile::tempdir().unwrap();
    let set = ["--set", "initial.random.count=400", "--set", "steps=2"];
    let reference = run_in_process(&config(SCENARIO), &tmp.path().join("ref"), &set);
    let s = run_pipeline(&config(SCENARIO), &tmp.path().join("run"), &set);
    assert_eq!(s["digest"], reference["digest"]);
}

#[test]
fn an_over_capacity_scenario_fails_before_any_stage_starts() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    // A whole-horizon plan keeps its dense-Hessian gains: for 3000 components, terabytes of
    // snapshot (a receding plan keeps only its controls).
    let run = PipelineRun::spawn(
        &config(SCENARIO),
        &out,
        &[
            "--set",
            "initial.random.count=3000",
            "--set",
            "controller.hessian=dense",
            "--set",
            "controller.mode=whole",
        ],
    );
    let id = run.id.clone();
    let o = run.wait();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains("the snapshot buffer would need"), "{err}");
    assert!(err.contains("TB"), "the size is named: {err}");
    // Nothing started: no stage was ever spawned, so no restart and no shared memory.
    assert!(!err.contains("restart"), "{err}");
    assert!(run_files(&id).is_empty());
    assert!(!out.exists());
}

#[test]
fn a_thousand_agents_under_imperfect_information_give_the_in_process_digest() {
    // The scale scenario (GM-PHD, births and deaths, clutter) for a few ticks through the pipeline.
    let tmp = tempfile::tempdir().unwrap();
    let set = ["--set", "steps=3"];
    let scenario = config("cw1000_imperfect.toml");
    let reference = run_in_process(&scenario, &tmp.path().join("ref"), &set);
    let s = run_pipeline(&scenario, &tmp.path().join("run"), &set);
    assert_eq!(s["digest"], reference["digest"]);
    assert_eq!(s["final"]["agents"], reference["final"]["agents"]);
    assert!(
        s["final"]["agents"].as_u64().unwrap() > 900,
        "{}",
        s["final"]
    );
}
