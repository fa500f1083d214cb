//! Control at scale: 1,000 spacecraft form the rotating star (`config/cw1000_perfect.toml`:
//! normalised log term, an iteration budget of two iLQR steps per tick, the exact sparse
//! assignment in the warm start and the metrics). About 15 s in release on two cores.

use rfs_tests::{config, run_in_process};

#[test]
fn a_thousand_agents_form_the_star() {
    let dir = tempfile::tempdir().unwrap();
    let s = run_in_process(&config("cw1000_perfect.toml"), &dir.path().join("run"), &[]);
    let f = &s["final"];
    assert_eq!(f["agents"], 1000);
    let covered = f["targets_covered"].as_u64().unwrap();
    let err = f["assignment_error_mean"].as_f64().unwrap();
    assert!(covered >= 990, "targets covered {covered} of 1000");
    assert!(err <= 0.1, "mean assignment error {err} m");
}
