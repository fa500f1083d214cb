//! `distance.normalise_log`: the log term divided by the desired mixture's total weight. With it,
//! alpha means the same at any swarm size; without it (the default) the paper's numbers hold.

use crate::support::{config, load};
use rfs::scenario::Scenario;
use rfs::stages::build;

/// The first tick's controls and distance of `cw77_perfect` with the given overrides.
fn first_step(set: &[&str]) -> (Vec<f64>, f64) {
    let mut set = set.to_vec();
    set.push("steps=2");
    let s = load("cw77_perfect.toml", &set).unwrap();
    let mut st = build::stages(&s).unwrap();
    let truth = st.plant.agents().to_vec();
    let est = st.estimator.step(0, &truth, &[], &[]).unwrap();
    let c = st.controller.step(0, &est.mixture).unwrap();
    (c.controls, c.distance)
}

#[test]
fn normalised_alpha_equals_alpha_over_the_desired_weight() {
    // 77 desired components of weight 1: normalising divides alpha by 77.
    let s = Scenario::load(&config("cw77_perfect.toml"), &[]).unwrap();
    let alpha = s.spec.distance.as_ref().unwrap().alpha;
    let (u_norm, d_norm) = first_step(&["distance.normalise_log=true"]);
    let (u_div, d_div) = first_step(&[&format!("distance.alpha={}", alpha / 77.0)]);
    assert_eq!(d_norm.to_bits(), d_div.to_bits());
    assert_eq!(u_norm.len(), u_div.len());
    for (a, b) in u_norm.iter().zip(&u_div) {
        assert_eq!(a.to_bits(), b.to_bits());
    }
    // And it is a different cost from the paper's.
    let (_, d_paper) = first_step(&[]);
    assert_ne!(d_paper.to_bits(), d_norm.to_bits());
}

#[test]
fn normalise_log_with_a_zero_weight_desired_mixture_is_an_error_naming_the_key() {
    let set = vec![
        "distance.normalise_log=true".to_string(),
        "desired.weight=0.0".to_string(),
    ];
    let err = match Scenario::load(&config("cw77_perfect.toml"), &set) {
        Err(e) => e.to_string(),
        Ok(s) => build::stages(&s).err().expect("refused").to_string(),
    };
    assert!(
        err.contains("desired.weight") || err.contains("distance.normalise_log"),
        "{err}"
    );
}
