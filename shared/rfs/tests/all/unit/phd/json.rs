use rfs::phd::json::*;

#[test]
fn parses_values_and_rejects_garbage() {
    let v =
        parse_line(r#" {"k": 3, "z": [[1.5, -2e3], []], "s": "a\"b\u0041", "n": null} "#).unwrap();
    assert_eq!(v.field("k").unwrap().as_index("k").unwrap(), 3);
    assert_eq!(
        v.field("z").unwrap().as_vectors("z").unwrap(),
        vec![vec![1.5, -2000.0], vec![]]
    );
    assert_eq!(v.get("s"), Some(&Json::Str("a\"bA".into())));
    for bad in [
        "{\"a\": NaN}",
        "{\"a\": 1",
        "[1,]",
        "{\"a\": 1e999}",
        "{} x",
        "{\"a\": -}",
        "01x",
    ] {
        assert!(parse_line(bad).is_err(), "{bad}");
    }
    assert!(v.check_keys(&["k", "z", "s", "n"]).is_ok());
    let e = v.check_keys(&["k", "z", "s"]).unwrap_err();
    assert!(e.0.contains("unknown key \"n\""), "{e}");
    let d = parse_line(r#"{"k": 1, "k": 2}"#).unwrap();
    assert!(
        d.check_keys(&["k"])
            .unwrap_err()
            .0
            .contains("duplicate key \"k\"")
    );
    assert_eq!(
        parse_line("[[[1, 2], [3, 4]]]")
            .unwrap()
            .as_matrices("P")
            .unwrap(),
        vec![vec![vec![1.0, 2.0], vec![3.0, 4.0]]]
    );
    // Correctly rounded: the shortest representation reads back exactly.
    let x = 0.1f64 + 0.2;
    let s = format!("[{}]", serde_json::to_string(&x).unwrap());
    assert_eq!(parse_line(&s).unwrap(), Json::Arr(vec![Json::Num(x)]));
}
