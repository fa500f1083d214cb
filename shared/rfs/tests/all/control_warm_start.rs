//! The assignment-tracking warm start (`rfs::control::warm_start`): optimal assignment, exact LQ
//! tracking, and the CW-77 rotating star with perfect information (the scenario of
//! `config/cw77_perfect.toml`, embedded below so that the test does not depend on the file).
//!
//! The measurement behind `notes/bench-warmstart.md`:
//! `cargo test -p rfs --release --test all -- --ignored --nocapture control_warm_start::measure`.

use rfs::Mixture;
use rfs::control::{
    AssignmentMetric, ControlProblem, HessianMode, Ilqr, IlqrOptions, Solution, TrackingOptions,
    TrackingPlan, TrackingWeight, Unassigned, assign_components, assignment_tracking_plan,
    cost_gradient, targets_over_horizon,
};
use rfs::cost::{PositionCost, QuadraticCost};
use rfs::distance::DistanceCost;
use rfs::dynamics::clohessy_wiltshire;
use rfs::metrics::{assignment_error, count_within};
use rfs::scenario::Scenario;
use rfs::stages::build::distance_spec;
use std::time::Instant;

/// `config/cw77_perfect.toml` as of this test.
const CW77: &str = r#"
name = "cw77_perfect"
seed = 7
dt = 30.0
steps = 80

[model]
kind = "clohessy_wiltshire"
mean_motion = 0.00110678

[initial]
cov = 0.25
random = { count = 77, position_box = [-1.0, 1.0], planar = true, drift_free = true }

[desired]
cov = 0.25
pattern = "star77"
pattern_scale = 10.0
rotation_rate = 0.00110678

[distance]
kind = "l2q"
self_weight = 300.0
cross_weight = 1200.0
alpha = 0.0333333333333333

[controller]
kind = "ilqr"
r = 6.48e6
mode = "whole"
hessian = "blocks"
mu0 = 1e4
"#;

/// The kernel-width override of the goal test: P = 0.15 I for every component and target
/// (S = 0.3 I), see notes/bench-warmstart.md.
fn narrow() -> Vec<String> {
    vec![
        "initial.cov=0.15".to_string(),
        "desired.cov=0.15".to_string(),
    ]
}

/// Coverage radius of the goal, m.
const RADIUS: f64 = 0.25;

fn permutations(k: usize, items: &[usize]) -> Vec<Vec<usize>> {
    if k == 0 {
        return vec![vec![]];
    }
    let mut out = Vec::new();
    for (i, &x) in items.iter().enumerate() {
        let mut rest = items.to_vec();
        rest.remove(i);
        for mut p in permutations(k - 1, &rest) {
            p.insert(0, x);
            out.push(p);
        }
    }
    out
}

/// A small deterministic pseudo-random sequence in [-1, 1).
fn lcg(state: &mut u64) -> f64 {
    *state = state
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((*state >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
}

#[test]
fn assignment_is_optimal_against_brute_force() {
    let mut seed = 42u64;
    for trial in 0..30 {
        let (n, m) = [(5, 5), (4, 6), (6, 4), (1, 3), (3, 1), (6, 6)][trial % 6];
        let d = 2 + trial % 2;
        let pos: Vec<f64> = (0..n * d).map(|_| 3.0 * lcg(&mut seed)).collect();
        let targets: Vec<Vec<f64>> = (0..m)
            .map(|_| (0..d).map(|_| 3.0 * lcg(&mut seed)).collect())
            .collect();
        for metric in [
            AssignmentMetric::Distance,
            AssignmentMetric::SquaredDistance,
        ] {
            let c = |i: usize, j: usize| {
                let d2: f64 = (0..d)
                    .map(|a| (pos[i * d + a] - targets[j][a]).powi(2))
                    .sum();
                match metric {
                    AssignmentMetric::Distance => d2.sqrt(),
                    AssignmentMetric::SquaredDistance => d2,
                }
            };
            let a = assign_components(&pos, d, &targets, metric).unwrap();
            assert_eq!(a.len(), n);
            let pairs: Vec<(usize, usize)> = a
                .iter()
                .enumerate()
                .filter_map(|(i, j)| j.map(|j| (i, j)))
                .collect();
            assert_eq!(pairs.len(), n.min(m), "trial {trial}");
            let mut used: Vec<usize> = pairs.iter().map(|p| p.1).collect();
            used.sort_unstable();
            used.dedup();
            assert_eq!(used.len(), pairs.len(), "a target used twice");
            let got: f64 = pairs.iter().map(|&(i, j)| c(i, j)).sum();
            // Brute force: injective maps from the smaller side into the larger.
            let best = if n <= m {
                permutations(n, &(0..m).collect::<Vec<_>>())
                    .iter()
                    .map(|p| (0..n).map(|i| c(i, p[i])).sum::<f64>())
                    .fold(f64::INFINITY, f64::min)
            } else {
                permutations(m, &(0..n).collect::<Vec<_>>())
                    .iter()
                    .map(|p| (0..m).map(|j| c(p[j], j)).sum::<f64>())
                    .fold(f64::INFINITY, f64::min)
            };
            assert!(
                (got - best).abs() <= 1e-12 * best.max(1.0),
                "trial {trial} {metric:?}: {got} vs brute force {best}"
            );
        }
    }
}

#[test]
fn surplus_and_light_components_follow_the_unassigned_policy() {
    let model = clohessy_wiltshire(0.00110678, 30.0).unwrap();
    // Three components at rest (drift-free at x = 0), one target.
    let x0 = [
        0.0, 0.0, 0.0, 0.0, 0.0, 0.0, //
        0.0, 3.0, 0.0, 0.0, 0.0, 0.0, //
        0.0, -3.0, 0.0, 0.0, 0.0, 0.0,
    ];
    let targets = vec![vec![vec![0.0, 2.5, 0.0]]; 20];
    let r = [6.48e6, 0.0, 0.0, 0.0, 6.48e6, 0.0, 0.0, 0.0, 6.48e6];
    // Component 1 is nearest but light: component 0 gets the target.
    let mut o = TrackingOptions::default();
    let ws = assignment_tracking_plan(&model, &x0, &[1.0, 0.2, 1.0], &targets, &r, &o).unwrap();
    assert_eq!(ws.assignment, vec![Some(0), None, None]);
    for k in 0..20 {
        assert!(ws.controls(k)[3..].iter().all(|&u| u == 0.0), "coasting");
    }
    o.unassigned = Unassigned::Hold;
    let ws = assignment_tracking_plan(&model, &x0, &[1.0, 1.0, 1.0], &targets, &r, &o).unwrap();
    assert_eq!(ws.assignment, vec![None, Some(0), None]);
    let end = ws.state(20);
    // Component 1 reaches its target; 0 and 2 hold their positions (CW equilibria on the y axis).
    assert!((end[7] - 2.5).abs() < 0.01, "{end:?}");
    assert!(end[..3].iter().all(|v| v.abs() < 1e-9), "{end:?}");
    assert!((end[13] + 3.0).abs() < 1e-9, "{end:?}");
    // Centroid: with one target, the surplus components head for it too.
    o.unassigned = Unassigned::Centroid;
    let ws = assignment_tracking_plan(&model, &x0, &[1.0, 1.0, 1.0], &targets, &r, &o).unwrap();
    let end = ws.state(20);
    for i in 0..3 {
        assert!((end[i * 6 + 1] - 2.5).abs() < 0.01, "{end:?}");
    }
}

/// The exact LQ optimum: one agent tracks a target on a 8 m circle rotating at the orbital rate,
/// and the plan zeroes the gradient of the tracking objective.
#[test]
fn tracking_plan_drives_one_agent_onto_a_moving_target() {
    let n_motion = 0.00110678;
    let dt = 30.0;
    let model = clohessy_wiltshire(n_motion, dt).unwrap();
    let x0 = [0.5, -0.3, 0.0, 0.0, -2.0 * n_motion * 0.5, 0.0];
    let t = 80;
    let targets: Vec<Vec<Vec<f64>>> = (0..t)
        .map(|k| {
            let th = n_motion * (k + 1) as f64 * dt;
            vec![vec![8.0 * th.cos(), 8.0 * th.sin(), 0.0]]
        })
        .collect();
    let r = [6.48e6, 0.0, 0.0, 0.0, 6.48e6, 0.0, 0.0, 0.0, 6.48e6];
    let o = TrackingOptions::default();
    let ws = assignment_tracking_plan(&model, &x0, &[1.0], &targets, &r, &o).unwrap();
    // rho = 0.5 with R = 8 dt^4: w = 4.
    assert!((ws.w_track - 4.0).abs() < 1e-12, "{}", ws.w_track);
    let err = |k: usize| {
        let x = ws.state(k);
        let p = &targets[k - 1][0];
        ((x[0] - p[0]).powi(2) + (x[1] - p[1]).powi(2) + x[2].powi(2)).sqrt()
    };
    // Converged within 10 steps (5 min) and tracking the rotation to the end, with the lag of a
    // finite weight (about 4 cm on the 8 m circle); a stiffer weight lags less.
    for k in 10..=t {
        assert!(err(k) < 0.05, "step {k}: error {}", err(k));
    }
    let stiff = TrackingOptions {
        weight: TrackingWeight::Relative(8.0),
        ..o
    };
    let ws8 = assignment_tracking_plan(&model, &x0, &[1.0], &targets, &r, &stiff).unwrap();
    let x8 = ws8.state(t);
    let p = &targets[t - 1][0];
    let e8 = ((x8[0] - p[0]).powi(2) + (x8[1] - p[1]).powi(2)).sqrt();
    assert!(e8 < 0.5 * err(t), "{e8} vs {}", err(t));
    // Optimality: the tracking objective is sum u^T R u + sum 0.5 e^T (2 w I) e.
    let q: Vec<QuadraticCost> = targets
        .iter()
        .map(|s| QuadraticCost {
            dim: 3,
            centres: s[0].clone(),
            w: vec![
                2.0 * ws.w_track,
                0.0,
                0.0,
                0.0,
                2.0 * ws.w_track,
                0.0,
                0.0,
                0.0,
                2.0 * ws.w_track,
            ],
        })
        .collect();
    let costs: Vec<&dyn PositionCost> = q.iter().map(|c| c as &dyn PositionCost).collect();
    let p = ControlProblem::new(&model, &x0, &r, &costs).unwrap();
    let mut g = vec![0.0; ws.plan.len()];
    let j = cost_gradient(&p, &ws.plan, &mut g).unwrap();
    assert!(
        (j - ws.tracking_cost).abs() <= 1e-9 * j,
        "{j} vs {}",
        ws.tracking_cost
    );
    let mut g0 = vec![0.0; ws.plan.len()];
    cost_gradient(&p, &vec![0.0; ws.plan.len()], &mut g0).unwrap();
    let ninf = |v: &[f64]| v.iter().fold(0.0f64, |a, b| a.max(b.abs()));
    assert!(
        ninf(&g) <= 1e-8 * ninf(&g0),
        "gradient {} vs {} at zero",
        ninf(&g),
        ninf(&g0)
    );
    // An absolute weight is used as given.
    let o2 = TrackingOptions {
        weight: TrackingWeight::Absolute(4.0),
        ..o
    };
    let ws2 = assignment_tracking_plan(&model, &x0, &[1.0], &targets, &r, &o2).unwrap();
    assert_eq!(ws2.plan, ws.plan);
}

// ---------------------------------------------------------------------------------------------
// The CW-77 closed loop.

#[derive(Debug, Clone, Copy, PartialEq)]
enum Init {
    /// iLQR from zero controls (the stage today).
    Zero,
    /// The tracking plan alone, followed with its gains.
    Tracking,
    /// The tracking plan refined by iLQR on the distance cost.
    TrackingIlqr,
}

#[derive(Debug, Clone)]
struct Outcome {
    /// Target points with some agent within RADIUS (no one-to-one constraint).
    covered: usize,
    /// Targets whose optimally assigned agent is within RADIUS.
    assigned_within: usize,
    mean_err: f64,
    max_err: f64,
    iterations: usize,
    reason: String,
    plan_s: f64,
    wall_s: f64,
    /// Final true states, for bit-identity checks.
    final_states: Vec<f64>,
}

fn scenario(overrides: &[String]) -> Scenario {
    Scenario::parse("cw77_perfect.toml", CW77, overrides, None).unwrap()
}

/// The stage's whole-horizon iLQR on the scenario, with the chosen initialisation, in closed loop
/// with perfect information and the noise-free plant (`x' = A x + B u`, as the plant stage).
fn run_cw77(s: &Scenario, init: Init, hessian: HessianMode, max_iter: usize) -> Outcome {
    run_cw77_with(s, init, hessian, max_iter, &TrackingOptions::default())
}

fn run_cw77_with(
    s: &Scenario,
    init: Init,
    hessian: HessianMode,
    max_iter: usize,
    tracking: &TrackingOptions,
) -> Outcome {
    let wall = Instant::now();
    let model = &s.model;
    let (nx, nu) = (model.nx(), model.nu());
    let dt = s.spec.dt;
    let steps = s.spec.steps;
    let spec = distance_spec(s.spec.distance.as_ref().unwrap());
    let desired = s.desired().unwrap();
    let c = s.spec.controller.as_ref().unwrap();
    let cov = s.spec.initial.cov.to_matrix(nx).unwrap();
    let n = s.initial.len();
    let mut x: Vec<f64> = (0..n).flat_map(|i| s.initial.mean(i).to_vec()).collect();

    // Tick 0: the estimate (perfect information) and the problem exactly as the stage builds them.
    let mut est = Mixture::new(nx).unwrap();
    for i in 0..n {
        est.push(1.0, &x[i * nx..(i + 1) * nx], &cov).unwrap();
    }
    let pos = est.marginal(&model.position_indices).unwrap();
    let t0 = Instant::now();
    let costs: Vec<DistanceCost> = (0..steps)
        .map(|j| {
            DistanceCost::new(&spec, &pos, &desired.mixture_at((j as u64 + 1) as f64 * dt)).unwrap()
        })
        .collect();
    let refs: Vec<&dyn PositionCost> = costs.iter().map(|c| c as &dyn PositionCost).collect();
    let problem = ControlProblem::new(model, est.means(), &s.r, &refs).unwrap();
    let opts = IlqrOptions {
        mu0: c.mu0.unwrap_or(1.0),
        max_iter,
        hessian,
        ..Default::default()
    };
    let ws: Option<TrackingPlan> = (init != Init::Zero).then(|| {
        let targets = targets_over_horizon(&desired, 0, dt, steps);
        assignment_tracking_plan(model, est.means(), est.weights(), &targets, &s.r, tracking)
            .unwrap()
    });
    let (plan, states, gains, iterations, reason) = match init {
        Init::Tracking => {
            let ws = ws.unwrap();
            (ws.plan, ws.states, ws.gains, 0, "tracking plan".to_string())
        }
        _ => {
            let mut solver = Ilqr::new(opts).unwrap();
            let sol: Solution = solver
                .solve(&problem, ws.as_ref().map(|w| &w.plan[..]))
                .unwrap();
            (
                sol.plan,
                sol.states,
                sol.gains.unwrap(),
                sol.diagnostics.iterations,
                format!("{:?}", sol.diagnostics.reason),
            )
        }
    };
    let plan_s = t0.elapsed().as_secs_f64();
    // Follow the plan with its feedback, tick by tick.
    let (sn, mn) = (n * nx, n * nu);
    let mut next = vec![0.0; nx];
    for k in 0..steps {
        let mut u = plan[k * mn..(k + 1) * mn].to_vec();
        let dx: Vec<f64> = x
            .iter()
            .zip(&states[k * sn..(k + 1) * sn])
            .map(|(a, b)| a - b)
            .collect();
        gains.apply(k, &dx, &mut u);
        for i in 0..n {
            model.step_into(
                &x[i * nx..(i + 1) * nx],
                &u[i * nu..(i + 1) * nu],
                &mut next,
            );
            x[i * nx..(i + 1) * nx].copy_from_slice(&next);
        }
    }
    let targets = desired.points_at(steps as f64 * dt);
    let agents: Vec<Vec<f64>> = x.chunks(nx).map(|c| c.to_vec()).collect();
    let pidx = &model.position_indices;
    // Targets carry positions only; compare over the position indices of the agents' states.
    let tpos: Vec<Vec<f64>> = targets
        .iter()
        .map(|p| {
            let mut v = vec![0.0; nx];
            for (a, &i) in pidx.iter().enumerate() {
                v[i] = p[a];
            }
            v
        })
        .collect();
    let e = assignment_error(&tpos, &agents, pidx, RADIUS).unwrap();
    let covered = count_within(&tpos, &agents, pidx, RADIUS).unwrap();
    Outcome {
        covered,
        assigned_within: e.within_radius,
        mean_err: e.mean_distance,
        max_err: e.max_distance,
        iterations,
        reason,
        plan_s,
        wall_s: wall.elapsed().as_secs_f64(),
        final_states: x,
    }
}

fn row(label: &str, o: &Outcome) -> String {
    format!(
        "| {label} | {} | {} | {:.3} | {:.3} | {} | {} | {:.2} | {:.2} |",
        o.covered,
        o.assigned_within,
        o.mean_err,
        o.max_err,
        o.iterations,
        o.reason,
        o.plan_s,
        o.wall_s
    )
}

/// The goal: the star formed at the end of the 40-minute run with perfect information.
#[test]
fn cw77_star_forms_with_the_warm_start() {
    // The tracking plan alone forms the star with the configured parameters.
    let o = run_cw77(&scenario(&[]), Init::Tracking, HessianMode::Blocks, 0);
    eprintln!("{}", row("tracking plan only, P = 0.25 I", &o));
    assert!(o.covered == 77 && o.mean_err < 0.05, "{o:?}");
    // iLQR on the distance keeps it with the narrower kernel (the configured one moves the agents
    // to its own, off-star optimum: see the next test).
    let o = run_cw77(
        &scenario(&narrow()),
        Init::TrackingIlqr,
        HessianMode::Blocks,
        100,
    );
    eprintln!("{}", row("tracking + iLQR (blocks), P = 0.15 I", &o));
    assert!(o.covered >= 70 && o.assigned_within >= 70, "{o:?}");
    assert!(o.mean_err < RADIUS, "{o:?}");
    assert!(
        o.reason == "CostChange" || o.reason == "Gradient" || o.reason == "ExpectedReduction",
        "{o:?}"
    );
}

#[test]
fn cw77_warm_start_is_deterministic() {
    let s = scenario(&["steps=20".to_string()]);
    let a = run_cw77(&s, Init::TrackingIlqr, HessianMode::Blocks, 15);
    let b = run_cw77(&s, Init::TrackingIlqr, HessianMode::Blocks, 15);
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&a.final_states), bits(&b.final_states));
    assert_eq!(a.iterations, b.iterations);
    // The tracking plan itself, twice.
    let desired = s.desired().unwrap();
    let x0: Vec<f64> = (0..s.initial.len())
        .flat_map(|i| s.initial.mean(i).to_vec())
        .collect();
    let targets = targets_over_horizon(&desired, 0, s.spec.dt, 20);
    let w = vec![1.0; s.initial.len()];
    let o = TrackingOptions::default();
    let p1 = assignment_tracking_plan(&s.model, &x0, &w, &targets, &s.r, &o).unwrap();
    let p2 = assignment_tracking_plan(&s.model, &x0, &w, &targets, &s.r, &o).unwrap();
    assert_eq!(bits(&p1.plan), bits(&p2.plan));
    assert_eq!(p1.assignment, p2.assignment);
}

/// The (a)/(b)/(c) table of notes/bench-warmstart.md. `MEASURE_DENSE=<iterations>` adds the dense
/// Hessian with that iteration budget (a dense iteration takes several seconds).
#[test]
#[ignore = "measurement: run with --ignored --nocapture"]
fn measure_cw77_initialisations() {
    let dense: Option<usize> = std::env::var("MEASURE_DENSE")
        .ok()
        .and_then(|v| v.parse().ok());
    for (name, ov) in [("P = 0.25 I (config)", vec![]), ("P = 0.15 I", narrow())] {
        let s = scenario(&ov);
        println!("\n{name}\n");
        println!(
            "| init | covered | assigned within 0.25 m | mean err (m) | max err (m) | iLQR iterations | stop | plan (s) | wall (s) |"
        );
        println!("|---|---|---|---|---|---|---|---|---|");
        let mut runs = vec![
            (
                "(a) zero, iLQR blocks",
                Init::Zero,
                HessianMode::Blocks,
                100,
            ),
            (
                "(b) tracking plan only",
                Init::Tracking,
                HessianMode::Blocks,
                0,
            ),
            (
                "(c) tracking + iLQR blocks",
                Init::TrackingIlqr,
                HessianMode::Blocks,
                100,
            ),
        ];
        if let Some(it) = dense {
            runs.push((
                "(c') tracking + iLQR dense",
                Init::TrackingIlqr,
                HessianMode::Dense,
                it,
            ));
        }
        for (label, init, h, it) in runs {
            let o = run_cw77(&s, init, h, it);
            println!("{}", row(label, &o));
        }
        for rho in [0.005, 0.05, 5.0] {
            let t = TrackingOptions {
                weight: TrackingWeight::Relative(rho),
                ..Default::default()
            };
            for init in [Init::Tracking, Init::TrackingIlqr] {
                let o = run_cw77_with(&s, init, HessianMode::Blocks, 100, &t);
                println!("{}", row(&format!("{init:?}, rho = {rho}"), &o));
            }
        }
    }
}

/// Where the distance cost itself puts the agents: L-BFGS on `D(p)` over the 77 positions alone (no
/// dynamics, no control cost), from the target points at t = 40 min. With the configured kernel
/// (P = 0.25 I, S = 0.5 I: neighbouring targets 1.25 m apart are less than 2 sqrt(0.5) = 1.41 m apart,
/// so their kernels merge) the minimiser pulls the star's points inwards; with P = 0.15 I
/// (S = 0.3 I, 2 sqrt(0.3) = 1.10 m) every target keeps its own minimum.
#[test]
fn the_distance_optimum_sits_on_the_star_only_with_a_narrow_kernel() {
    use rfs::control::lbfgs::minimize;
    use rfs::control::{LbfgsOptions, LbfgsWorkspace};
    let cov = |p: &str| vec![format!("initial.cov={p}"), format!("desired.cov={p}")];
    let variants: Vec<(&str, Vec<String>)> = vec![
        ("config: P = 0.25 I, 300 / 2400 / (1/30)", vec![]),
        ("alpha = 0", vec!["distance.alpha=0.0".into()]),
        (
            "self_weight = 1200 (balanced L2)",
            vec!["distance.self_weight=1200.0".into()],
        ),
        ("P = 0.2 I", cov("0.2")),
        ("P = 0.175 I", cov("0.175")),
        ("P = 0.15 I", cov("0.15")),
        ("P = 0.125 I", cov("0.125")),
        ("P = 0.1 I", cov("0.1")),
    ];
    let mut results = Vec::new();
    for (name, ov) in &variants {
        let s = scenario(ov);
        let nx = s.model.nx();
        let spec = distance_spec(s.spec.distance.as_ref().unwrap());
        let desired = s.desired().unwrap();
        let cov = s.spec.initial.cov.to_matrix(nx).unwrap();
        let mut est = Mixture::new(nx).unwrap();
        for i in 0..s.initial.len() {
            est.push(1.0, s.initial.mean(i), &cov).unwrap();
        }
        let pos = est.marginal(&s.model.position_indices).unwrap();
        let g = desired.mixture_at(s.spec.steps as f64 * s.spec.dt);
        let cost = DistanceCost::new(&spec, &pos, &g).unwrap();
        let mut p: Vec<f64> = g.means().to_vec();
        let mut obj = |x: &[f64], gr: &mut [f64]| cost.value_grad(x, gr);
        let o = LbfgsOptions {
            max_iter: 2000,
            tol_grad_rel: 1e-10,
            tol_cost_rel: 1e-14,
            ..Default::default()
        };
        minimize(&mut obj, &mut p, None, &o, &mut LbfgsWorkspace::default());
        let pts: Vec<Vec<f64>> = p.chunks(3).map(|c| c.to_vec()).collect();
        let tg: Vec<Vec<f64>> = g.means().chunks(3).map(|c| c.to_vec()).collect();
        let e = assignment_error(&tg, &pts, &[0, 1, 2], RADIUS).unwrap();
        let covered = count_within(&tg, &pts, &[0, 1, 2], RADIUS).unwrap();
        eprintln!(
            "| {name} | {covered} | {} | {:.3} | {:.3} |",
            e.within_radius, e.mean_distance, e.max_distance
        );
        results.push((covered, e.mean_distance));
    }
    assert!(results[0].0 < 70 && results[0].1 > 0.5, "{:?}", results[0]);
    assert!(results[5].0 == 77 && results[5].1 < 0.1, "{:?}", results[5]);
}

/// The assignment can be made against other points than the first step's targets (the pattern
/// where it is now): two agents, two targets that swap places between now and the first step.
/// Against the first step each agent takes the target in front of it; against "now" each keeps
/// its own point and tracks it through the swap. A count that differs from the targets' is an
/// error naming the argument.
#[test]
fn assignment_against_the_current_pattern() {
    let model = clohessy_wiltshire(0.00110678, 30.0).unwrap();
    let x0 = [
        0.0, 1.0, 0.0, 0.0, 0.0, 0.0, //
        0.0, -1.0, 0.0, 0.0, 0.0, 0.0,
    ];
    let r = [6.48e6, 0.0, 0.0, 0.0, 6.48e6, 0.0, 0.0, 0.0, 6.48e6];
    let o = TrackingOptions::default();
    let swapped = vec![vec![vec![0.0, -1.0, 0.0], vec![0.0, 1.0, 0.0]]; 10];
    let now = vec![vec![0.0, 1.0, 0.0], vec![0.0, -1.0, 0.0]];
    let first = assignment_tracking_plan(&model, &x0, &[1.0, 1.0], &swapped, &r, &o).unwrap();
    assert_eq!(first.assignment, vec![Some(1), Some(0)]);
    let same = rfs::control::assignment_tracking_plan_to(
        &model,
        &x0,
        &[1.0, 1.0],
        &swapped[0],
        &swapped,
        &r,
        &o,
    )
    .unwrap();
    assert_eq!(same, first);
    let ws =
        rfs::control::assignment_tracking_plan_to(&model, &x0, &[1.0, 1.0], &now, &swapped, &r, &o)
            .unwrap();
    assert_eq!(ws.assignment, vec![Some(0), Some(1)]);
    let err = rfs::control::assignment_tracking_plan_to(
        &model,
        &x0,
        &[1.0, 1.0],
        &now[..1],
        &swapped,
        &r,
        &o,
    )
    .unwrap_err();
    assert!(
        err.to_string().contains("tracking assignment targets"),
        "{err}"
    );
}
