use rfs::scenario::checks::*;
use rfs::scenario::{ControllerSection, FilterSection};

#[test]
fn numbers_print_at_a_sensible_precision() {
    assert_eq!(num(1e300), "1e300");
    assert_eq!(num(-1e200), "-1e200");
    assert_eq!(num(0.008), "0.008");
    assert_eq!(num(5.0), "5");
    assert_eq!(num(1e-7), "1e-7");
    assert_eq!(num(f64::NAN), "NaN");
}

#[test]
fn names_are_non_empty_printable_and_without_slashes() {
    assert!(check_name("cw77_imperfect").is_ok());
    assert!(check_name("my run 2").is_ok());
    for (bad, says) in [
        ("", "is empty"),
        ("  ", "is empty"),
        ("a/b", "'/'"),
        ("a\0b", "U+0000"),
        ("a\nb", "U+000A"),
    ] {
        let (key, p) = check_name(bad).unwrap_err();
        assert_eq!(key, "name");
        assert!(p.contains(says), "{bad:?}: {p}");
    }
}

#[test]
fn each_controller_value_is_reported_at_its_own_key() {
    let base: ControllerSection = toml::from_str("kind = \"ilqr\"\nr = 1.0").unwrap();
    for (set, key) in [
        ("tol_rel = -1.0", "controller.tol_rel"),
        ("tol_grad = nan", "controller.tol_grad"),
        ("mu0 = nan", "controller.mu0"),
        ("c1 = 5.0", "controller.c1"),
        ("delta0 = 0.5", "controller.delta0"),
        ("mu_min = 0.0", "controller.mu_min"),
        ("memory = 0", "controller.memory"),
        ("max_iter = 0", "controller.max_iter"),
    ] {
        let c: ControllerSection =
            toml::from_str(&format!("kind = \"ilqr\"\nr = 1.0\n{set}")).unwrap();
        assert_eq!(check_controller(&c).unwrap_err().0, key, "{set}");
    }
    assert!(check_controller(&base).is_ok());
}

#[test]
fn filter_values_out_of_range_name_their_key() {
    for (set, key) in [
        ("prune_threshold = 5.0", "filter.prune_threshold"),
        ("prune_threshold = 1.0", "filter.prune_threshold"),
        ("ospa_order = 0.0", "filter.ospa_order"),
        ("ospa_cutoff = 0.0", "filter.ospa_cutoff"),
        ("p_survive = 1.5", "filter.p_survive"),
        ("gate = -1.0", "filter.gate"),
        ("max_components = 0", "filter.max_components"),
        ("existence_prune = 1.0", "filter.existence_prune"),
        ("track_components = 0", "filter.track_components"),
        ("gibbs_sweeps = 0", "filter.gibbs_sweeps"),
    ] {
        let f: FilterSection = toml::from_str(&format!("kind = \"phd\"\n{set}")).unwrap();
        assert_eq!(check_filter(&f).unwrap_err().0, key, "{set}");
    }
    let ok: FilterSection = toml::from_str("kind = \"phd\"\nprune_threshold = 1e-5").unwrap();
    assert!(check_filter(&ok).is_ok());
    let f: FilterSection = toml::from_str("kind = \"phd\"\nhypotheses = 50").unwrap();
    let (key, p) = check_filter(&f).unwrap_err();
    assert_eq!(key, "filter.hypotheses");
    assert!(p.contains("kind = \"lmb\""), "{p}");
    let f: FilterSection = toml::from_str("kind = \"lmb\"\nhypotheses = 50").unwrap();
    assert!(check_filter(&f).is_ok());
}

#[test]
fn a_bad_value_inside_model_names_the_key_inside_model() {
    let m: toml::Value =
        toml::from_str("kind = \"linear\"\ntransition = [[1.0]]\npositions = [0, -1]").unwrap();
    let (key, p) = model_key_error(&m).unwrap();
    assert_eq!(key, "model.positions[1]");
    assert!(p.contains("-1"), "{p}");
}
