//! The buffer bounds of `rfs::stages::Capacity` hold on real runs: every scan, estimated mixture
//! and stage snapshot of a closed loop fits the bound computed before the loop starts.

use crate::support::{config, load};
use rfs::scenario::Scenario;
use rfs::stages::build;
use rfs::stages::{Capacity, snapshot};

fn check_bounds(file: &str, set: &[&str]) {
    let s = load(file, set).unwrap();
    let cap = Capacity::of(&s).unwrap();
    let mut st = build::stages(&s).unwrap();
    let (mut scans, mut comps, mut snap) = (0usize, 0usize, 0usize);
    for k in 0..=s.spec.steps as u64 {
        snap = snap.max(snapshot::encode_plant(&st.plant.snapshot()).len());
        let out = st.tick(k).unwrap();
        assert!(
            out.truth.len() <= cap.agents,
            "{file}: {} agents",
            out.truth.len()
        );
        scans = scans.max(out.scan.len());
        comps = comps.max(out.estimate.mixture.len());
        snap = snap
            .max(snapshot::encode_estimator(&st.estimator.snapshot()).len())
            .max(snapshot::encode_controller(&st.controller.snapshot()).len());
    }
    assert!(scans <= cap.measurements, "{file}: scan {scans} > {cap:?}");
    assert!(comps <= cap.components, "{file}: mixture {comps} > {cap:?}");
    assert!(
        snap <= cap.snapshot_bytes,
        "{file}: snapshot {snap} > {cap:?}"
    );
    // The bounds are bounds, not guesses far off: within 50x of what the run used.
    assert!(
        cap.snapshot_bytes < 50 * snap.max(1),
        "{file}: {snap} vs {cap:?}"
    );
}

#[test]
fn imperfect_information_fits_its_bounds() {
    check_bounds("cw77_imperfect.toml", &["steps=6"]);
}

#[test]
fn perfect_information_and_whole_horizon_ilqr_fit_their_bounds() {
    check_bounds("cw77_perfect.toml", &["steps=4"]);
    check_bounds("case1_l2q_ilqr.toml", &["steps=5"]);
    check_bounds("case2_qn.toml", &["steps=5"]);
}

#[test]
fn births_count_towards_the_agents() {
    let s = Scenario::load(&config("cw77_imperfect.toml"), &[]).unwrap();
    let births: usize = s
        .spec
        .plant
        .as_ref()
        .map_or(0, |p| p.births.iter().map(|b| b.count).sum());
    let cap = Capacity::of(&s).unwrap();
    assert_eq!(cap.agents, 77 + births);
    assert!(cap.measurements >= cap.agents);
}
