//! The GM-PHD parts one at a time: predict, update, reduce (prune, merge, cap), extract, validation,
//! and the optimised filter against the dense textbook reference.

use nalgebra::{DMatrix, DVector};
use rfs::Mixture;
use rfs::phd::{
    ComponentCap, GmPhd, PhdParams, ReduceWorkspace, SpawnComponent, UpdateWorkspace, cap, extract,
    merge, predict, prune, reduce, reference, sim, update, vo,
};

fn diag4(v: f64) -> Vec<f64> {
    (0..16).map(|i| if i % 5 == 0 { v } else { 0.0 }).collect()
}

fn no_birth_params() -> PhdParams {
    let mut p = vo::phd_params();
    p.birth = Mixture::new(4).unwrap();
    p
}

#[test]
fn without_births_or_measurements_cardinality_decays_by_ps_times_one_minus_pd() {
    let p = no_birth_params();
    let (ps, pd) = (p.p_s, p.sensor.p_detect);
    let prior = Mixture::with_shared_cov(
        4,
        &[1.0, 2.0, 0.7],
        &[
            0.0, 1.0, 0.0, 1.0, 500.0, 0.0, 500.0, 0.0, -300.0, 2.0, 100.0, -3.0,
        ],
        &diag4(25.0),
    )
    .unwrap();
    let mut f = GmPhd::with_prior(p, prior).unwrap();
    let model = vo::cv_model(1.0).unwrap();
    let mut n = f.expected_cardinality();
    let empty: Vec<Vec<f64>> = Vec::new();
    for _ in 0..2 {
        let rep = f.step(&model, None, &empty).unwrap();
        let expect = n * ps * (1.0 - pd);
        assert!(
            (rep.expected_cardinality - expect).abs() < 1e-12,
            "{} vs {expect}",
            rep.expected_cardinality
        );
        n = rep.expected_cardinality;
    }
}

#[test]
fn prediction_applies_survival_control_and_covariance() {
    let mut p = no_birth_params();
    p.spawn.push(SpawnComponent {
        weight: 0.05,
        f: DMatrix::identity(4, 4),
        d: vec![10.0, 0.0, -10.0, 0.0],
        q: DMatrix::identity(4, 4) * 4.0,
    });
    p.validate().unwrap();
    let model = vo::cv_model(1.0).unwrap();
    let post = Mixture::with_shared_cov(
        4,
        &[0.8, 0.4],
        &[1.0, 2.0, 3.0, 4.0, -5.0, 0.5, 7.0, -1.0],
        &diag4(9.0),
    )
    .unwrap();
    let u = [1.0, -2.0, 0.5, 0.25];
    let mut out = Mixture::new(4).unwrap();
    predict(&p, &model, &post, Some(&u), &mut out).unwrap();
    assert_eq!(out.len(), 2 + 2);
    for i in 0..2 {
        let m = DVector::from_column_slice(post.mean(i));
        let ui = DVector::from_column_slice(&u[2 * i..2 * i + 2]);
        let mp = &model.a * m + &model.b * ui;
        let pp = &model.a * DMatrix::from_row_slice(4, 4, post.cov(i)) * model.a.transpose() + &p.q;
        assert_eq!(out.weight(i), 0.99 * post.weight(i));
        for r in 0..4 {
            assert!((out.mean(i)[r] - mp[r]).abs() < 1e-12);
            for c in 0..4 {
                assert!((out.cov(i)[r * 4 + c] - pp[(r, c)]).abs() < 1e-12);
            }
        }
    }
    // Spawned: weight w_beta w, mean F m + d, no control.
    assert!((out.weight(2) - 0.05 * 0.8).abs() < 1e-15);
    assert_eq!(out.mean(2), &[11.0, 2.0, -7.0, 4.0]);
    // Controls must align with the posterior components.
    assert!(predict(&p, &model, &post, Some(&u[..3]), &mut out).is_err());
}

#[test]
fn update_matches_a_dense_kalman_computation() {
    let mut p = no_birth_params();
    p.gate = None;
    let pred = Mixture::from_components(
        4,
        &[0.9],
        &[10.0, 1.0, -20.0, 2.0],
        &[
            50.0, 5.0, 1.0, 0.0, 5.0, 4.0, 0.0, 0.5, 1.0, 0.0, 60.0, 6.0, 0.0, 0.5, 6.0, 5.0,
        ],
    )
    .unwrap();
    let z = vec![vec![17.0, -31.0]];
    let mut out = Mixture::new(4).unwrap();
    let mut ws = UpdateWorkspace::default();
    let st = update(&p, &pred, &z, 0.0, &mut out, &mut ws).unwrap();
    assert_eq!(st.pairs, 1);
    assert_eq!(out.len(), 2);
    // Missed detection.
    assert!((out.weight(0) - 0.02 * 0.9).abs() < 1e-15);
    assert_eq!(out.mean(0), pred.mean(0));
    // Dense: S, K, m + K nu, (I - K H) P, and the weight against kappa.
    let pm = DMatrix::from_row_slice(4, 4, pred.cov(0));
    let h = &p.h();
    let s = h * &pm * h.transpose() + &p.sensor.noise;
    let k = &pm * h.transpose() * s.clone().try_inverse().unwrap();
    let m = DVector::from_column_slice(pred.mean(0));
    let nu = DVector::from_column_slice(&z[0]) - h * &m;
    let mpost = &m + &k * &nu;
    let ppost = (DMatrix::identity(4, 4) - &k * h) * &pm;
    let q = (-0.5 * (nu.transpose() * s.clone().try_inverse().unwrap() * &nu)[(0, 0)]).exp()
        / (2.0 * std::f64::consts::PI * s.determinant().sqrt());
    let w = 0.98 * 0.9 * q / (p.kappa() + 0.98 * 0.9 * q);
    assert!(
        (out.weight(1) - w).abs() < 1e-12 * w.max(1.0),
        "{} vs {w}",
        out.weight(1)
    );
    for r in 0..4 {
        assert!((out.mean(1)[r] - mpost[r]).abs() < 1e-10);
        for c in 0..4 {
            assert!((out.cov(1)[r * 4 + c] - ppost[(r, c)]).abs() < 1e-9);
        }
    }
}

#[test]
fn update_rejects_bad_measurements_naming_the_index() {
    let p = vo::phd_params();
    let pred = vo::birth_intensity();
    let mut out = Mixture::new(4).unwrap();
    let mut ws = UpdateWorkspace::default();
    let nan = vec![vec![0.0, 0.0], vec![1.0, f64::NAN]];
    let e = update(&p, &pred, &nan, 0.0, &mut out, &mut ws).unwrap_err();
    assert!(e.to_string().contains("measurement 1"), "{e}");
    let wrong = vec![vec![0.0, 0.0], vec![0.0, 0.0], vec![1.0, 2.0, 3.0]];
    let e = update(&p, &pred, &wrong, 0.0, &mut out, &mut ws).unwrap_err();
    assert!(e.to_string().contains("measurement 2"), "{e}");
    // The filter's state is unchanged by a rejected scan.
    let mut f = GmPhd::new(p).unwrap();
    let model = vo::cv_model(1.0).unwrap();
    f.step(&model, None, &[vec![0.0, 0.0]]).unwrap();
    let before = f.snapshot();
    assert!(f.step(&model, None, &nan).is_err());
    assert_eq!(&before, f.state());
}

#[test]
fn merge_of_identical_components_keeps_weight_and_mean() {
    let m = Mixture::with_shared_cov(
        4,
        &[0.3, 0.45],
        &[1.0, 2.0, 3.0, 4.0, 1.0, 2.0, 3.0, 4.0],
        &diag4(10.0),
    )
    .unwrap();
    let r = merge(&m, 4.0).unwrap();
    assert_eq!(r.len(), 1);
    assert!((r.weight(0) - 0.75).abs() < 1e-15);
    for (a, b) in r.mean(0).iter().zip(m.mean(0)) {
        assert!((a - b).abs() < 1e-14);
    }
    for (a, b) in r.cov(0).iter().zip(m.cov(0)) {
        assert!((a - b).abs() < 1e-12);
    }
}

#[test]
fn merge_includes_the_spread_of_means() {
    let m = Mixture::with_shared_cov(1, &[1.0, 1.0], &[-1.0, 1.0], &[4.0]).unwrap();
    let r = merge(&m, 4.0).unwrap();
    assert_eq!(r.len(), 1);
    assert_eq!(r.mean(0), &[0.0]);
    assert!((r.cov(0)[0] - 5.0).abs() < 1e-14, "{}", r.cov(0)[0]);
    // Beyond U they stay apart.
    assert_eq!(merge(&m, 0.5).unwrap().len(), 2);
}

#[test]
fn prune_removes_only_what_is_below_t_and_cap_keeps_the_heaviest() {
    let w = [1e-6, 0.5, 1e-5, 0.2, 0.9, 0.2];
    let means: Vec<f64> = (0..6).map(|i| 100.0 * i as f64).collect();
    let m = Mixture::with_shared_cov(1, &w, &means, &[1.0]).unwrap();
    let p = prune(&m, 1e-5);
    assert_eq!(p.weights(), &[0.5, 1e-5, 0.2, 0.9, 0.2]);
    let c = cap(&m, 3).unwrap();
    assert_eq!(c.weights(), &[0.9, 0.5, 0.2]);
    // Ties broken by index: the first 0.2 (mean 300) is kept.
    assert_eq!(c.mean(2), &[300.0]);
    // The fused reduction agrees.
    let mut out = Mixture::new(1).unwrap();
    let st = rfs::phd::reduce::reduce_with(
        &m,
        1e-5,
        4.0,
        ComponentCap::Fixed(3),
        &mut out,
        &mut ReduceWorkspace::default(),
    )
    .unwrap();
    assert_eq!(st.pruned, 1);
    assert_eq!(out.weights(), &[0.9, 0.5, 0.2]);
}

#[test]
fn extraction_gives_round_w_estimates_above_one_half() {
    let m = Mixture::with_shared_cov(1, &[0.49, 0.51, 1.6, 2.4], &[1.0, 2.0, 3.0, 4.0], &[1.0])
        .unwrap();
    let e = extract(&m, 0.5);
    assert_eq!(
        e,
        vec![vec![2.0], vec![3.0], vec![3.0], vec![4.0], vec![4.0]]
    );
}

/// Pseudo-random mixture with clustered means, for merge comparisons.
fn random_mixture(n: usize, seed: u64) -> Mixture {
    let mut r = rfs::rng::TickRng::new(seed, rfs::rng::Stream::Init, 0);
    let mut m = Mixture::new(4).unwrap();
    for _ in 0..n {
        let c = (r.uniform() * 30.0).floor();
        let mean = [
            c * 40.0 + 5.0 * r.normal(),
            r.normal(),
            (c * 17.0) % 300.0 + 5.0 * r.normal(),
            r.normal(),
        ];
        let s = 5.0 + 50.0 * r.uniform() * r.uniform() * r.uniform() * 20.0;
        let cov = [
            s,
            0.3,
            0.1,
            0.0,
            0.3,
            2.0,
            0.0,
            0.1,
            0.1,
            0.0,
            s * 0.8,
            0.2,
            0.0,
            0.1,
            0.2,
            1.5,
        ];
        m.push(r.uniform(), &mean, &cov).unwrap();
    }
    m
}

#[test]
fn fast_merge_equals_brute_force_merge() {
    for seed in 0..5 {
        let m = random_mixture(400, seed);
        let mut p = vo::phd_params();
        p.prune_threshold = 0.0;
        p.cap = ComponentCap::Fixed(usize::MAX);
        let mut out = Mixture::new(4).unwrap();
        reduce(&p, &m, &mut out, &mut ReduceWorkspace::default()).unwrap();
        let brute = reference::reduce(&p, &m).unwrap();
        assert_eq!(out.len(), brute.len(), "seed {seed}");
        assert!(
            out.len() < 300,
            "the test should merge something: {}",
            out.len()
        );
        for i in 0..out.len() {
            assert!((out.weight(i) - brute.weight(i)).abs() < 1e-12);
            for (a, b) in out.mean(i).iter().zip(brute.mean(i)) {
                assert!((a - b).abs() < 1e-9);
            }
        }
    }
}

#[test]
fn optimised_filter_tracks_the_dense_reference() {
    let sim = sim::simulate(&vo::sim_params(7, 1.0).unwrap()).unwrap();
    let model = vo::cv_model(1.0).unwrap();
    let mut p = vo::phd_params();
    p.gate = None; // the reference does not gate
    let mut f = GmPhd::new(p.clone()).unwrap();
    let mut post = Mixture::new(4).unwrap();
    for scan in &sim.scans[..40] {
        let rep = f.step(&model, None, &scan.z).unwrap();
        post = reference::step(&p, &model, &post, None, &scan.z).unwrap();
        assert!(
            (rep.expected_cardinality - post.total_weight()).abs() < 1e-6,
            "k {}: {} vs {}",
            scan.k,
            rep.expected_cardinality,
            post.total_weight()
        );
        assert_eq!(
            rep.estimates.len(),
            extract(&post, 0.5).len(),
            "k {}",
            scan.k
        );
    }
}

#[test]
fn parameters_are_validated_with_names() {
    let good = vo::phd_params();
    good.validate().unwrap();
    let check = |f: &dyn Fn(&mut PhdParams), name: &str| {
        let mut p = good.clone();
        f(&mut p);
        let e = p.validate().unwrap_err().to_string();
        assert!(e.contains(name), "{e} should name {name}");
        assert!(GmPhd::new(p).is_err());
    };
    check(&|p| p.p_s = 1.5, "p_S");
    check(&|p| p.sensor.p_detect = f64::NAN, "p_D");
    check(
        &|p| p.sensor.noise = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]),
        "R",
    );
    check(&|p| p.q[(0, 0)] = -100.0, "Q");
    check(&|p| p.sensor.clutter_rate = -1.0, "clutter rate");
    check(&|p| p.sensor.region[0] = [0.0, 0.0], "sensor region");
    check(&|p| p.gate = Some(0.0), "gate");
    check(&|p| p.cap = ComponentCap::Fixed(0), "J_max");
    check(&|p| p.prune_threshold = f64::INFINITY, "prune");
    check(&|p| p.merge_threshold = -1.0, "merge");
    check(&|p| p.birth = Mixture::new(2).unwrap(), "birth");
    check(&|p| p.sensor.measured = vec![0, 1, 2, 3], "H");
    check(&|p| p.sensor.measured = vec![0, 4], "H");
}
