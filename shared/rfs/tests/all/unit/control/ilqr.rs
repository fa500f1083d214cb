//! iLQR's unit tests: the per-block backward pass equals the sequential one bit for bit, and the expected reduction is exact on a linear-quadratic problem.

use rfs::control::problem::ControlProblem;

use rfs::control::ilqr::*;
use rfs::cost::{PositionCost, QuadraticCost};
use rfs::dynamics::double_integrator;

/// The parallel per-component backward pass gives the sequential group-by-group pass's
/// gains, feedforward and expected reduction bit for bit (on an indefinite cost, at a mu where
/// it factors and at one where it does not).
#[test]
fn blocks_backward_matches_the_sequential_pass_bit_for_bit() {
    use rfs::control::testcost::AttractRepelCost;
    let model = rfs::dynamics::clohessy_wiltshire(0.00110678, 30.0).unwrap();
    let (n, t) = (40, 6);
    let owned: Vec<AttractRepelCost> = (0..t)
        .map(|k| AttractRepelCost {
            dim: 3,
            centres: (0..n * 3)
                .map(|i| ((i * 7 + k) % 11) as f64 * 0.3)
                .collect(),
            attract: 1.0,
            repel: 2.0,
            s2: 0.5,
        })
        .collect();
    let costs: Vec<&dyn PositionCost> = owned.iter().map(|c| c as &dyn PositionCost).collect();
    let x0: Vec<f64> = (0..n * 6).map(|i| ((i * 13) % 17) as f64 * 0.1).collect();
    let r = [1e4, 0.0, 0.0, 0.0, 1e4, 0.0, 0.0, 0.0, 1e4];
    let p = ControlProblem::new(&model, &x0, &r, &costs).unwrap();
    let mut s = Ilqr::new(IlqrOptions {
        hessian: HessianMode::Blocks,
        ..Default::default()
    })
    .unwrap();
    let w = &mut s.work;
    let dims = w.ev.prepare(&p).unwrap();
    w.size(dims, 1);
    for (i, v) in w.u.iter_mut().enumerate() {
        *v = 1e-4 * (i as f64 * 0.37).sin();
    }
    w.forward(&p, 0.0, false);
    std::mem::swap(&mut w.u, &mut w.u_new);
    std::mem::swap(&mut w.x, &mut w.x_new);
    w.derivatives(&p, 1);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(3)
        .build()
        .unwrap();
    let mut factored = 0;
    for mu in [0.0, 1e-3, 10.0, 1e6] {
        let par = pool.install(|| w.backward(dims, 1, mu));
        let (gains, kff) = (w.gains.clone(), w.kff.clone());
        let seq = w.backward_grouped(dims, 1, mu);
        assert_eq!(par.is_some(), seq.is_some(), "mu {mu}");
        if let (Some(a), Some(b)) = (par, seq) {
            factored += 1;
            assert_eq!(
                (a.0.to_bits(), a.1.to_bits()),
                (b.0.to_bits(), b.1.to_bits())
            );
            assert_eq!(gains, w.gains, "mu {mu}");
            assert_eq!(kff, w.kff, "mu {mu}");
        }
    }
    assert!(factored >= 1);
}

/// On a linear-quadratic problem with mu = 0 the quadratic model of DDP is exact, so the
/// predicted reduction `-(alpha dV_1 + alpha^2 dV_2)` equals the actual one for every alpha.
#[test]
fn expected_reduction_is_exact_on_lq() {
    let model = double_integrator(0.1).unwrap();
    let c: Vec<QuadraticCost> = (0..5)
        .map(|k| QuadraticCost {
            dim: 2,
            centres: vec![1.0 + k as f64, -0.5, 0.3, 2.0 - k as f64 * 0.2],
            w: vec![2.0, 0.3, 0.3, 1.0],
        })
        .collect();
    let costs: Vec<&dyn PositionCost> = c.iter().map(|c| c as &dyn PositionCost).collect();
    let x0 = [0.1, 0.2, -0.3, 0.4, -1.0, 0.5, 0.2, 0.0];
    let r = [0.05, 0.01, 0.01, 0.04];
    let p = ControlProblem::new(&model, &x0, &r, &costs).unwrap();
    for (hessian, group) in [(HessianMode::Dense, 2), (HessianMode::Blocks, 1)] {
        let mut s = Ilqr::new(IlqrOptions {
            hessian,
            ..Default::default()
        })
        .unwrap();
        let w = &mut s.work;
        let dims = w.ev.prepare(&p).unwrap();
        w.size(dims, group);
        // A non-zero nominal plan.
        for (i, v) in w.u.iter_mut().enumerate() {
            *v = (i as f64 * 0.7).sin();
        }
        let j0 = w.forward(&p, 0.0, false);
        std::mem::swap(&mut w.u, &mut w.u_new);
        std::mem::swap(&mut w.x, &mut w.x_new);
        w.derivatives(&p, group);
        let (dv1, dv2) = w.backward(dims, group, 0.0).unwrap();
        assert!(dv1 < 0.0 && dv2 > 0.0);
        for alpha in [1.0, 0.5, 0.1] {
            let j = w.forward(&p, alpha, true);
            let expected = -(alpha * dv1 + alpha * alpha * dv2);
            let actual = j0 - j;
            assert!(
                (expected - actual).abs() <= 1e-9 * j0.abs(),
                "{hessian:?} alpha {alpha}: expected {expected}, actual {actual}"
            );
        }
    }
}
