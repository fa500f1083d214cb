use rfs::control::lbfgs::*;
use rfs::linalg::slice::dot;

fn rosenbrock(x: &[f64], g: &mut [f64]) -> f64 {
    let n = x.len();
    let mut f = 0.0;
    g.iter_mut().for_each(|v| *v = 0.0);
    for i in 0..n - 1 {
        let a = x[i + 1] - x[i] * x[i];
        let b = 1.0 - x[i];
        f += 100.0 * a * a + b * b;
        g[i] += -400.0 * x[i] * a - 2.0 * b;
        g[i + 1] += 200.0 * a;
    }
    f
}

#[test]
fn rosenbrock_2d_and_10d() {
    for n in [2, 10] {
        let mut x: Vec<f64> = (0..n)
            .map(|i| if i % 2 == 0 { -1.2 } else { 1.0 })
            .collect();
        let opts = LbfgsOptions {
            max_iter: 500,
            tol_grad_rel: 1e-10,
            tol_cost_rel: 0.0,
            ..Default::default()
        };
        let mut ws = LbfgsWorkspace::new();
        let rep = minimize(&mut rosenbrock, &mut x, None, &opts, &mut ws);
        assert!(rep.reason.is_converged(), "{n}: {rep:?}");
        for v in &x {
            assert!((v - 1.0).abs() < 1e-6, "{n}: {x:?} {rep:?}");
        }
        // Monotone decrease.
        for w in rep.history.windows(2) {
            assert!(w[1] <= w[0]);
        }
    }
}

#[test]
fn line_search_satisfies_strong_wolfe() {
    let opts = LbfgsOptions::default();
    let mut ws = LbfgsWorkspace::new();
    // Several starting points, directions (steepest descent) and first trials far too short
    // (extrapolation) or far too long (zoom).
    for (x, a0) in [
        (vec![-1.2, 1.0], 1.0),
        (vec![-1.2, 1.0], 1e-6),
        (vec![0.5, -0.3], 10.0),
        (vec![2.0, 2.0], 1e-3),
        (vec![0.0, 0.0], 100.0),
    ] {
        let mut g0 = vec![0.0; 2];
        let f0 = rosenbrock(&x, &mut g0);
        let d: Vec<f64> = g0.iter().map(|v| -v).collect();
        let r = line_search(&mut rosenbrock, &x, f0, &g0, &d, a0, &opts, &mut ws);
        assert_eq!(r.status, LineSearchStatus::StrongWolfe, "{x:?} {a0}: {r:?}");
        let (xa, ga) = ws.point();
        let mut g = vec![0.0; 2];
        let f = rosenbrock(xa, &mut g);
        assert_eq!(f, r.f);
        assert_eq!(g, ga);
        for i in 0..2 {
            assert_eq!(xa[i], x[i] + r.alpha * d[i]);
        }
        let dphi0 = dot(&g0, &d);
        assert!(f <= f0 + opts.c1 * r.alpha * dphi0, "Armijo");
        assert!(dot(&g, &d).abs() <= opts.c2 * dphi0.abs(), "curvature");
    }
}

#[test]
fn badly_scaled_quadratic_with_diagonal_preconditioner() {
    // f = sum_i 0.5 h_i (x_i - c_i)^2 with h from 1e-6 to 1e2: the scaled start solves it fast.
    let h = [1e-6, 1e-4, 1.0, 1e2];
    let c = [1e4, -3e3, 2.0, 0.01];
    let mut f = |x: &[f64], g: &mut [f64]| {
        let mut v = 0.0;
        for i in 0..4 {
            g[i] = h[i] * (x[i] - c[i]);
            v += 0.5 * h[i] * (x[i] - c[i]).powi(2);
        }
        v
    };
    let inv: Vec<f64> = h.iter().map(|v| 1.0 / v).collect();
    let mut x = vec![0.0; 4];
    let mut ws = LbfgsWorkspace::new();
    let rep = minimize(
        &mut f,
        &mut x,
        Some(&inv),
        &LbfgsOptions::default(),
        &mut ws,
    );
    assert!(rep.reason.is_converged(), "{rep:?}");
    assert!(rep.iterations <= 3, "{rep:?}");
    for i in 0..4 {
        assert!((x[i] - c[i]).abs() <= 1e-6 * c[i].abs(), "{x:?}");
    }
}
