//! Unit tests of the controllers on small problems with known answers.

use nalgebra::{DMatrix, DVector};
use rfs::control::*;
use rfs::cost::{PositionCost, QuadraticCost};
use rfs::dynamics::{LinearModel, clohessy_wiltshire, double_integrator};

fn di() -> LinearModel {
    double_integrator(0.1).unwrap()
}

fn cw() -> LinearModel {
    clohessy_wiltshire(0.00110678, 30.0).unwrap()
}

/// Deterministic pseudo-random numbers in [-1, 1] (a fixed LCG: tests need no RNG crate).
fn lcg(seed: u64, n: usize) -> Vec<f64> {
    let mut s = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    (0..n)
        .map(|_| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        })
        .collect()
}

fn repel_cost(d: usize, n: usize, seed: u64, repel: f64) -> AttractRepelCost {
    AttractRepelCost {
        dim: d,
        centres: lcg(seed, n * d).iter().map(|v| 2.0 * v).collect(),
        attract: 1.0,
        repel,
        s2: 0.5,
    }
}

fn eye(n: usize, s: f64) -> Vec<f64> {
    let mut m = vec![0.0; n * n];
    for i in 0..n {
        m[i * n + i] = s;
    }
    m
}

#[test]
fn test_cost_derivatives_match_finite_differences() {
    let c = repel_cost(3, 4, 7, 3.0);
    let p: Vec<f64> = lcg(3, 12).iter().map(|v| 0.7 * v).collect();
    let mut g = vec![0.0; 12];
    c.value_grad(&p, &mut g);
    let mut hd = vec![0.0; 144];
    c.hess_dense(&p, &mut hd);
    let mut hb = vec![0.0; 4 * 9];
    c.hess_blocks(&p, &mut hb);
    let h = 1e-5;
    for i in 0..12 {
        let (mut pp, mut pm) = (p.clone(), p.clone());
        pp[i] += h;
        pm[i] -= h;
        let fd = (c.value(&pp) - c.value(&pm)) / (2.0 * h);
        assert!((fd - g[i]).abs() < 1e-7, "grad {i}: {fd} vs {}", g[i]);
        let (mut gp, mut gm) = (vec![0.0; 12], vec![0.0; 12]);
        c.value_grad(&pp, &mut gp);
        c.value_grad(&pm, &mut gm);
        for j in 0..12 {
            let fd = (gp[j] - gm[j]) / (2.0 * h);
            assert!((fd - hd[i * 12 + j]).abs() < 1e-6, "hess {i},{j}");
        }
    }
    for comp in 0..4 {
        for a in 0..3 {
            for b in 0..3 {
                assert_eq!(
                    hb[comp * 9 + a * 3 + b],
                    hd[(comp * 3 + a) * 12 + comp * 3 + b]
                );
            }
        }
    }
}

fn check_adjoint(model: &LinearModel, n: usize, t: usize, r_scale: f64, u_scale: f64) {
    let (nx, nu, d) = (model.nx(), model.nu(), model.position_indices.len());
    let x0: Vec<f64> = lcg(11, n * nx).iter().map(|v| 0.5 * v).collect();
    let costs_owned: Vec<AttractRepelCost> = (0..t)
        .map(|k| repel_cost(d, n, 100 + k as u64, 2.0))
        .collect();
    let costs: Vec<&dyn PositionCost> =
        costs_owned.iter().map(|c| c as &dyn PositionCost).collect();
    let mut r = eye(nu, r_scale);
    if nu > 1 {
        r[1] = 0.3 * r_scale;
        r[nu] = 0.3 * r_scale;
    }
    let p = ControlProblem::new(model, &x0, &r, &costs).unwrap();
    let u: Vec<f64> = lcg(5, t * n * nu).iter().map(|v| u_scale * v).collect();
    let mut g = vec![0.0; u.len()];
    let j = cost_gradient(&p, &u, &mut g).unwrap();
    assert_eq!(
        j,
        total_cost(&p, &u).unwrap(),
        "cost and cost_gradient agree bit for bit"
    );
    let gscale = g.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    for i in 0..u.len() {
        let h = 1e-5 * u_scale;
        let (mut up, mut um) = (u.clone(), u.clone());
        up[i] += h;
        um[i] -= h;
        let fd = (total_cost(&p, &up).unwrap() - total_cost(&p, &um).unwrap()) / (2.0 * h);
        assert!(
            (fd - g[i]).abs() <= 1e-6 * gscale,
            "{} n={n} T={t} coord {i}: fd {fd} adjoint {}",
            model.name,
            g[i]
        );
    }
}

#[test]
fn adjoint_gradient_matches_central_differences() {
    for t in [1, 5] {
        for n in [1, 3] {
            check_adjoint(&di(), n, t, 0.01, 1.0);
            // CW: controls ~1e-3 against R ~ 1 per m/s^2 scale.
            check_adjoint(&cw(), n, t, 1e4, 1e-3);
        }
    }
}

/// The exact optimum of an LQ problem (separable quadratic position costs) from the normal equations
/// of the stacked least-squares problem, with nalgebra's Cholesky: `J = U^T Rb U + sum 0.5 |G U +
/// p_free - c|_W^2`.
fn lq_optimum(p: &ControlProblem, w: &[f64], centres: &[Vec<f64>]) -> Vec<f64> {
    let dims = p.validate().unwrap();
    let (n, nx, nu, d, t) = (dims.n, dims.nx, dims.nu, dims.d, dims.t);
    let nv = t * n * nu;
    let npos = t * n * d;
    // Free response and impulse responses by the model's own stepping (not the solvers' code).
    let positions = |x0: &[f64], u: &[f64]| -> Vec<f64> {
        let mut x = x0.to_vec();
        let mut out = Vec::new();
        for k in 0..t {
            let mut nxt = vec![0.0; n * nx];
            for i in 0..n {
                let xi = p.model.step(
                    &x[i * nx..(i + 1) * nx],
                    &u[k * n * nu + i * nu..k * n * nu + (i + 1) * nu],
                );
                nxt[i * nx..(i + 1) * nx].copy_from_slice(&xi);
            }
            x = nxt;
            for i in 0..n {
                for &pi in &p.model.position_indices {
                    out.push(x[i * nx + pi]);
                }
            }
        }
        out
    };
    let free = positions(p.x0, &vec![0.0; nv]);
    let mut g = DMatrix::zeros(npos, nv);
    let zero = vec![0.0; n * nx];
    for j in 0..nv {
        let mut e = vec![0.0; nv];
        e[j] = 1.0;
        let col = positions(&zero, &e);
        for i in 0..npos {
            g[(i, j)] = col[i];
        }
    }
    let mut wb = DMatrix::zeros(npos, npos);
    let mut c = DVector::zeros(npos);
    for k in 0..t {
        for i in 0..n {
            for a in 0..d {
                c[k * n * d + i * d + a] = centres[k][i * d + a];
                for b in 0..d {
                    wb[(k * n * d + i * d + a, k * n * d + i * d + b)] = w[a * d + b];
                }
            }
        }
    }
    let mut rb = DMatrix::zeros(nv, nv);
    for blk in 0..t * n {
        for a in 0..nu {
            for b in 0..nu {
                rb[(blk * nu + a, blk * nu + b)] = p.r[a * nu + b] + p.r[b * nu + a];
            }
        }
    }
    let h = &rb + g.transpose() * &wb * &g;
    let rhs = g.transpose() * &wb * (c - DVector::from_vec(free));
    let chol = nalgebra::Cholesky::new(h).expect("SPD normal equations");
    chol.solve(&rhs).iter().copied().collect()
}

fn lq_setup(
    model: &LinearModel,
    n: usize,
    t: usize,
    r_scale: f64,
) -> (Vec<f64>, Vec<f64>, Vec<QuadraticCost>, Vec<f64>) {
    let (nx, nu, d) = (model.nx(), model.nu(), model.position_indices.len());
    let x0: Vec<f64> = lcg(21, n * nx).iter().map(|v| 2.0 * v).collect();
    let mut w = eye(d, 3.0);
    w[1] = 0.5;
    w[d] = 0.5;
    let costs: Vec<QuadraticCost> = (0..t)
        .map(|k| QuadraticCost {
            dim: d,
            centres: lcg(40 + k as u64, n * d),
            w: w.clone(),
        })
        .collect();
    (x0, eye(nu, r_scale), costs, w)
}

fn max_rel_diff(a: &[f64], b: &[f64]) -> f64 {
    let s = b
        .iter()
        .fold(0.0_f64, |m, v| m.max(v.abs()))
        .max(f64::MIN_POSITIVE);
    a.iter()
        .zip(b)
        .fold(0.0_f64, |m, (x, y)| m.max((x - y).abs()))
        / s
}

#[test]
fn ilqr_and_lbfgs_reach_the_lq_optimum() {
    for (model, r_scale) in [(di(), 0.05), (cw(), 1e6)] {
        let (n, t) = (3, 6);
        let (x0, r, costs_owned, w) = lq_setup(&model, n, t, r_scale);
        let costs: Vec<&dyn PositionCost> =
            costs_owned.iter().map(|c| c as &dyn PositionCost).collect();
        let p = ControlProblem::new(&model, &x0, &r, &costs).unwrap();
        let centres: Vec<Vec<f64>> = costs_owned.iter().map(|c| c.centres.clone()).collect();
        let exact = lq_optimum(&p, &w, &centres);
        // iLQR without regularisation: one Newton step is exact; the second iteration confirms.
        for hessian in [HessianMode::Dense, HessianMode::Blocks] {
            let mut ilqr = Ilqr::new(IlqrOptions {
                mu0: 0.0,
                hessian,
                ..Default::default()
            })
            .unwrap();
            let sol = ilqr.solve(&p, None).unwrap();
            assert!(sol.diagnostics.converged, "{:?}", sol.diagnostics);
            assert!(sol.diagnostics.iterations <= 2, "{:?}", sol.diagnostics);
            let e = max_rel_diff(&sol.plan, &exact);
            assert!(e < 1e-9, "{} {hessian:?}: rel err {e}", model.name);
            // With the authors' mu0 = 1 it converges too.
            let mut ilqr = Ilqr::new(IlqrOptions {
                hessian,
                tol_cost_rel: 1e-15,
                tol_grad_rel: 1e-12,
                ..Default::default()
            })
            .unwrap();
            let sol = ilqr.solve(&p, None).unwrap();
            assert!(sol.diagnostics.converged, "{:?}", sol.diagnostics);
            let e = max_rel_diff(&sol.plan, &exact);
            assert!(
                e < 1e-6,
                "{} {hessian:?} mu0=1: rel err {e} {:?}",
                model.name,
                sol.diagnostics
            );
        }
        let mut qn = QnMpc::new(QnMpcOptions {
            horizon: t,
            lbfgs: LbfgsOptions {
                tol_grad_rel: 1e-10,
                tol_cost_rel: 0.0,
                max_iter: 500,
                ..Default::default()
            },
            ..Default::default()
        })
        .unwrap();
        let sol = qn.solve(&p, None).unwrap();
        let e = max_rel_diff(&sol.plan, &exact);
        assert!(
            e < 1e-6,
            "{} L-BFGS rel err {e} {:?}",
            model.name,
            sol.diagnostics
        );
    }
}

#[test]
fn dense_and_block_modes_agree_on_a_separable_cost() {
    let model = di();
    let (x0, r, costs_owned, _) = lq_setup(&model, 4, 10, 0.05);
    let costs: Vec<&dyn PositionCost> =
        costs_owned.iter().map(|c| c as &dyn PositionCost).collect();
    let p = ControlProblem::new(&model, &x0, &r, &costs).unwrap();
    let solve = |hessian| {
        let mut s = Ilqr::new(IlqrOptions {
            hessian,
            max_iter: 3,
            ..Default::default()
        })
        .unwrap();
        s.solve(&p, None).unwrap()
    };
    let (a, b) = (solve(HessianMode::Dense), solve(HessianMode::Blocks));
    assert_eq!(a.diagnostics.iterations, b.diagnostics.iterations);
    assert!(max_rel_diff(&a.plan, &b.plan) < 1e-12);
    // The dense gains are block diagonal and equal the block gains.
    let (ga, gb) = (a.gains.unwrap(), b.gains.unwrap());
    let (n, nx, nu) = (4, 4, 2);
    for k in 0..10 {
        let mut dx = vec![0.0; n * nx];
        for (j, v) in dx.iter_mut().enumerate() {
            *v = (j as f64 + k as f64).sin();
        }
        let (mut ua, mut ub) = (vec![0.0; n * nu], vec![0.0; n * nu]);
        ga.apply(k, &dx, &mut ua);
        gb.apply(k, &dx, &mut ub);
        assert!(max_rel_diff(&ua, &ub) < 1e-10, "step {k}");
    }
}

fn repel_problem_costs(n: usize, t: usize, repel: f64) -> Vec<AttractRepelCost> {
    (0..t)
        .map(|_| AttractRepelCost {
            dim: 2,
            centres: vec![0.1; 2 * n], // every component attracted to (nearly) the same point
            attract: 1.0,
            repel,
            s2: 0.5,
        })
        .collect()
}

#[test]
fn ilqr_on_indefinite_cost_decreases_monotonically_and_restarts() {
    let model = di();
    let n = 4;
    let t = 20;
    let x0: Vec<f64> = lcg(9, n * 4).iter().map(|v| 0.2 * v).collect();
    let owned = repel_problem_costs(n, t, 20.0);
    let costs: Vec<&dyn PositionCost> = owned.iter().map(|c| c as &dyn PositionCost).collect();
    let r = eye(2, 1e-3);
    let p = ControlProblem::new(&model, &x0, &r, &costs).unwrap();
    for hessian in [HessianMode::Dense, HessianMode::Blocks] {
        let mut s = Ilqr::new(IlqrOptions {
            mu0: 0.0, // start unregularised: Q_uu is indefinite, the backward pass must restart
            hessian,
            max_iter: 200,
            ..Default::default()
        })
        .unwrap();
        let sol = s.solve(&p, None).unwrap();
        let d = &sol.diagnostics;
        assert!(d.cholesky_restarts > 0, "{hessian:?}: {d:?}");
        assert!(sol.plan.iter().chain(&sol.states).all(|v| v.is_finite()));
        assert!(d.cost_history.iter().all(|v| v.is_finite()));
        for w in d.cost_history.windows(2) {
            assert!(
                w[1] < w[0],
                "{hessian:?}: not monotone {:?}",
                d.cost_history
            );
        }
        assert!(d.cost_history.len() > 2);
        let last = *d.cost_history.last().unwrap();
        assert!(last < 0.1 * d.cost_history[0], "{hessian:?}: {d:?}");
        if hessian == HessianMode::Dense {
            // The exact Hessian converges to a local minimum; the block approximation ignores the
            // strong coupling here and only converges linearly.
            assert!(d.converged, "{hessian:?}: {d:?}");
            assert!(d.grad_norm <= 1e-6 * d.cost_history[0].abs(), "{d:?}");
        }
        // L-BFGS from the same start reaches a point of no higher cost than iLQR's start.
        let mut qn = QnMpc::new(QnMpcOptions {
            horizon: t,
            ..Default::default()
        })
        .unwrap();
        let q = qn.solve(&p, None).unwrap();
        assert!(q.cost < d.cost_history[0]);
    }
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let model = di();
    let c = QuadraticCost {
        dim: 2,
        centres: vec![0.0; 4],
        w: eye(2, 1.0),
    };
    let costs: Vec<&dyn PositionCost> = vec![&c; 3];
    let x0 = vec![0.0; 8];
    let r = eye(2, 1.0);
    assert!(ControlProblem::new(&model, &x0[..7], &r, &costs).is_err());
    assert!(
        ControlProblem::new(&model, &x0[..4], &r, &costs).is_err(),
        "component count"
    );
    assert!(
        ControlProblem::new(&model, &x0, &[1.0, 2.0, 2.0, 1.0], &costs).is_err(),
        "indefinite R"
    );
    assert!(
        ControlProblem::new(&model, &x0, &[1.0, 0.5, 0.0, 1.0], &costs).is_err(),
        "asymmetric R"
    );
    assert!(
        ControlProblem::new(&model, &x0, &[1.0], &costs).is_err(),
        "R size"
    );
    assert!(
        ControlProblem::new(&model, &x0, &r, &[]).is_err(),
        "empty horizon"
    );
    let mut bad = x0.clone();
    bad[3] = f64::NAN;
    assert!(ControlProblem::new(&model, &bad, &r, &costs).is_err());
    let c3 = QuadraticCost {
        dim: 3,
        centres: vec![0.0; 6],
        w: eye(3, 1.0),
    };
    assert!(ControlProblem::new(&model, &x0, &r, &[&c3 as &dyn PositionCost]).is_err());
    // Solvers on an unvalidated (bad) problem.
    let p = ControlProblem {
        model: &model,
        x0: &x0[..5],
        r: &r,
        costs: &costs,
    };
    assert!(
        Ilqr::new(IlqrOptions::default())
            .unwrap()
            .solve(&p, None)
            .is_err()
    );
    assert!(
        QnMpc::new(QnMpcOptions::default())
            .unwrap()
            .solve(&p, None)
            .is_err()
    );
    let mut ctl = QnMpc::new(QnMpcOptions::default()).unwrap();
    assert!(ctl.control(0, &p).is_err());
    let good = ControlProblem::new(&model, &x0, &r, &costs).unwrap();
    assert!(
        Ilqr::new(IlqrOptions::default())
            .unwrap()
            .solve(&good, Some(&[0.0; 3]))
            .is_err(),
        "plan length"
    );
    assert!(total_cost(&good, &[0.0; 5]).is_err());
    assert!(
        Ilqr::new(IlqrOptions {
            alphas: vec![],
            ..Default::default()
        })
        .is_err()
    );
    assert!(
        Ilqr::new(IlqrOptions {
            delta0: 1.0,
            ..Default::default()
        })
        .is_err()
    );
    assert!(
        QnMpc::new(QnMpcOptions {
            horizon: 0,
            ..Default::default()
        })
        .is_err()
    );
    // A cost that overflows to infinity at the start.
    let huge = QuadraticCost {
        dim: 2,
        centres: vec![1e200; 4],
        w: eye(2, 1e200),
    };
    let hc: Vec<&dyn PositionCost> = vec![&huge; 2];
    let ph = ControlProblem::new(&model, &x0, &r, &hc).unwrap();
    assert!(
        Ilqr::new(IlqrOptions::default())
            .unwrap()
            .solve(&ph, None)
            .is_err()
    );
}

#[test]
fn empty_swarm_is_a_trivial_solution() {
    let model = di();
    let c = QuadraticCost {
        dim: 2,
        centres: vec![],
        w: eye(2, 1.0),
    };
    let costs: Vec<&dyn PositionCost> = vec![&c; 3];
    let p = ControlProblem::new(&model, &[], &[1.0, 0.0, 0.0, 1.0], &costs).unwrap();
    let s = Ilqr::new(IlqrOptions::default())
        .unwrap()
        .solve(&p, None)
        .unwrap();
    assert!(s.plan.is_empty() && s.diagnostics.converged);
    let mut q = QnMpc::new(QnMpcOptions::default()).unwrap();
    let o = q.control(0, &p).unwrap();
    assert!(o.controls.is_empty());
}

#[test]
fn solves_are_bit_identical() {
    let model = di();
    let n = 4;
    let x0: Vec<f64> = lcg(9, n * 4).iter().map(|v| 0.2 * v).collect();
    let owned = repel_problem_costs(n, 15, 5.0);
    let costs: Vec<&dyn PositionCost> = owned.iter().map(|c| c as &dyn PositionCost).collect();
    let r = eye(2, 1e-3);
    let p = ControlProblem::new(&model, &x0, &r, &costs).unwrap();
    for hessian in [HessianMode::Dense, HessianMode::Blocks] {
        let o = IlqrOptions {
            hessian,
            ..Default::default()
        };
        let a = Ilqr::new(o.clone()).unwrap().solve(&p, None).unwrap();
        let mut reused = Ilqr::new(o).unwrap();
        reused.solve(&p, None).unwrap();
        let b = reused.solve(&p, None).unwrap(); // a reused workspace changes nothing
        assert_eq!(a, b);
    }
    let o = QnMpcOptions {
        horizon: 15,
        ..Default::default()
    };
    let a = QnMpc::new(o.clone()).unwrap().solve(&p, None).unwrap();
    let mut q = QnMpc::new(o).unwrap();
    q.solve(&p, None).unwrap();
    assert_eq!(a, q.solve(&p, None).unwrap());
}

/// Runs a controller for `ticks` ticks on the LQ tracking problem with `n_at(tick)` components,
/// returning every output; the state is propagated with the returned next state.
fn run_ticks(
    ctl: &mut dyn TickController,
    ticks: std::ops::Range<u64>,
    x: &mut Vec<f64>,
    t_total: usize,
) -> Vec<ControllerOutput> {
    let model = di();
    let n = x.len() / 4;
    let owned = repel_problem_costs(n, t_total, 1.0);
    let costs: Vec<&dyn PositionCost> = owned.iter().map(|c| c as &dyn PositionCost).collect();
    let r = eye(2, 1e-3);
    let mut outs = Vec::new();
    for tick in ticks {
        let p = ControlProblem::new(&model, x, &r, &costs[tick as usize..]).unwrap();
        let out = ctl.control(tick, &p).unwrap();
        *x = out.next_state.clone();
        outs.push(out);
    }
    outs
}

#[test]
fn whole_horizon_follows_the_plan_and_resolves_on_count_change() {
    let t = 12;
    let mut ctl = IlqrController::new(
        Ilqr::new(IlqrOptions::default()).unwrap(),
        IlqrMode::WholeHorizon,
    )
    .unwrap();
    let mut x: Vec<f64> = lcg(4, 3 * 4).iter().map(|v| 0.3 * v).collect();
    let x_start = x.clone();
    let outs = run_ticks(&mut ctl, 0..6, &mut x, t);
    assert!(outs[0].solved && outs[1..].iter().all(|o| !o.solved));
    // Without disturbances the closed loop reproduces the plan exactly (dx = 0).
    let snap = ctl.snapshot();
    let (_, sol) = snap.plan.as_ref().unwrap();
    let dims = sol.dims;
    let s = dims.n * dims.nx;
    assert_eq!(&sol.states[6 * s..7 * s], &x[..]);
    // A disturbance is corrected by the feedback gains: the control differs from the plan.
    let mut xd = x.clone();
    xd[0] += 0.05;
    let model = di();
    let owned = repel_problem_costs(3, t, 1.0);
    let costs: Vec<&dyn PositionCost> = owned.iter().map(|c| c as &dyn PositionCost).collect();
    let r = eye(2, 1e-3);
    let p = ControlProblem::new(&model, &xd, &r, &costs[6..]).unwrap();
    let out = ctl.control(6, &p).unwrap();
    assert!(!out.solved);
    let m = dims.n * dims.nu;
    assert!(out.controls != sol.plan[6 * m..7 * m]);
    // Component count changes: re-solve.
    let mut x4 = x_start[..8].to_vec();
    let outs = run_ticks(&mut ctl, 7..8, &mut x4, t);
    assert!(outs[0].solved);
}

#[test]
fn snapshot_restore_continues_bit_for_bit() {
    let t = 10;
    let make: Vec<Box<dyn Fn() -> Box<dyn TickController>>> = vec![
        Box::new(|| {
            Box::new(
                QnMpc::new(QnMpcOptions {
                    horizon: 3,
                    warm_start: WarmStart::Shift,
                    ..Default::default()
                })
                .unwrap(),
            )
        }),
        Box::new(|| {
            Box::new(
                IlqrController::new(
                    Ilqr::new(IlqrOptions::default()).unwrap(),
                    IlqrMode::Receding { horizon: 4 },
                )
                .unwrap(),
            )
        }),
        Box::new(|| {
            Box::new(
                IlqrController::new(
                    Ilqr::new(IlqrOptions {
                        hessian: HessianMode::Blocks,
                        ..Default::default()
                    })
                    .unwrap(),
                    IlqrMode::WholeHorizon,
                )
                .unwrap(),
            )
        }),
    ];
    for mk in &make {
        let x_init: Vec<f64> = lcg(8, 3 * 4).iter().map(|v| 0.3 * v).collect();
        // Uninterrupted run.
        let mut a = mk();
        let mut xa = x_init.clone();
        let full = run_ticks(a.as_mut(), 0..t as u64, &mut xa, t);
        // Run to tick 4, snapshot (through JSON-free clone), "crash", restore into a fresh controller.
        let mut b = mk();
        let mut xb = x_init.clone();
        let first = run_ticks(b.as_mut(), 0..4, &mut xb, t);
        let snap = b.snapshot();
        drop(b);
        let mut c = mk();
        c.restore(snap);
        let rest = run_ticks(c.as_mut(), 4..t as u64, &mut xb, t);
        assert_eq!(full[..4], first[..]);
        assert_eq!(full[4..], rest[..]);
        assert_eq!(xa, xb);
    }
}

#[test]
fn receding_warm_start_shifts_the_plan() {
    let dims = Dims {
        n: 1,
        nx: 4,
        nu: 2,
        d: 2,
        t: 3,
    };
    let state = ControllerState {
        plan: Some((
            3,
            Solution {
                dims,
                plan: vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
                states: vec![0.0; 16],
                gains: None,
                cost: 0.0,
                diagnostics: Diagnostics::empty(None),
            },
        )),
        pairing: None,
    };
    let dims = Dims {
        n: 1,
        nx: 4,
        nu: 2,
        d: 2,
        t: 3,
    };
    assert_eq!(
        receding::shifted_plan(&state, 4, &dims).unwrap(),
        vec![3.0, 4.0, 5.0, 6.0, 0.0, 0.0]
    );
    assert_eq!(
        receding::shifted_plan(&state, 5, &dims).unwrap(),
        vec![5.0, 6.0, 0.0, 0.0, 0.0, 0.0]
    );
    assert!(receding::shifted_plan(&state, 2, &dims).is_none());
    let d2 = Dims { n: 2, ..dims };
    assert!(receding::shifted_plan(&state, 4, &d2).is_none());
}

/// The parallel paths (the steps' costs and derivatives over rayon, the per-component backward
/// pass) give the same solutions bit for bit on 1, 2 and 3 threads, in both Hessian modes and for
/// QN-MPC, on problems large enough to split (48 and 24 components, 12 steps, indefinite Hessians).
#[test]
fn solves_are_identical_on_any_number_of_threads() {
    let model = cw();
    let (n, t) = (48, 12);
    let x0: Vec<f64> = lcg(21, n * 6)
        .iter()
        .enumerate()
        .map(|(i, v)| if i % 6 < 3 { 2.0 * v } else { 1e-3 * v })
        .collect();
    let owned: Vec<AttractRepelCost> = (0..t)
        .map(|k| repel_cost(3, n, 100 + k as u64, 0.8))
        .collect();
    let costs: Vec<&dyn PositionCost> = owned.iter().map(|c| c as &dyn PositionCost).collect();
    let r = eye(3, 1e4);
    let p = ControlProblem::new(&model, &x0, &r, &costs).unwrap();
    // The dense mode on the first 24 components (two tasks of steps; its backward pass is serial).
    let owned24: Vec<AttractRepelCost> = (0..t)
        .map(|k| repel_cost(3, 24, 100 + k as u64, 0.8))
        .collect();
    let costs24: Vec<&dyn PositionCost> = owned24.iter().map(|c| c as &dyn PositionCost).collect();
    let p24 = ControlProblem::new(&model, &x0[..24 * 6], &r, &costs24).unwrap();
    let solve_all = || {
        let mut out = Vec::new();
        for (hessian, p, max_iter) in [(HessianMode::Blocks, &p, 8), (HessianMode::Dense, &p24, 3)]
        {
            let o = IlqrOptions {
                hessian,
                max_iter,
                ..Default::default()
            };
            out.push(Ilqr::new(o).unwrap().solve(p, None).unwrap());
        }
        let q = QnMpcOptions {
            horizon: t,
            ..Default::default()
        };
        out.push(QnMpc::new(q).unwrap().solve(&p, None).unwrap());
        out
    };
    let on = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(solve_all)
    };
    let one = on(1);
    assert!(
        one[0].diagnostics.iterations > 1,
        "{:?}",
        one[0].diagnostics
    );
    for threads in [2, 3] {
        let other = on(threads);
        for (a, b) in one.iter().zip(&other) {
            assert_eq!(a, b, "{threads} threads");
            let bits = |s: &Solution| s.plan.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(a), bits(b));
        }
    }
}

#[test]
fn the_cheapest_start_is_taken_and_the_result_equals_a_solve_from_it() {
    let model = di();
    let n = 4;
    let t = 12;
    let x0: Vec<f64> = lcg(9, n * 4).iter().map(|v| 0.2 * v).collect();
    let owned = repel_problem_costs(n, t, 5.0);
    let costs: Vec<&dyn PositionCost> = owned.iter().map(|c| c as &dyn PositionCost).collect();
    let r = eye(2, 1e-3);
    let p = ControlProblem::new(&model, &x0, &r, &costs).unwrap();
    let a: Vec<f64> = lcg(4, t * n * 2).iter().map(|v| 2.0 * v).collect();
    let b: Vec<f64> = lcg(5, t * n * 2).iter().map(|v| 2.0 * v).collect();
    let (ca, cb) = (total_cost(&p, &a).unwrap(), total_cost(&p, &b).unwrap());
    assert_ne!(ca, cb);
    let (good, bad) = if ca < cb { (a, b) } else { (b, a) };
    for hessian in [HessianMode::Dense, HessianMode::Blocks] {
        let o = IlqrOptions {
            hessian,
            max_iter: 5,
            ..Default::default()
        };
        let alone = Ilqr::new(o.clone())
            .unwrap()
            .solve(&p, Some(&good))
            .unwrap();
        for starts in [[&bad[..], &good[..]], [&good[..], &bad[..]]] {
            let mut s = Ilqr::new(o.clone()).unwrap();
            let got = s.solve_from_cheapest(&p, &starts).unwrap();
            assert_eq!(got.plan, alone.plan, "{hessian:?}");
            assert_eq!(got.diagnostics.cost_history, alone.diagnostics.cost_history);
            assert_eq!(
                got.diagnostics.evaluations,
                alone.diagnostics.evaluations + 1
            );
        }
        // A start that is not finite is an error, not a candidate.
        let nan = vec![f64::NAN; t * n * 2];
        let err = Ilqr::new(o.clone())
            .unwrap()
            .solve_from_cheapest(&p, &[&good, &nan])
            .unwrap_err();
        assert!(err.to_string().contains("control plan"), "{err}");
        // The QN-MPC controller picks the same way.
        let mut q = QnMpc::new(QnMpcOptions {
            horizon: t,
            ..Default::default()
        })
        .unwrap();
        let qa = q.control_from(0, &p, &[&good]).unwrap();
        let qb = q.control_from(0, &p, &[&bad, &good]).unwrap();
        assert_eq!(qa, qb);
    }
}

#[test]
fn a_spent_budget_without_gains_refresh_changes_only_the_gains() {
    let model = di();
    let n = 4;
    let x0: Vec<f64> = lcg(9, n * 4).iter().map(|v| 0.2 * v).collect();
    let owned = repel_problem_costs(n, 15, 5.0);
    let costs: Vec<&dyn PositionCost> = owned.iter().map(|c| c as &dyn PositionCost).collect();
    let r = eye(2, 1e-3);
    let p = ControlProblem::new(&model, &x0, &r, &costs).unwrap();
    for hessian in [HessianMode::Dense, HessianMode::Blocks] {
        let o = IlqrOptions {
            hessian,
            max_iter: 3,
            ..Default::default()
        };
        let full = Ilqr::new(o.clone()).unwrap().solve(&p, None).unwrap();
        let lean = Ilqr::new(IlqrOptions {
            refresh_gains: false,
            ..o
        })
        .unwrap()
        .solve(&p, None)
        .unwrap();
        assert_eq!(full.diagnostics.iterations, 3, "{:?}", full.diagnostics);
        assert_eq!(lean.plan, full.plan);
        assert_eq!(lean.states, full.states);
        assert_eq!(lean.cost, full.cost);
        assert_eq!(lean.diagnostics.cost_history, full.diagnostics.cost_history);
        assert!(lean.diagnostics.grad_norm.is_finite());
    }
}

mod ilqr;
mod lbfgs;
mod riccati;
