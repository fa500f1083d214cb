use rfs::scenario::Scenario;
use rfs::stages::build::*;

const CASE: &str = r#"
dt = 0.008
steps = 5
[model]
kind = "double_integrator"
[initial]
components = [ { mean = [3.0, 3.0, 2.0, 2.0] } ]
[desired]
cov = 0.25
points = [[1.0, 1.0]]
[distance]
kind = "l2q"
[controller]
kind = "qn_mpc"
r = 8e-7
"#;

fn controller_error(set: &[&str]) -> String {
    let o: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    let s = Scenario::parse("t.toml", CASE, &o, None).unwrap();
    controller(&s).expect_err("refused").to_string()
}

#[test]
fn options_of_the_other_controller_are_errors_naming_the_key() {
    for k in [
        "mode=\"whole\"",
        "mu0=1",
        "mu_min=1",
        "delta0=2",
        "c1=0.1",
        "hessian=\"dense\"",
    ] {
        let m = controller_error(&[&format!("controller.{k}")]);
        let key = k.split_once('=').unwrap().0;
        assert_eq!(
            m,
            format!("t.toml: controller.{key}: is an iLQR option; this controller is qn_mpc")
        );
    }
    let m = controller_error(&["controller.kind=ilqr", "controller.memory=5"]);
    assert_eq!(
        m,
        "t.toml: controller.memory: is a qn_mpc option; this controller is ilqr"
    );
    let m = controller_error(&["controller.kind=ilqr", "controller.mode=receding"]);
    assert_eq!(
        m,
        "t.toml: controller.horizon: receding iLQR needs a horizon"
    );
    // Ranges are checked as the scenario loads (scenario::checks).
    let m = Scenario::parse("t.toml", CASE, &["controller.horizon=0".into()], None)
        .unwrap_err()
        .to_string();
    assert_eq!(m, "t.toml: controller.horizon: must be at least 1");
}
