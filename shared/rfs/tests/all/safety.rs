//! The safety filter's guarantee, checked by brute force: every pair at least `d` apart at every
//! one of 64 exact sub-steps of the step after the filter, on random dense problems; the cases
//! with no feasible control brake and say so.

use rfs::Mixture;
use rfs::dynamics::{LinearModel, clohessy_wiltshire, double_integrator};
use rfs::safety::SafetyFilter;

struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The closest distance of any pair over the step, from the exact positions at `m` sub-steps.
fn brute_min(fine: &LinearModel, m: usize, xs: &[Vec<f64>], u: &[f64]) -> f64 {
    let nu = fine.nu();
    let pidx = &fine.position_indices;
    let mut states = xs.to_vec();
    let mut best = f64::INFINITY;
    for s in 0..=m {
        for i in 0..states.len() {
            for j in i + 1..states.len() {
                let r: f64 = pidx
                    .iter()
                    .map(|&p| (states[i][p] - states[j][p]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                best = best.min(r);
            }
        }
        if s < m {
            for (i, x) in states.iter_mut().enumerate() {
                *x = fine.step(x, &u[i * nu..(i + 1) * nu]);
            }
        }
    }
    best
}

/// `n` agents at least `spacing` apart in a `side` box, velocities up to `vmax`, planned controls
/// up to `umax` towards the box's centre (they converge).
fn problem(
    r: &mut Lcg,
    model: &LinearModel,
    n: usize,
    side: f64,
    spacing: f64,
    vmax: f64,
    umax: f64,
) -> (Mixture, Vec<Vec<f64>>, Vec<f64>) {
    let nx = model.nx();
    let pidx = model.position_indices.clone();
    let vidx = model.velocity_indices.clone();
    let mut xs: Vec<Vec<f64>> = Vec::new();
    while xs.len() < n {
        let mut x = vec![0.0; nx];
        for (a, &p) in pidx.iter().enumerate() {
            x[p] = if a < 2 { side * (r.next() - 0.5) } else { 0.0 };
            if let Some(&v) = vidx.get(a)
                && a < 2
            {
                x[v] = vmax * (2.0 * r.next() - 1.0);
            }
        }
        let ok = xs.iter().all(|y| {
            pidx.iter()
                .map(|&p| (x[p] - y[p]).powi(2))
                .sum::<f64>()
                .sqrt()
                >= spacing
        });
        if ok {
            xs.push(x);
        }
    }
    let mut cov = vec![0.0; nx * nx];
    (0..nx).for_each(|a| cov[a * nx + a] = 0.01);
    let mut mix = Mixture::new(nx).unwrap();
    for x in &xs {
        mix.push(1.0, x, &cov).unwrap();
    }
    let nu = model.nu();
    let u: Vec<f64> = xs
        .iter()
        .flat_map(|x| {
            (0..nu).map(move |a| {
                let p = x[model.position_indices[a]];
                -umax * p.signum()
            })
        })
        .collect();
    (mix, xs, u)
}

#[test]
fn the_filter_keeps_every_pair_apart_on_dense_random_problems() {
    let d = 0.5;
    let di = |dt: f64| double_integrator(dt).unwrap();
    let n_orbit = 0.00110678;
    let cw = |dt: f64| clohessy_wiltshire(n_orbit, dt).unwrap();
    // (model, seed, agents, box side, trials): 40 agents make one cluster; 200 at the same
    // density, one five times as large.
    let cases = [
        ("di", 1, 40, 6.0, 20),
        ("di", 2, 40, 6.0, 20),
        ("cw", 3, 40, 6.0, 20),
        ("di", 4, 200, 13.4, 5),
        ("cw", 5, 200, 13.4, 5),
    ];
    for (kind, seed, n, side, trials) in cases {
        // (model, the model over 1/64 of its step, the filter's sub-step model, vmax, umax)
        let (model, fine, sub, vmax, umax) = if kind == "di" {
            (di(1.0), di(1.0 / 64.0), di(1.0 / 8.0), 0.4, 1.0)
        } else {
            (cw(30.0), cw(30.0 / 64.0), cw(30.0 / 8.0), 0.01, 2e-3)
        };
        let mut r = Lcg(seed);
        let (mut unsafe_plans, mut braked, mut braked_agents) = (0, 0, 0);
        for trial in 0..trials {
            let (mix, xs, mut u) = problem(&mut r, &model, n, side, d * 1.05, vmax, umax);
            let planned = u.clone();
            let before = brute_min(&fine, 64, &xs, &planned);
            let f = SafetyFilter::new(&model, &sub, 8, d, 0.0, Some(4.0 * umax), 1).unwrap();
            let rep = f.apply(&mix, &mut u).unwrap();
            let after = brute_min(&fine, 64, &xs, &u);
            assert!(u.iter().all(|v| v.abs() <= 4.0 * umax), "bound");
            unsafe_plans += usize::from(before < d);
            braked += usize::from(rep.braked > 0);
            braked_agents += rep.braked as usize;
            if rep.braked == 0 {
                assert!(
                    after >= d,
                    "seed {seed} trial {trial}: {after} < {d} (before {before}, {rep:?})"
                );
            }
            if before >= d + 0.1 && rep.pairs == 0 {
                assert_eq!(u, planned, "nothing near: the plan passes unchanged");
            }
        }
        // The plans did bring pairs too close, and the filter kept them apart without braking.
        // Braking is for pairs no bounded control keeps apart (random closing speeds make a few;
        // more agents, more of them).
        eprintln!(
            "seed {seed}: {unsafe_plans} unsafe plans of {trials}, {braked} braked \
             ({braked_agents} agents)"
        );
        assert!(2 * unsafe_plans >= trials, "seed {seed}: {unsafe_plans}");
        assert!(5 * braked <= 2 * trials, "seed {seed}: {braked}");
        assert!(
            20 * braked_agents <= n * trials,
            "seed {seed}: {braked_agents}"
        );
    }
}

#[test]
fn a_convoy_pushed_from_behind_moves_as_one() {
    // 150 agents in a line 0.505 m apart at rest; the last is planned to accelerate hard into the
    // line (3 m closer over the step and its coast than it would be, 600 gaps of 5 mm).
    // Keeping 0.5 m moves every agent ahead of it: one cluster 75 m long, whose pair rows form a
    // chain. Dual coordinate ascent passes a push one pair a sweep and does not converge in its
    // sweeps; the interior point method solves it, and no agent is braked.
    let model = double_integrator(1.0).unwrap();
    let (fine, sub) = (
        double_integrator(1.0 / 64.0).unwrap(),
        double_integrator(0.125).unwrap(),
    );
    let n = 150;
    let mut mix = Mixture::new(4).unwrap();
    let cov = [
        0.01, 0.0, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 0.0, 0.01,
    ];
    let xs: Vec<Vec<f64>> = (0..n)
        .map(|i| vec![0.505 * i as f64, 0.0, 0.0, 0.0])
        .collect();
    for x in &xs {
        mix.push(1.0, x, &cov).unwrap();
    }
    let mut u = vec![0.0; 2 * n];
    u[2 * (n - 1)] = -2.0;
    let planned = u.clone();
    assert!(brute_min(&fine, 64, &xs, &planned) < 0.5);
    let f = SafetyFilter::new(&model, &sub, 8, 0.5, 0.0, None, 1).unwrap();
    let rep = f.apply(&mix, &mut u).unwrap();
    assert_eq!((rep.braked, rep.unconverged), (0, 0), "{rep:?}");
    let after = brute_min(&fine, 64, &xs, &u);
    assert!(after >= 0.5, "{after} ({rep:?})");
    // The push reaches the front of the line: the first agent is moved too.
    assert!(u[0] < 0.0, "{:?}", &u[..4]);
}

#[test]
fn a_symmetric_head_on_pair_passes_instead_of_stopping() {
    // Two agents on the x axis driven at each other's place. The least change of a plane along
    // the line of sight has no sideways part: they would stop face to face. The plane turned off
    // it makes each keep to its right, so they pass, 0.5 m apart throughout.
    let model = double_integrator(1.0).unwrap();
    let (fine, sub) = (
        double_integrator(1.0 / 64.0).unwrap(),
        double_integrator(0.125).unwrap(),
    );
    let f = SafetyFilter::new(&model, &sub, 8, 0.5, 0.0, Some(2.0), 1).unwrap();
    let goals = [[3.0, 0.0], [-3.0, 0.0]];
    let mut xs = vec![vec![-3.0, 0.0, 0.0, 0.0], vec![3.0, 0.0, 0.0, 0.0]];
    let cov = [
        0.01, 0.0, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 0.0, 0.01,
    ];
    let mut closest = f64::INFINITY;
    // The most each agent strays from the axis, signed.
    let mut sideways = [0.0f64; 2];
    for _ in 0..40 {
        let mut mix = Mixture::new(4).unwrap();
        let mut u = Vec::new();
        for (x, g) in xs.iter().zip(&goals) {
            mix.push(1.0, x, &cov).unwrap();
            // A plain PD law to the goal, straight through the other agent.
            u.extend((0..2).map(|a| 0.5 * (g[a] - x[a]) - 1.2 * x[2 + a]));
        }
        let rep = f.apply(&mix, &mut u).unwrap();
        assert_eq!(rep.braked, 0, "{rep:?}");
        closest = closest.min(brute_min(&fine, 64, &xs, &u));
        for (e, x) in xs.iter_mut().enumerate() {
            *x = model.step(x, &u[2 * e..2 * e + 2]);
            if x[1].abs() > sideways[e].abs() {
                sideways[e] = x[1];
            }
        }
    }
    assert!(closest >= 0.5, "closest pair {closest} m");
    // Agent 0 moves +x and veers to -y, agent 1 moves -x and veers to +y.
    assert!(sideways[0] < -0.2 && sideways[1] > 0.2, "{sideways:?}");
    for (x, g) in xs.iter().zip(&goals) {
        let miss = ((x[0] - g[0]).powi(2) + (x[1] - g[1]).powi(2)).sqrt();
        assert!(miss < 0.05, "agent at {x:?}, goal {g:?}");
    }
}

#[test]
fn the_head_on_swap_holds_the_separation_and_completes() {
    // config/swap_safe.toml: two groups of 100 exchange sides, every row meeting a row of the
    // other group on the same line (about 8 s in release).
    let s = crate::support::load("swap_safe.toml", &[]).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out = rfs::run::run_in_process(&s, &dir.path().join("run"), &mut |_, _| {}).unwrap();
    let safety = &out.summary["safety"];
    let min = safety["min_separation"].as_f64().unwrap();
    let between = safety["min_separation_between"].as_f64().unwrap();
    assert!(min >= 0.5 && between >= 0.5, "{safety}");
    assert_eq!(safety["pairs_below"].as_u64(), Some(0), "{safety}");
    assert_eq!(safety["braked"].as_u64(), Some(0), "{safety}");
    assert_eq!(out.summary["final"]["targets_covered"].as_u64(), Some(200));
}

#[test]
fn a_pair_too_fast_to_stop_brakes_along_the_line_of_sight() {
    let model = double_integrator(1.0).unwrap();
    let sub = double_integrator(0.125).unwrap();
    // Two agents 0.6 m apart closing at 2 m/s, controls bounded by 0.1 m/s^2: no control keeps
    // 0.5 m.
    let mut mix = Mixture::new(4).unwrap();
    let cov = [
        0.01, 0.0, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 0.0, 0.01,
    ];
    mix.push(1.0, &[0.0, 0.0, 1.0, 0.0], &cov).unwrap();
    mix.push(1.0, &[0.6, 0.0, -1.0, 0.0], &cov).unwrap();
    let mut u = vec![0.0; 4];
    let f = SafetyFilter::new(&model, &sub, 8, 0.5, 0.0, Some(0.1), 1).unwrap();
    let rep = f.apply(&mix, &mut u).unwrap();
    assert_eq!(rep.braked, 2, "{rep:?}");
    // Each accelerates away from the other at the bound.
    assert_eq!(u, vec![-0.1, 0.0, 0.1, 0.0]);
}

#[test]
fn a_light_component_is_not_an_agent() {
    let model = double_integrator(1.0).unwrap();
    let sub = double_integrator(0.125).unwrap();
    let mut mix = Mixture::new(4).unwrap();
    let cov = [
        0.01, 0.0, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 0.0, 0.01,
    ];
    mix.push(1.0, &[0.0, 0.0, 0.0, 0.0], &cov).unwrap();
    mix.push(0.2, &[0.1, 0.0, 0.0, 0.0], &cov).unwrap();
    let mut u = vec![0.0; 4];
    let f = SafetyFilter::new(&model, &sub, 8, 0.5, 0.0, None, 1).unwrap();
    let rep = f.apply(&mix, &mut u).unwrap();
    assert_eq!((rep.pairs, rep.adjusted), (0, 0));
}

#[test]
fn bad_settings_are_named() {
    let model = double_integrator(1.0).unwrap();
    let sub = double_integrator(0.125).unwrap();
    for (d, b, key) in [
        (0.0, None, "safety.min_separation"),
        (f64::NAN, None, "safety.min_separation"),
        (0.5, Some(-1.0), "safety.max_control"),
    ] {
        let e = SafetyFilter::new(&model, &sub, 8, d, 0.0, b, 1)
            .unwrap_err()
            .to_string();
        assert!(e.contains(key), "{e}");
    }
}

/// `[safety]` and `initial.random.min_spacing` mistakes are named with their key and numbers.
#[test]
fn bad_safety_settings_in_a_scenario_are_named() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/cw77_safe.toml"
    ))
    .unwrap();
    let parse = |sets: &[&str]| {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        rfs::scenario::Scenario::parse("cw77_safe.toml", &text, &sets, None)
    };
    assert!(parse(&[]).is_ok());
    for (sets, key, words) in [
        (
            &["safety.min_separation=0.0"][..],
            "safety.min_separation",
            "positive",
        ),
        (
            &["safety.min_separation=2.0"],
            "safety.min_separation",
            "pattern's spacing",
        ),
        (
            &["safety.max_control=-1.0"],
            "safety.max_control",
            "positive",
        ),
        (&["safety.substeps=0"], "safety.substeps", "1..=64"),
        (
            &["safety.coast_steps=0"],
            "safety.coast_steps",
            "between 1 and 16",
        ),
        (
            &["initial.random.min_spacing=0.3"],
            "safety.min_separation",
            "start",
        ),
        (
            &["initial.random.min_spacing=2.0"],
            "initial.random.min_spacing",
            "do not fit",
        ),
    ] {
        let e = parse(sets).unwrap_err().to_string();
        assert!(e.contains(key) && e.contains(words), "{sets:?}: {e}");
    }
}

/// The transit plan's keys belong to the assignment warm start, and say so.
#[test]
fn the_transit_plan_needs_the_assignment_warm_start() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/cw1000_safe.toml"
    ))
    .unwrap();
    let build = |text: &str, sets: &[&str]| {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        let s = rfs::scenario::Scenario::parse("cw1000_safe.toml", text, &sets, None)?;
        rfs::stages::build::controller(&s).map(|_| ())
    };
    assert!(build(&text, &[]).is_ok());
    // Each key alone (the file's other one dropped), without the warm start.
    for (key, other) in [("assignment_cost", "refine"), ("refine", "assignment_cost")] {
        let alone: String = text
            .lines()
            .filter(|l| !l.starts_with(other))
            .map(|l| format!("{l}\n"))
            .collect();
        let e = build(&alone, &["controller.init=\"zero\""])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(&format!("controller.{key}")) && e.contains("init = \"assignment\""),
            "{key}: {e}"
        );
    }
    let e = build(&text, &["controller.assignment_cost=\"cubed\""])
        .unwrap_err()
        .to_string();
    assert!(e.contains("assignment_cost"), "{e}");
}

/// Agent `i` to desired point `i` needs the agents in order: perfect information.
#[test]
fn the_index_pairing_needs_perfect_information() {
    let build = |name: &str| {
        let s = crate::support::load(name, &["controller.assignment=\"index\""])?;
        rfs::stages::build::controller(&s).map(|_| ())
    };
    assert!(build("cw1000_safe.toml").is_ok());
    let e = build("cw77_imperfect_safe.toml").unwrap_err().to_string();
    assert!(
        e.contains("controller.assignment") && e.contains("perfect information"),
        "{e}"
    );
}
