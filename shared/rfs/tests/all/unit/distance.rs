//! Unit tests: values against a naive reference (nalgebra Cholesky, log-sum-exp), gradients and
//! Hessians against central finite differences, fast paths against the general code.

use rfs::error::RfsError;
use rfs::mixture::Mixture;

use rfs::cost::PositionCost;
use rfs::distance::*;
use rfs::gaussian::{cholesky, ln_normal, ln_sum_exp};

/// SplitMix64: deterministic test randomness.
pub(super) struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// A random SPD matrix `B B^T + floor I` with entries of `B` in `[-scale, scale]`.
pub(super) fn rand_spd(rng: &mut Rng, d: usize, scale: f64, floor: f64) -> Vec<f64> {
    let b: Vec<f64> = (0..d * d).map(|_| rng.uniform(-scale, scale)).collect();
    let mut a = vec![0.0; d * d];
    for r in 0..d {
        for c in 0..d {
            a[r * d + c] = (0..d).map(|k| b[r * d + k] * b[c * d + k]).sum::<f64>()
                + if r == c { floor } else { 0.0 };
        }
    }
    a
}

/// Covariance layouts of a random mixture.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Covs {
    /// Every component `s I`.
    Iso(f64),
    /// One random SPD matrix for every component.
    Shared,
    /// A random SPD matrix per component.
    Each,
}

pub(super) fn rand_mixture(rng: &mut Rng, d: usize, n: usize, spread: f64, covs: Covs) -> Mixture {
    let shared = rand_spd(rng, d, 0.6, 0.3);
    let mut m = Mixture::new(d).unwrap();
    for _ in 0..n {
        let w = rng.uniform(0.3, 1.7);
        let mean: Vec<f64> = (0..d).map(|_| rng.uniform(-spread, spread)).collect();
        let cov = match covs {
            Covs::Iso(s) => (0..d * d)
                .map(|k| if k % (d + 1) == 0 { s } else { 0.0 })
                .collect(),
            Covs::Shared => shared.clone(),
            Covs::Each => rand_spd(rng, d, 0.6, 0.3),
        };
        m.push(w, &mean, &cov).unwrap();
    }
    m
}

/// `ln sum_{i,j} w_a^i w_b^j N(m_b^j; m_a^i, P_a^i + P_b^j)` and `sum w w ln N`, computed naively.
fn ref_terms(a: &Mixture, b: &Mixture) -> (f64, f64) {
    let d = a.dim();
    let mut lns = Vec::new();
    let mut log_sum = 0.0;
    for i in 0..a.len() {
        for j in 0..b.len() {
            let s: Vec<f64> = a.cov(i).iter().zip(b.cov(j)).map(|(x, y)| x + y).collect();
            let c = cholesky("S", &s, d).unwrap();
            let l = ln_normal(b.mean(j), a.mean(i), &c);
            lns.push(a.weight(i).ln() + b.weight(j).ln() + l);
            log_sum += a.weight(i) * b.weight(j) * l;
        }
    }
    (ln_sum_exp(&lns), log_sum)
}

/// The distance computed naively from its definition.
pub(super) fn reference(spec: &DistanceSpec, f: &Mixture, g: &Mixture) -> f64 {
    let (ln_ff, _) = ref_terms(f, f);
    let (ln_fg, log_fg) = ref_terms(f, g);
    let (ln_gg, _) = ref_terms(g, g);
    match spec.kind {
        DistanceKind::CauchySchwarz => {
            let gg = if spec.include_desired_self {
                0.5 * ln_gg
            } else {
                0.0
            };
            spec.self_weight * (0.5 * ln_ff + gg - ln_fg)
        }
        _ => {
            let gg = if spec.include_desired_self {
                spec.desired_weight * ln_gg.exp()
            } else {
                0.0
            };
            let log = if spec.kind == DistanceKind::L2Quadratic {
                -spec.alpha * log_fg
            } else {
                0.0
            };
            spec.self_weight * ln_ff.exp() - 2.0 * spec.cross_weight * ln_fg.exp() + gg + log
        }
    }
}

pub(super) fn specs() -> Vec<DistanceSpec> {
    let l2 = DistanceSpec {
        kind: DistanceKind::L2,
        self_weight: 1.3,
        cross_weight: 0.7,
        desired_weight: 0.9,
        alpha: 0.0,
        include_desired_self: true,
    };
    vec![
        DistanceSpec {
            self_weight: 1.7,
            ..DistanceSpec::cauchy_schwarz()
        },
        l2,
        DistanceSpec {
            kind: DistanceKind::L2Quadratic,
            alpha: 0.4,
            ..l2
        },
    ]
}

fn general() -> EvalOptions {
    EvalOptions {
        fast_paths: false,
        ..EvalOptions::default()
    }
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |a, x| a.max(x.abs()))
}

fn assert_close(what: &str, got: &[f64], want: &[f64], rtol: f64) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    let scale = 1.0 + max_abs(want);
    for (k, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(
            (g - w).abs() <= rtol * scale,
            "{what}: entry {k}: got {g}, want {w} (scale {scale})"
        );
    }
}

/// Central differences of the value (gradient) and of the analytic gradient (dense Hessian).
fn fd_grad(c: &DistanceCost, x: &[f64], h: f64) -> Vec<f64> {
    (0..x.len())
        .map(|k| {
            let (mut xp, mut xm) = (x.to_vec(), x.to_vec());
            xp[k] += h;
            xm[k] -= h;
            (c.value(&xp) - c.value(&xm)) / (2.0 * h)
        })
        .collect()
}

fn fd_hess(c: &DistanceCost, x: &[f64], h: f64) -> Vec<f64> {
    let n = x.len();
    let mut out = vec![0.0; n * n];
    let (mut gp, mut gm) = (vec![0.0; n], vec![0.0; n]);
    for k in 0..n {
        let (mut xp, mut xm) = (x.to_vec(), x.to_vec());
        xp[k] += h;
        xm[k] -= h;
        c.value_grad(&xp, &mut gp);
        c.value_grad(&xm, &mut gm);
        for r in 0..n {
            out[r * n + k] = (gp[r] - gm[r]) / (2.0 * h);
        }
    }
    out
}

fn blocks_of(dense: &[f64], n: usize, d: usize) -> Vec<f64> {
    let nd = n * d;
    let mut b = vec![0.0; n * d * d];
    for i in 0..n {
        for r in 0..d {
            for c in 0..d {
                b[i * d * d + r * d + c] = dense[(i * d + r) * nd + i * d + c];
            }
        }
    }
    b
}

/// Checks value (against the reference), gradient and both Hessians (against differences).
fn check_all(spec: &DistanceSpec, f: &Mixture, g: &Mixture, opts: EvalOptions, tag: &str) {
    let c = DistanceCost::with_options(spec, f.weights(), f.covs(), g, opts).unwrap();
    let x = f.means();
    let (n, d) = (f.len(), f.dim());
    let v = c.value(x);
    let want = reference(spec, f, g);
    assert!(
        (v - want).abs() <= 1e-10 * (1.0 + want.abs()),
        "{tag}: value {v} vs reference {want}"
    );
    let mut grad = vec![0.0; x.len()];
    let v2 = c.value_grad(x, &mut grad);
    assert_eq!(v.to_bits(), v2.to_bits(), "{tag}: value_grad value");
    assert_close(
        &format!("{tag}: gradient"),
        &grad,
        &fd_grad(&c, x, 1e-5),
        1e-7,
    );
    let mut dense = vec![0.0; x.len() * x.len()];
    c.hess_dense(x, &mut dense);
    assert_close(
        &format!("{tag}: dense Hessian"),
        &dense,
        &fd_hess(&c, x, 1e-5),
        1e-6,
    );
    let mut blocks = vec![0.0; n * d * d];
    c.hess_blocks(x, &mut blocks);
    assert_close(
        &format!("{tag}: Hessian blocks"),
        &blocks,
        &blocks_of(&dense, n, d),
        1e-12,
    );
}

#[test]
fn derivatives_match_finite_differences_all_paths() {
    let mut rng = Rng::new(7);
    for d in [2, 3, 4, 6] {
        for covs in [Covs::Iso(0.6), Covs::Shared, Covs::Each] {
            let f = rand_mixture(&mut rng, d, 5, 1.5, covs);
            let g = rand_mixture(&mut rng, d, 4, 1.5, covs);
            for spec in specs() {
                for (name, opts) in [("default", EvalOptions::default()), ("general", general())] {
                    let tag = format!("d={d} {covs:?} {:?} {name}", spec.kind);
                    check_all(&spec, &f, &g, opts, &tag);
                }
            }
        }
    }
}

#[test]
fn mixed_layouts_and_on_the_fly_factors() {
    // f shared / g varied, f varied / g shared (collapsed log with per-component factors),
    // tables over budget (factors on the fly), the grid forced on.
    let mut rng = Rng::new(11);
    let d = 3;
    let on_the_fly = EvalOptions {
        table_budget: 0,
        ..general()
    };
    let grid = EvalOptions {
        grid: GridPolicy::Always,
        ..EvalOptions::default()
    };
    let cases = [
        (Covs::Shared, Covs::Each),
        (Covs::Each, Covs::Shared),
        (Covs::Each, Covs::Iso(0.4)),
        (Covs::Iso(0.25), Covs::Iso(0.25)),
    ];
    for (cf, cg) in cases {
        let f = rand_mixture(&mut rng, d, 6, 2.0, cf);
        let g = rand_mixture(&mut rng, d, 5, 2.0, cg);
        for spec in specs() {
            for (name, opts) in [
                ("fly", on_the_fly),
                ("grid", grid),
                ("default", EvalOptions::default()),
            ] {
                check_all(
                    &spec,
                    &f,
                    &g,
                    opts,
                    &format!("{cf:?}/{cg:?} {:?} {name}", spec.kind),
                );
            }
        }
    }
}

#[test]
fn strategies_are_the_intended_ones() {
    let mut rng = Rng::new(3);
    let spec = DistanceSpec::l2_mod(1.0, 0.5);
    let iso_f = rand_mixture(&mut rng, 3, 4, 1.0, Covs::Iso(0.25));
    let iso_g = rand_mixture(&mut rng, 3, 4, 1.0, Covs::Iso(0.25));
    let s = DistanceCost::new(&spec, &iso_f, &iso_g).unwrap().strategy();
    assert_eq!(
        (s.self_pairs, s.cross_pairs, s.log),
        (PairPath::Isotropic, PairPath::Isotropic, LogPath::Collapsed)
    );
    let sh = rand_mixture(&mut rng, 3, 4, 1.0, Covs::Shared);
    let each = rand_mixture(&mut rng, 3, 4, 1.0, Covs::Each);
    let s = DistanceCost::new(&spec, &sh, &sh).unwrap().strategy();
    assert_eq!(
        (s.self_pairs, s.cross_pairs),
        (PairPath::Shared, PairPath::Shared)
    );
    let s = DistanceCost::new(&spec, &sh, &each).unwrap().strategy();
    assert_eq!(
        (s.self_pairs, s.cross_pairs, s.log),
        (PairPath::Shared, PairPath::PerComponent, LogPath::PerPair)
    );
    let s = DistanceCost::new(&spec, &each, &iso_g).unwrap().strategy();
    assert_eq!(
        (s.self_pairs, s.cross_pairs, s.log),
        (
            PairPath::PerPairTable,
            PairPath::PerComponent,
            LogPath::Collapsed
        )
    );
    let s = DistanceCost::with_options(&spec, iso_f.weights(), iso_f.covs(), &iso_g, general())
        .unwrap()
        .strategy();
    assert_eq!(
        (s.self_pairs, s.cross_pairs, s.log),
        (
            PairPath::PerPairTable,
            PairPath::PerPairTable,
            LogPath::PerPair
        )
    );
    let fly = EvalOptions {
        table_budget: 0,
        ..general()
    };
    let s = DistanceCost::with_options(&spec, each.weights(), each.covs(), &each, fly)
        .unwrap()
        .strategy();
    assert_eq!(
        (s.self_pairs, s.cross_pairs),
        (PairPath::OnTheFly, PairPath::OnTheFly)
    );
}

#[test]
fn fast_and_general_paths_agree_bit_closely() {
    let mut rng = Rng::new(5);
    for covs in [Covs::Iso(0.5), Covs::Shared] {
        let f = rand_mixture(&mut rng, 3, 9, 2.0, covs);
        let g = rand_mixture(&mut rng, 3, 7, 2.0, covs);
        for spec in specs() {
            let fast = DistanceCost::new(&spec, &f, &g).unwrap();
            let slow =
                DistanceCost::with_options(&spec, f.weights(), f.covs(), &g, general()).unwrap();
            assert_ne!(fast.strategy(), slow.strategy());
            let nd = f.means().len();
            let (mut g1, mut g2) = (vec![0.0; nd], vec![0.0; nd]);
            let (v1, v2) = (
                fast.value_grad(f.means(), &mut g1),
                slow.value_grad(f.means(), &mut g2),
            );
            assert!((v1 - v2).abs() <= 1e-12 * (1.0 + v1.abs()), "{v1} vs {v2}");
            assert_close("gradient", &g1, &g2, 1e-12);
            let (mut h1, mut h2) = (vec![0.0; nd * nd], vec![0.0; nd * nd]);
            fast.hess_dense(f.means(), &mut h1);
            slow.hess_dense(f.means(), &mut h2);
            assert_close("Hessian", &h1, &h2, 1e-12);
        }
    }
}

#[test]
fn l2_is_non_negative_and_zero_at_the_target() {
    let mut rng = Rng::new(13);
    for covs in [Covs::Iso(0.25), Covs::Each] {
        let g = rand_mixture(&mut rng, 2, 6, 2.0, covs);
        let c = DistanceCost::new(&DistanceSpec::l2(), &g, &g).unwrap();
        let v = c.value(g.means());
        assert!(v.abs() < 1e-13, "L2 of g to itself: {v}");
        let mut grad = vec![0.0; g.means().len()];
        c.value_grad(g.means(), &mut grad);
        assert!(max_abs(&grad) < 1e-12, "gradient at the optimum: {grad:?}");
        for _ in 0..20 {
            let f = rand_mixture(&mut rng, 2, 5, 2.0, covs);
            let v = value(&DistanceSpec::l2(), &f, &g).unwrap();
            assert!(v > 0.0, "L2 {v}");
        }
    }
}

#[test]
fn cauchy_schwarz_properties() {
    let mut rng = Rng::new(17);
    let cs = DistanceSpec::cauchy_schwarz();
    for covs in [Covs::Iso(0.3), Covs::Each] {
        let g = rand_mixture(&mut rng, 3, 5, 2.0, covs);
        let mut f = g.clone();
        f.weights_mut().iter_mut().for_each(|w| *w *= 3.7);
        let v = value(&cs, &f, &g).unwrap();
        assert!(v.abs() < 1e-13, "CS of proportional intensities: {v}");
        for _ in 0..10 {
            let f = rand_mixture(&mut rng, 3, 4, 2.0, covs);
            let (a, b) = (value(&cs, &f, &g).unwrap(), value(&cs, &g, &f).unwrap());
            assert!(
                a > 0.0 && (a - b).abs() < 1e-12 * a.max(1.0),
                "CS {a} vs swapped {b}"
            );
        }
    }
}

#[test]
fn invariant_under_common_translation() {
    let mut rng = Rng::new(19);
    for covs in [Covs::Iso(0.5), Covs::Each] {
        let f = rand_mixture(&mut rng, 3, 5, 2.0, covs);
        let g = rand_mixture(&mut rng, 3, 4, 2.0, covs);
        let shift = |m: &Mixture| {
            let mut m = m.clone();
            for (k, v) in m.means_mut().iter_mut().enumerate() {
                *v += [3.5, -7.25, 11.0][k % 3];
            }
            m
        };
        let (fs, gs) = (shift(&f), shift(&g));
        for spec in specs() {
            let (a, b) = (
                value(&spec, &f, &g).unwrap(),
                value(&spec, &fs, &gs).unwrap(),
            );
            assert!(
                (a - b).abs() < 1e-11 * (1.0 + a.abs()),
                "{:?}: {a} vs {b}",
                spec.kind
            );
        }
    }
}

#[test]
fn log_term_pulls_far_components_towards_the_targets() {
    // One component far out at +x; the targets near the origin. The pure L2 gradient vanishes there,
    // the log term's gradient points away from the targets, so descent moves the component inwards.
    let p = [0.25, 0.0, 0.0, 0.25];
    let g =
        Mixture::with_shared_cov(2, &[1.0; 4], &[1., 1., -1., 1., -1., -1., 1., -1.], &p).unwrap();
    let f = Mixture::with_shared_cov(2, &[1.0; 2], &[30.0, 0.0, 0.0, -30.0], &p).unwrap();
    for opts in [EvalOptions::default(), general()] {
        let spec = DistanceSpec::paper_acceleration();
        let c = DistanceCost::with_options(&spec, f.weights(), f.covs(), &g, opts).unwrap();
        let mut grad = vec![0.0; 4];
        c.value_grad(f.means(), &mut grad);
        assert!(grad[0] > 1.0 && grad[1].abs() < 1e-9, "{grad:?}");
        assert!(grad[3] < -1.0 && grad[2].abs() < 1e-9, "{grad:?}");
        // The log term alone: alpha * w * B * S^-1 (m - centroid) = 1 * 4 * 2 * 30.
        assert!((grad[0] - 240.0).abs() < 1e-9, "{}", grad[0]);
        // Plain L2 there is flat.
        let l2 = DistanceSpec {
            kind: DistanceKind::L2,
            ..spec
        };
        let c = DistanceCost::with_options(&l2, f.weights(), f.covs(), &g, opts).unwrap();
        c.value_grad(f.means(), &mut grad);
        assert!(max_abs(&grad) < 1e-100, "{grad:?}");
    }
}

#[test]
fn far_apart_cauchy_schwarz_stays_finite_with_a_useful_gradient() {
    // J_fg underflows in plain arithmetic (q ~ 2 * 60^2); the log-domain sum keeps value and gradient.
    let p = [0.25, 0.0, 0.0, 0.25];
    let g = Mixture::with_shared_cov(2, &[1.0, 1.0], &[0.0, 0.0, 1.0, 0.0], &p).unwrap();
    let f = Mixture::with_shared_cov(2, &[1.0, 2.0], &[60.0, 0.0, 61.0, 1.0], &p).unwrap();
    for opts in [EvalOptions::default(), general()] {
        let cs = DistanceSpec::cauchy_schwarz();
        let c = DistanceCost::with_options(&cs, f.weights(), f.covs(), &g, opts).unwrap();
        let want = reference(&cs, &f, &g);
        let mut grad = vec![0.0; 4];
        let v = c.value_grad(f.means(), &mut grad);
        assert!(
            v.is_finite() && (v - want).abs() < 1e-9 * want,
            "{v} vs {want}"
        );
        // The nearer component is pulled (its gradient points away from the targets).
        assert!(grad[0] > 1.0, "{grad:?}");
        assert_close(
            "far CS gradient",
            &grad,
            &fd_grad(&c, f.means(), 1e-5),
            1e-7,
        );
        let mut dense = vec![0.0; 16];
        c.hess_dense(f.means(), &mut dense);
        assert_close(
            "far CS Hessian",
            &dense,
            &fd_hess(&c, f.means(), 1e-5),
            1e-6,
        );
    }
}

#[test]
fn position_marginal_of_full_state_mixtures() {
    // 4-D states (x, y, vx, vy): the distance over positions equals the one built from 2-D mixtures.
    let mut rng = Rng::new(23);
    let full_f = rand_mixture(&mut rng, 4, 5, 2.0, Covs::Each);
    let full_g = rand_mixture(&mut rng, 4, 3, 2.0, Covs::Each);
    let idx = [0, 1];
    let (f, g) = (
        full_f.marginal(&idx).unwrap(),
        full_g.marginal(&idx).unwrap(),
    );
    let mut pf = Mixture::new(2).unwrap();
    for i in 0..full_f.len() {
        let (m, c) = (full_f.mean(i), full_f.cov(i));
        pf.push(full_f.weight(i), &m[..2], &[c[0], c[1], c[4], c[5]])
            .unwrap();
    }
    for spec in specs() {
        let c = DistanceCost::new(&spec, &f, &g).unwrap();
        let direct = reference(&spec, &pf, &g);
        assert!((c.value(f.means()) - direct).abs() < 1e-10 * (1.0 + direct.abs()));
        // A full-state mixture against a position target is a dimension error.
        assert!(matches!(
            DistanceCost::new(&spec, &full_f, &g),
            Err(RfsError::Dimension { .. })
        ));
        check_all(&spec, &f, &g, EvalOptions::default(), "marginal");
    }
}

#[test]
fn errors_and_bad_inputs() {
    let p = [0.25, 0.0, 0.0, 0.25];
    let g = Mixture::with_shared_cov(2, &[1.0], &[0.0, 0.0], &p).unwrap();
    let cs = DistanceSpec::cauchy_schwarz();
    // Non-SPD covariance of f.
    let e = DistanceCost::from_parts(&cs, &[1.0], &[1.0, 2.0, 2.0, 1.0], &g).unwrap_err();
    assert!(matches!(e, RfsError::NotSpd { .. }), "{e}");
    assert!(e.to_string().contains("component 0"), "{e}");
    // Wrong covariance length, negative weight, non-finite spec.
    assert!(matches!(
        DistanceCost::from_parts(&cs, &[1.0], &p[..3], &g),
        Err(RfsError::Dimension { .. })
    ));
    assert!(DistanceCost::from_parts(&cs, &[-1.0], &p, &g).is_err());
    let bad = DistanceSpec {
        alpha: f64::NAN,
        ..DistanceSpec::l2()
    };
    assert!(matches!(
        DistanceCost::from_parts(&bad, &[1.0], &p, &g),
        Err(RfsError::NotFinite { .. })
    ));
    // Cauchy-Schwarz is undefined for an empty or weightless mixture.
    let empty = Mixture::new(2).unwrap();
    assert!(matches!(
        DistanceCost::new(&cs, &empty, &g),
        Err(RfsError::Invalid { .. })
    ));
    assert!(matches!(
        DistanceCost::new(&cs, &g, &empty),
        Err(RfsError::Invalid { .. })
    ));
    assert!(DistanceCost::from_parts(&cs, &[0.0], &p, &g).is_err());
    // L2 of an empty f is the constant desired self term.
    let c = DistanceCost::new(&DistanceSpec::l2(), &empty, &g).unwrap();
    let jgg = 1.0 / (2.0 * std::f64::consts::PI * 0.5);
    assert!((c.value(&[]) - jgg).abs() < 1e-15);
    // Bad positions: NaN from the trait, errors from try_*.
    let c = DistanceCost::new(&cs, &g, &g).unwrap();
    let mut grad = [0.0; 2];
    assert!(c.value(&[0.0]).is_nan());
    assert!(c.value_grad(&[f64::NAN, 0.0], &mut grad).is_nan() && grad[0].is_nan());
    assert!(matches!(
        c.try_value(&[0.0]),
        Err(RfsError::Dimension { .. })
    ));
    assert!(matches!(
        c.try_value(&[f64::INFINITY, 0.0]),
        Err(RfsError::NotFinite { .. })
    ));
    assert!(c.try_value_grad(&[0.0, 0.0], &mut [0.0; 3]).is_err());
    assert!(c.try_hess_blocks(&[0.0, 0.0], &mut [0.0; 3]).is_err());
    assert!(c.try_hess_dense(&[0.0, 0.0], &mut [0.0; 4]).is_ok());
}

#[test]
fn paper_constructors() {
    let a = DistanceSpec::paper_acceleration();
    assert_eq!(
        (a.self_weight, a.cross_weight, a.alpha),
        (600.0, 600.0, 1.0)
    );
    let w = DistanceSpec::paper_cw();
    assert_eq!(
        (w.self_weight, w.cross_weight, w.alpha),
        (300.0, 1200.0, 1.0 / 30.0)
    );
    let m = DistanceSpec::l2_mod(600.0, 1.0 / 600.0);
    assert!((m.alpha - 1.0).abs() < 1e-15 && m.include_desired_self);
}

#[test]
fn one_dimensional_and_five_dimensional() {
    let mut rng = Rng::new(29);
    for d in [1, 5] {
        let f = rand_mixture(&mut rng, d, 4, 1.0, Covs::Each);
        let g = rand_mixture(&mut rng, d, 3, 1.0, Covs::Iso(0.7));
        for spec in specs() {
            check_all(&spec, &f, &g, EvalOptions::default(), &format!("d={d}"));
        }
    }
}

mod grid;
