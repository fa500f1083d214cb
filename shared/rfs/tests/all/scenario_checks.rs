//! Scenario checks: `[model] kind = "linear"` input errors, and the plant's schedule (births after the
//! last step, deaths of agents that do not exist, more deaths than agents alive) as errors naming
//! the file and the key.

use crate::support::{config, load as try_load};

/// The error of loading `name` with `set`, which must start with `file: key: ` and contain `needle`.
fn fails(name: &str, set: &[&str], key: &str, needle: &str) {
    let e = match try_load(name, set) {
        Ok(_) => panic!("{set:?} should fail"),
        Err(e) => e.to_string(),
    };
    let head = format!("{}: {key}: ", config(name).display());
    assert!(
        e.starts_with(&head),
        "{set:?}: expected `{head}...`, got:\n{e}"
    );
    assert!(e.contains(needle), "{set:?}: expected `{needle}` in:\n{e}");
}

const CV_F: &str = "model.transition=[[1.0, 1.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 1.0], [0.0, 0.0, 0.0, 1.0]]";

fn linear(extra: &[&'static str]) -> Vec<&'static str> {
    let mut v = vec!["model.kind=linear", CV_F, "model.positions=[0, 2]"];
    v.extend_from_slice(extra);
    v
}

#[test]
fn linear_model_bad_input_names_the_key() {
    let vo = "vo_lgcv.toml";
    assert!(try_load(vo, &linear(&[])).is_ok());
    fails(
        vo,
        &linear(&[
            "model.transition=[[1.0, 1.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 1.0]]",
        ]),
        "model.transition",
        "row 2 has 3 entries, expected 4",
    );
    fails(
        vo,
        &linear(&[
            "model.transition=[[1.0, 1.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 1.0]]",
        ]),
        "model.transition",
        "row 0 has 4 entries, expected 3",
    );
    fails(
        vo,
        &linear(&["model.transition=[]"]),
        "model.transition",
        "is empty",
    );
    fails(
        vo,
        &linear(&[
            "model.transition=[[1.0, 1.0, 0.0, 0.0], [0.0, nan, 0.0, 0.0], [0.0, 0.0, 1.0, 1.0], [0.0, 0.0, 0.0, 1.0]]",
        ]),
        "model.transition",
        "row 1, entry 1 is NaN",
    );
    fails(
        vo,
        &linear(&["model.transition.3=[0.0, 0.0, 0.0, inf]"]),
        "model.transition",
        "row 3, entry 3 is inf",
    );
    fails(
        vo,
        &linear(&["model.positions=[0, 4]"]),
        "model.positions",
        "index 4 is out of range: the transition has 4 states (indices 0..=3)",
    );
    fails(
        vo,
        &linear(&["model.positions=[2, 2]"]),
        "model.positions",
        "index 2 is listed twice",
    );
    fails(
        vo,
        &linear(&["model.positions=[]"]),
        "model.positions",
        "is empty",
    );
    fails(
        vo,
        &linear(&["model.control=[[0.5, 0.0], [1.0, 0.0], [0.0, 0.5]]"]),
        "model.control",
        "has 3 rows, expected 4",
    );
    fails(
        vo,
        &linear(&["model.control=[[0.5, 0.0], [1.0], [0.0, 0.5], [0.0, 1.0]]"]),
        "model.control",
        "row 1 has 1 entries, expected 2",
    );
    fails(
        vo,
        &linear(&["model.control=[[0.5, 0.0], [1.0, 0.0], [0.0, nan], [0.0, 1.0]]"]),
        "model.control",
        "row 2, entry 1 is NaN",
    );
    fails(
        vo,
        &linear(&["model.control=[[], [], [], []]"]),
        "model.control",
        "no columns",
    );
    // Serde-level problems name the key inside the model table (the table for a missing one).
    fails(
        vo,
        &["model.kind=linear", CV_F],
        "model",
        "missing field `positions`",
    );
    fails(
        vo,
        &linear(&["model.velocities=[1, 3]"]),
        "model.velocities",
        "unknown field `velocities`",
    );
    fails(
        vo,
        &linear(&["model.positions=[0, -1]"]),
        "model.positions[1]",
        "invalid value",
    );
    // Dimension limits: at most 6 states, 1..=3 measured entries.
    let f7 = format!(
        "model.transition=[{}]",
        (0..7)
            .map(|i| format!(
                "[{}]",
                (0..7)
                    .map(|j| if i == j { "1.0" } else { "0.0" })
                    .collect::<Vec<_>>()
                    .join(", ")
            ))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let f7: &'static str = Box::leak(f7.into_boxed_str());
    fails(
        vo,
        &["model.kind=linear", f7, "model.positions=[0, 1]"],
        "model.transition",
        "has 7 rows: at most 6 states",
    );
    fails(
        vo,
        &linear(&["model.positions=[0, 1, 2, 3]"]),
        "model.positions",
        "at most 3 measured axes",
    );
}

#[test]
fn linear_model_in_closed_loop_needs_a_control_and_planar_patterns_two_axes() {
    // Case 1's double integrator [x, y, vx, vy] over dt = 0.008 s written as a linear model.
    let di_f = "model.transition=[[1.0, 0.0, 0.008, 0.0], [0.0, 1.0, 0.0, 0.008], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]";
    let di_b = "model.control=[[3.2e-5, 0.0], [0.0, 3.2e-5], [0.008, 0.0], [0.0, 0.008]]";
    let c1 = "case1_l2q_qn.toml";
    let with_b = try_load(
        c1,
        &["model.kind=linear", di_f, di_b, "model.positions=[0, 1]"],
    )
    .unwrap();
    with_b.require_control().unwrap();
    let di = try_load(c1, &[]).unwrap();
    assert!((&with_b.model.a - &di.model.a).amax() < 1e-15);
    assert!((&with_b.model.b - &di.model.b).amax() < 1e-15);
    let no_b = try_load(c1, &["model.kind=linear", di_f, "model.positions=[0, 1]"]).unwrap();
    let e = no_b.require_control().unwrap_err().to_string();
    assert!(
        e.contains("case1_l2q_qn.toml: model.control: the model has no control input"),
        "{e}"
    );
    // A pattern in the plane needs two position axes (one measured entry: an error, not a panic).
    fails(
        "cw77_perfect.toml",
        &[
            "model={ kind = \"linear\", transition = [[1.0, 30.0], [0.0, 1.0]], positions = [0] }",
            "initial.random.drift_free=false",
        ],
        "desired.pattern",
        "needs 2 or 3 position axes",
    );
    // The drift-free velocity is a Clohessy-Wiltshire condition.
    fails(
        "cw77_perfect.toml",
        &[
            "model={ kind = \"double_integrator\" }",
            "initial.random.planar=false",
        ],
        "initial.random.drift_free",
        "Clohessy-Wiltshire",
    );
}

#[test]
fn a_birth_after_the_last_step_is_an_error() {
    fails(
        "vo_lgcv.toml",
        &["plant.births.11.k=100"],
        "plant.births[11].k",
        "tick 100 is after the last step (99): the birth would never happen",
    );
    fails(
        "vo_lgcv.toml",
        &["plant.deaths.0.k=120"],
        "plant.deaths[0].k",
        "tick 120 is after the last step (99)",
    );
    // At the last step itself: it happens (the run records steps + 1 states).
    let s = try_load("vo_lgcv.toml", &["plant.births.11.k=99"]).unwrap();
    let (_, truth) = rfs::run::tracking::simulate_scans(&s).unwrap();
    assert_eq!(truth[99].x.len(), 10);
    assert_eq!(truth[98].x.len(), 9);
    // `--set steps` shortens a run: what is scheduled after its last step is dropped, not an error.
    let short = try_load("vo_lgcv.toml", &["steps=50"]).unwrap();
    let p = short.spec.plant.as_ref().unwrap();
    assert_eq!(p.births.len(), 8, "the births at 59 and 79 are dropped");
    assert!(p.deaths.is_empty(), "the deaths at 70 are dropped");
    let (_, truth) = rfs::run::tracking::simulate_scans(&short).unwrap();
    assert_eq!(truth.len(), 51);
    assert_eq!(truth[50].x.len(), 8);
    // The shipped closed-loop scenario shortened the way the tests shorten it.
    assert!(try_load("cw77_imperfect.toml", &["steps=5"]).is_ok());
    fails(
        "cw77_imperfect.toml",
        &["plant.births.0.k=81"],
        "plant.births[0].k",
        "after the last step (80)",
    );
}

#[test]
fn a_death_of_an_agent_that_does_not_exist_is_an_error() {
    let vo = "vo_lgcv.toml";
    fails(
        vo,
        &["plant.deaths.0.ids=[0, 12]"],
        "plant.deaths[0].ids",
        "agent 12 does not exist at tick 70: the agents by then are ids 0..=9",
    );
    // Born at the same tick (deaths come first): not yet there.
    fails(
        vo,
        &["plant.deaths=[{ k = 79, ids = [10] }]"],
        "plant.deaths[0].ids",
        "agent 10 does not exist at tick 79",
    );
    fails(
        vo,
        &["plant.deaths=[{ k = 70, ids = [0, 2] }, { k = 80, ids = [2] }]"],
        "plant.deaths[1].ids",
        "agent 2 does not exist at tick 80: it died at tick 70 (plant.deaths[0])",
    );
    fails(
        vo,
        &["plant.deaths.0.ids=[0, 0]"],
        "plant.deaths[0].ids",
        "agent 0 is listed twice",
    );
    fails(
        vo,
        &["plant.deaths=[{ k = 3 }]"],
        "plant.deaths[0]",
        "names no agent",
    );
    // Listed ids that earlier random deaths may have taken: more than are alive is known at load...
    fails(
        vo,
        &["plant.deaths=[{ k = 5, count = 2 }, { k = 6, ids = [0, 1] }]"],
        "plant.deaths[1].ids",
        "lists 2 agents, but only 1 are alive at tick 6",
    );
    // ...whether a listed id survived them is known when the plant gets there: an error naming the
    // death, never skipped. Across seeds, the random death takes agent 0 about a third of the time.
    let (mut failed, mut ran) = (0, 0);
    for seed in 0..30 {
        let seed = format!("seed={seed}");
        let s = try_load(
            vo,
            &[
                &seed,
                "plant.deaths=[{ k = 5, count = 1 }, { k = 6, ids = [0] }]",
            ],
        )
        .unwrap();
        match rfs::run::tracking::simulate_scans(&s) {
            Ok((_, truth)) => {
                ran += 1;
                assert_eq!(truth[6].x.len(), 1);
                assert!(!truth[6].id.as_ref().unwrap().contains(&0));
            }
            Err(e) => {
                failed += 1;
                let e = e.to_string();
                assert!(
                    e.starts_with("plant.deaths[1]: at tick 6, ids [0] and 0 more cannot die"),
                    "{e}"
                );
            }
        }
    }
    assert!(failed > 0 && ran > 0, "failed {failed}, ran {ran}");
}

#[test]
fn more_deaths_than_agents_alive_is_an_error() {
    let vo = "vo_lgcv.toml";
    // At tick 70 ten are alive; two are listed, so at most eight more can die.
    fails(
        vo,
        &["plant.deaths.0.count=9"],
        "plant.deaths[0].count",
        "9 agents cannot die at tick 70: 8 are alive then besides the listed ids",
    );
    let s = try_load(vo, &["plant.deaths.0.count=8"]).unwrap();
    let (_, truth) = rfs::run::tracking::simulate_scans(&s).unwrap();
    assert_eq!(truth[70].x.len(), 0);
    assert_eq!(truth[79].x.len(), 2);
    fails(
        vo,
        &["plant.deaths=[{ k = 0, count = 4 }]"],
        "plant.deaths[0].count",
        "4 agents cannot die at tick 0: 0 are alive then",
    );
}

/// `Scenario::is_perfect_information` (what the pipeline, the stages and the bridge ask) says what
/// the estimator built for the scenario is, for every shipped scenario and each filter kind.
#[test]
fn the_information_mode_is_the_estimator_s() {
    let dir = config("x").parent().unwrap().to_path_buf();
    let mut seen = [0usize; 2];
    for e in std::fs::read_dir(&dir).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().into_owned();
        if !name.ends_with(".toml") {
            continue;
        }
        for set in [&[][..], &["filter.kind=perfect"], &["filter.kind=lmb"]] {
            let Ok(s) = try_load(&name, set) else {
                continue; // e.g. no [filter] to set the kind of
            };
            let Ok(est) = rfs::stages::build::estimator(&s) else {
                continue; // a tracking-only scenario has no initial swarm for the estimator
            };
            assert_eq!(
                s.is_perfect_information(),
                est.is_perfect(),
                "{name} {set:?}"
            );
            seen[usize::from(est.is_perfect())] += 1;
        }
    }
    assert!(seen[0] > 5 && seen[1] > 5, "{seen:?}");
}
