//! Property tests of the distances on random mixtures (public API only): non-negativity, symmetry,
//! translation invariance, scale invariance of Cauchy-Schwarz; the grid and cut-off against the exact
//! all-pairs sums on larger mixtures; the authors' Case 1 cost.

use proptest::prelude::*;
use rfs::Mixture;
use rfs::cost::PositionCost;
use rfs::distance::{self, DistanceCost, DistanceKind, DistanceSpec, EvalOptions, GridPolicy};

/// Builds a `d`-dimensional mixture from raw draws: weights in (0.2, 2), means in the box, covariances
/// `B B^T + 0.2 I` (or one shared such matrix).
fn mixture(d: usize, weights: &[f64], means: &[f64], bs: &[f64], shared: bool) -> Mixture {
    let mut m = Mixture::new(d).unwrap();
    for (i, &w) in weights.iter().enumerate() {
        let k = if shared { 0 } else { i };
        let b = &bs[k * d * d..(k + 1) * d * d];
        let mut cov = vec![0.0; d * d];
        for r in 0..d {
            for c in 0..d {
                cov[r * d + c] = (0..d).map(|t| b[r * d + t] * b[c * d + t]).sum::<f64>()
                    + if r == c { 0.2 } else { 0.0 };
            }
        }
        m.push(w, &means[i * d..(i + 1) * d], &cov).unwrap();
    }
    m
}

prop_compose! {
    fn arb_mixture(d: usize, max_n: usize)(n in 1..=max_n, shared in any::<bool>())
        (weights in prop::collection::vec(0.2..2.0f64, n),
         means in prop::collection::vec(-3.0..3.0f64, n * d),
         bs in prop::collection::vec(-0.8..0.8f64, n * d * d),
         shared in Just(shared)) -> Mixture {
        mixture(d, &weights, &means, &bs, shared)
    }
}

fn pair(max_n: usize) -> impl Strategy<Value = (Mixture, Mixture)> {
    (1usize..=4).prop_flat_map(move |d| (arb_mixture(d, max_n), arb_mixture(d, max_n)))
}

fn shifted(m: &Mixture, t: &[f64]) -> Mixture {
    let mut m = m.clone();
    let d = m.dim();
    for (k, v) in m.means_mut().iter_mut().enumerate() {
        *v += t[k % d];
    }
    m
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, ..ProptestConfig::default() })]

    #[test]
    fn l2_is_non_negative((f, g) in pair(6)) {
        let v = distance::value(&DistanceSpec::l2(), &f, &g).unwrap();
        let scale = distance::value(&DistanceSpec::l2(), &f, &shifted(&f, &[1e3; 4])).unwrap();
        prop_assert!(v >= -1e-12 * scale, "L2 {v}");
    }

    #[test]
    fn cs_is_non_negative_symmetric_and_scale_invariant((f, g) in pair(6), c in 0.1..10.0f64) {
        let cs = DistanceSpec::cauchy_schwarz();
        let a = distance::value(&cs, &f, &g).unwrap();
        let b = distance::value(&cs, &g, &f).unwrap();
        prop_assert!(a >= -1e-12, "CS {a}");
        prop_assert!((a - b).abs() <= 1e-10 * (1.0 + a.abs()), "CS {a} vs {b}");
        let mut fc = f.clone();
        fc.weights_mut().iter_mut().for_each(|w| *w *= c);
        let s = distance::value(&cs, &fc, &g).unwrap();
        prop_assert!((a - s).abs() <= 1e-10 * (1.0 + a.abs()), "CS {a} vs scaled {s}");
        let mut gc = f.clone();
        gc.weights_mut().iter_mut().for_each(|w| *w *= c);
        prop_assert!(distance::value(&cs, &f, &gc).unwrap().abs() < 1e-10);
    }

    #[test]
    fn all_kinds_are_translation_invariant((f, g) in pair(5), t in prop::collection::vec(-50.0..50.0f64, 4)) {
        for spec in [DistanceSpec::l2(), DistanceSpec::cauchy_schwarz(), DistanceSpec::l2_mod(2.0, 0.3)] {
            let a = distance::value(&spec, &f, &g).unwrap();
            let b = distance::value(&spec, &shifted(&f, &t), &shifted(&g, &t)).unwrap();
            prop_assert!((a - b).abs() <= 1e-9 * (1.0 + a.abs()), "{:?}: {a} vs {b}", spec.kind);
        }
    }

    #[test]
    fn l2_and_its_gradient_vanish_at_the_target(g in (1usize..=4).prop_flat_map(|d| arb_mixture(d, 6))) {
        let (v, grad) = distance::gradient(&DistanceSpec::l2(), &g, &g).unwrap();
        prop_assert!(v.abs() < 1e-12, "{v}");
        prop_assert!(grad.iter().all(|x| x.abs() < 1e-11), "{grad:?}");
    }
}

/// Random 3-D components in a cube of side `side`, P = 0.25 I or per-component.
fn spread(n: usize, side: f64, seed: u64, general: bool) -> Mixture {
    let mut s = seed;
    let mut next = move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut m = Mixture::new(3).unwrap();
    for _ in 0..n {
        let mean = [next() * side, next() * side, next() * side];
        let a = 0.15 + 0.3 * next();
        let cov = if general {
            [a, 0.05, 0.0, 0.05, 0.3, 0.02, 0.0, 0.02, 0.2]
        } else {
            [0.25, 0.0, 0.0, 0.0, 0.25, 0.0, 0.0, 0.0, 0.25]
        };
        m.push(0.5 + next(), &mean, &cov).unwrap();
    }
    m
}

#[test]
fn grid_and_cut_off_match_all_pairs_on_large_mixtures() {
    for general in [false, true] {
        let f = spread(700, 60.0, 1, general);
        let g = spread(600, 60.0, 2, general);
        for spec in [
            DistanceSpec::paper_cw(),
            DistanceSpec::l2(),
            DistanceSpec::cauchy_schwarz(),
        ] {
            let exact = EvalOptions {
                grid: GridPolicy::Never,
                q_cut: f64::INFINITY,
                ..EvalOptions::default()
            };
            let fast = DistanceCost::new(&spec, &f, &g).unwrap();
            let slow = DistanceCost::with_options(&spec, f.weights(), f.covs(), &g, exact).unwrap();
            if spec.kind != DistanceKind::CauchySchwarz && !general {
                assert!(fast.strategy().cross_grid, "{:?}", fast.strategy());
            }
            let nd = f.means().len();
            let (mut g1, mut g2) = (vec![0.0; nd], vec![0.0; nd]);
            let v1 = fast.value_grad(f.means(), &mut g1);
            let v2 = slow.value_grad(f.means(), &mut g2);
            assert!(
                (v1 - v2).abs() <= 1e-13 * (1.0 + v2.abs()),
                "{:?}: {v1} vs {v2}",
                spec.kind
            );
            let scale = 1.0 + g2.iter().fold(0.0f64, |a, x| a.max(x.abs()));
            for (a, b) in g1.iter().zip(&g2) {
                assert!(
                    (a - b).abs() <= 1e-13 * scale,
                    "{:?}: {a} vs {b}",
                    spec.kind
                );
            }
            let (mut h1, mut h2) = (vec![0.0; nd * 3], vec![0.0; nd * 3]);
            fast.hess_blocks(f.means(), &mut h1);
            slow.hess_blocks(f.means(), &mut h2);
            let scale = 1.0 + h2.iter().fold(0.0f64, |a, x| a.max(x.abs()));
            for (a, b) in h1.iter().zip(&h2) {
                assert!(
                    (a - b).abs() <= 1e-12 * scale,
                    "{:?}: {a} vs {b}",
                    spec.kind
                );
            }
        }
    }
}

#[test]
fn case1_gradient_descent_reaches_the_targets() {
    // The authors' Case 1 cost from (+-3, +-3): plain gradient descent on the positions converges to
    // the targets (+-1, +-1), with the small inward offset of the log term.
    let p = [0.25, 0.0, 0.0, 0.25];
    let f =
        Mixture::with_shared_cov(2, &[1.0; 4], &[3., 3., -3., 3., -3., -3., 3., -3.], &p).unwrap();
    let g =
        Mixture::with_shared_cov(2, &[1.0; 4], &[1., 1., -1., 1., -1., -1., 1., -1.], &p).unwrap();
    let cost = DistanceCost::new(&DistanceSpec::paper_acceleration(), &f, &g).unwrap();
    let mut x = f.means().to_vec();
    let mut grad = vec![0.0; 8];
    for _ in 0..20_000 {
        cost.value_grad(&x, &mut grad);
        for (xi, gi) in x.iter_mut().zip(&grad) {
            *xi -= 1e-3 * gi;
        }
    }
    for (xi, ti) in x.iter().zip(g.means()) {
        assert!((xi - ti).abs() < 0.1, "{x:?}");
    }
    cost.value_grad(&x, &mut grad);
    assert!(grad.iter().all(|v| v.abs() < 1e-6), "{grad:?}");
}
