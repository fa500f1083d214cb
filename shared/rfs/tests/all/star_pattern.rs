//! `desired.pattern = "star"` with `pattern_count`: N points, and clear errors naming the key.

use rfs::scenario::Scenario;

fn load(set: &[&str]) -> Result<Scenario, String> {
    crate::support::load("cw1000_perfect.toml", set).map_err(|e| e.to_string())
}

#[test]
fn the_scale_scenario_has_as_many_targets_as_agents() {
    let s = load(&[]).unwrap();
    assert_eq!(s.desired().unwrap().points.len(), 1000);
}

#[test]
fn bad_pattern_counts_name_the_key() {
    for (set, want) in [
        (vec!["desired.pattern_count=0"], "at least 1"),
        (vec!["desired.pattern_count=1001"], "at most 1000 agents"),
        (
            vec!["desired.pattern=\"star77\"", "desired.pattern_count=77"],
            "\"star77\" has a fixed number of points",
        ),
    ] {
        let e = load(&set).expect_err("refused");
        assert!(
            e.contains("desired.pattern_count") && e.contains(want),
            "{set:?}: {e}"
        );
    }
}
