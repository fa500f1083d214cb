use rfs::error::Result;
use rfs::scenario::*;

const CASE: &str = r#"
dt = 0.008
steps = 50
[model]
kind = "double_integrator"
[initial]
cov = 0.25
components = [ { mean = [3.0, 3.0, 2.0, 2.0] }, { mean = [-3.0, 3.0, -2.0, 2.0] } ]
[desired]
cov = 0.25
points = [[1.0, 1.0], [-1.0, 1.0]]
[distance]
kind = "l2q"
self_weight = 600.0
alpha = 1.0
[controller]
kind = "qn_mpc"
r = 8e-7
"#;

fn parse(extra: &[&str]) -> Result<Scenario> {
    let o: Vec<String> = extra.iter().map(|s| s.to_string()).collect();
    Scenario::parse("t.toml", CASE, &o, Some("t".into()))
}

#[test]
fn parses_and_builds() {
    let s = parse(&[]).unwrap();
    assert_eq!(s.initial.len(), 2);
    assert_eq!(s.targets.len(), 2);
    assert_eq!(s.model.nx(), 4);
    assert_eq!(s.name, "t");
    let d = s.desired().unwrap().mixture_at(0.0);
    assert_eq!(d.dim(), 2);
}

#[test]
fn errors_name_file_key_and_problem() {
    let msg = |o: &[&str]| parse(o).unwrap_err().to_string();
    let m = msg(&["controller.bogus=1"]);
    assert!(
        m.starts_with("t.toml: controller") && m.contains("bogus"),
        "{m}"
    );
    let m = msg(&["initial.components.0.mean=[1.0, 2.0]"]);
    assert!(
        m.contains("initial.components[0].mean") && m.contains("4 states"),
        "{m}"
    );
    let m = msg(&[
        "initial.cov=[[1.0, 2.0, 0.0, 0.0], [2.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]",
    ]);
    assert!(
        m.contains("initial.components[0]") && m.contains("positive definite"),
        "{m}"
    );
    let m = msg(&["dt=-1"]);
    assert!(m.contains("t.toml: dt"), "{m}");
    let m = msg(&["model.kind=warp_drive"]);
    assert!(m.contains("model"), "{m}");
    let m = msg(&["desired.points.1=[1.0]"]);
    assert!(m.contains("desired.points[1]"), "{m}");
    let e = Scenario::parse("bad.toml", "dt = [", &[], None)
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("bad.toml: line 1"), "{e}");
}

#[test]
fn unknown_kinds_and_modes_are_parse_errors_naming_the_key_and_the_choices() {
    for (set, key, choices) in [
        ("distance.kind=l3", "distance.kind", "`l2`, `l2q`, `cs`"),
        (
            "controller.kind=lqr",
            "controller.kind",
            "`qn_mpc` or `ilqr`",
        ),
        (
            "controller.mode=half",
            "controller.mode",
            "`whole` or `receding`",
        ),
        (
            "controller.warm_start=hot",
            "controller.warm_start",
            "`zero` or `shift`",
        ),
        (
            "controller.hessian=full",
            "controller.hessian",
            "`dense` or `blocks`",
        ),
        (
            "controller.init=random",
            "controller.init",
            "`zero` or `assignment`",
        ),
        (
            "desired.pattern=circle",
            "desired.pattern",
            "`star77`, `star`, `grid`, `ring`, `shell`",
        ),
        ("filter.kind=ekf", "filter.kind", "`perfect`, `phd`, `lmb`"),
    ] {
        let m = parse(&[set]).unwrap_err().to_string();
        let value = set.split_once('=').unwrap().1;
        assert!(m.starts_with(&format!("t.toml: {key}: ")), "{m}");
        assert!(
            m.contains(&format!("unknown variant `{value}`")) && m.contains(choices),
            "{m}"
        );
    }
    // Removed keys are unknown fields.
    let m = parse(&["controller.propagate_covariance=true"])
        .unwrap_err()
        .to_string();
    assert!(
        m.starts_with("t.toml: controller.propagate_covariance: unknown field"),
        "{m}"
    );
}

#[test]
fn rotation_is_counter_clockwise_and_not_accumulated() {
    let s = parse(&["desired.rotation_rate=1.0"]).unwrap();
    let p = s.desired().unwrap().points_at(std::f64::consts::FRAC_PI_2);
    assert!(
        (p[0][0] + 1.0).abs() < 1e-12 && (p[0][1] - 1.0).abs() < 1e-12,
        "{p:?}"
    );
}

mod checks;
mod overrides;
mod patterns;
