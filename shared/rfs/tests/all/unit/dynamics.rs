use nalgebra::DMatrix;
use rfs::dynamics::*;

fn max_abs(m: &DMatrix<f64>) -> f64 {
    m.iter().fold(0.0_f64, |a, v| a.max(v.abs()))
}

#[test]
fn double_integrator_matches_closed_form() {
    for dt in [0.008, 0.5, 3.0] {
        let m = double_integrator(dt).unwrap();
        let mut a = DMatrix::identity(4, 4);
        a[(0, 2)] = dt;
        a[(1, 3)] = dt;
        let mut b = DMatrix::zeros(4, 2);
        b[(0, 0)] = 0.5 * dt * dt;
        b[(1, 1)] = 0.5 * dt * dt;
        b[(2, 0)] = dt;
        b[(3, 1)] = dt;
        assert!(max_abs(&(&m.a - a)) < 1e-13, "A at dt {dt}");
        assert!(max_abs(&(&m.b - b)) < 1e-13, "B at dt {dt}");
    }
}

#[test]
fn cw_matches_closed_form_transition() {
    let n = 0.00110678;
    for dt in [1.0, 30.0, 600.0] {
        let m = clohessy_wiltshire(n, dt).unwrap();
        let phi = cw_state_transition(n, dt);
        assert!(
            max_abs(&(&m.a - &phi)) < 1e-10,
            "A at dt {dt}: {}",
            max_abs(&(&m.a - &phi))
        );
        // B = integral_0^dt Phi(s) B_c ds: the velocity columns of Phi integrated, by Simpson's rule.
        let k = 2000;
        let h = dt / k as f64;
        let mut bint = DMatrix::zeros(6, 3);
        for j in 0..=k {
            let w = if j == 0 || j == k {
                1.0
            } else if j % 2 == 1 {
                4.0
            } else {
                2.0
            };
            let p = cw_state_transition(n, dt - j as f64 * h);
            bint += p.columns(3, 3) * (w * h / 3.0);
        }
        let rel = max_abs(&(&m.b - &bint)) / max_abs(&bint);
        assert!(rel < 1e-10, "B at dt {dt}: rel err {rel}");
    }
}

#[test]
fn cw_drift_free_orbit_stays_bounded() {
    // x0 with vy = -2 n x is the drift-free CW condition: y does not run away over an orbit.
    let n = 0.00113;
    let m = clohessy_wiltshire(n, 30.0).unwrap();
    let mut x = vec![1.0, 0.0, 0.0, 0.0, -2.0 * n, 0.0];
    let steps = (2.0 * std::f64::consts::PI / n / 30.0).round() as usize;
    for _ in 0..steps {
        x = m.step(&x, &[0.0; 3]);
    }
    assert!(x[1].abs() < 0.1, "along-track drift {}", x[1]);
    assert!((x[0] - 1.0).abs() < 0.1);
}

#[test]
fn mean_motion_of_leo() {
    let n = mean_motion(3.986004418e14, 6_778_137.0).unwrap();
    assert!((n - 0.00113).abs() < 1e-5, "{n}");
    assert!(mean_motion(-1.0, 1.0).is_err());
}

#[test]
fn covariance_propagation() {
    let m = double_integrator(1.0).unwrap();
    let p: Vec<f64> = DMatrix::<f64>::identity(4, 4).iter().copied().collect();
    let q = vec![0.0; 16];
    let p1 = m.propagate_cov(&p, &q);
    // Position variance grows by dt^2 * velocity variance.
    assert!((p1[0] - 2.0).abs() < 1e-14);
    assert!((p1[2] - 1.0).abs() < 1e-14);
}

#[test]
fn over_steps_is_the_model_applied_m_times() {
    let n = 0.00110678;
    let m1 = clohessy_wiltshire(n, 10.0).unwrap();
    let q = DMatrix::from_fn(
        6,
        6,
        |r, c| if r == c { 1e-3 * (r + 1) as f64 } else { 0.0 },
    );
    for m in [0u64, 1, 2, 5, 13] {
        let (mm, qm) = m1.over_steps(m, &q).unwrap();
        // Step by step: x' = A x + B u, P' = A P A^T + Q, m times.
        let (mut a, mut b, mut p) = (
            DMatrix::<f64>::identity(6, 6),
            DMatrix::<f64>::zeros(6, 3),
            DMatrix::<f64>::zeros(6, 6),
        );
        for _ in 0..m {
            a = &m1.a * a;
            b = &m1.a * b + &m1.b;
            p = &m1.a * p * m1.a.transpose() + &q;
        }
        assert!(max_abs(&(&mm.a - &a)) < 1e-12, "A^{m}");
        assert!(
            max_abs(&(&mm.b - &b)) < 1e-9 * max_abs(&b).max(1.0),
            "B over {m}"
        );
        assert!(
            max_abs(&(&qm - &p)) < 1e-9 * max_abs(&p).max(1.0),
            "Q over {m}"
        );
        // And the closed-form CW transition over m dt.
        if m > 0 {
            let phi = cw_state_transition(n, 10.0 * m as f64);
            assert!(max_abs(&(&mm.a - &phi)) < 1e-9, "Phi({m} dt)");
        }
        assert_eq!(mm.dt, 10.0 * m as f64);
    }
    assert!(m1.over_steps(2, &DMatrix::zeros(4, 4)).is_err());
}

#[test]
fn zoh_rejects_bad_input() {
    let (ac, bc) = double_integrator_continuous();
    assert!(zoh(&ac, &bc, 0.0).is_err());
    assert!(zoh(&ac, &DMatrix::zeros(3, 2), 1.0).is_err());
}
