use rfs::scenario::overrides::*;
use toml::Table;

#[test]
fn parses_values_and_sets_nested_keys() {
    let mut t: Table = "a = 1\n[b]\nc = [1, 2]\n[[d]]\ne = 1\n".parse().unwrap();
    for s in ["a=2", "b.c=[3]", "x.y.z=\"s\"", "d.0.e=5", "b.kind=ilqr"] {
        let (k, v) = parse_assignment(s).unwrap();
        apply(&mut t, &k, v).unwrap();
    }
    assert_eq!(t["a"].as_integer(), Some(2));
    assert_eq!(t["b"]["c"].as_array().unwrap().len(), 1);
    assert_eq!(t["x"]["y"]["z"].as_str(), Some("s"));
    assert_eq!(t["d"][0]["e"].as_integer(), Some(5));
    assert_eq!(t["b"]["kind"].as_str(), Some("ilqr"));
    assert!(parse_assignment("novalue").is_err());
    let (k, v) = parse_assignment("a.q=1").unwrap();
    assert!(apply(&mut t, &k, v).unwrap_err().contains("not a table"));
    let (k, v) = parse_assignment("d.7.e=1").unwrap();
    assert!(apply(&mut t, &k, v).is_err());
    // A number out of range is an error, not a string.
    let e = parse_assignment("steps=99999999999999999999").unwrap_err();
    assert!(
        e.contains("out of range") && e.contains("9223372036854775807"),
        "{e}"
    );
    assert!(parse_assignment("a=[1, 2").is_err());
    assert_eq!(
        parse_assignment("kind=qn_mpc").unwrap().1.as_str(),
        Some("qn_mpc")
    );
    // An index into a list the scenario does not have.
    let (k, v) = parse_assignment("plant.births.0.k=1").unwrap();
    let e = apply(&mut t, &k, v).unwrap_err();
    assert!(
        e.contains("no `plant.births`") && e.contains("element 0"),
        "{e}"
    );
}
