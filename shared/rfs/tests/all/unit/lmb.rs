use nalgebra::DMatrix;
use rfs::dynamics::LinearModel;
use rfs::gaussian::LN_2PI;
use rfs::lmb::*;
use rfs::mixture::Mixture;
use rfs::phd::vo;
use rfs::phd::{ComponentCap, PhdParams};

/// A 2-D random walk observed directly: state `[x, y]`, `A = I`, no control, `H = I`, `R = r I`.
fn walk(r_noise: f64, p_d: f64, clutter: f64) -> (LinearModel, LmbParams) {
    let model = LinearModel {
        name: "walk".into(),
        dt: 1.0,
        a: DMatrix::identity(2, 2),
        b: DMatrix::zeros(2, 1),
        position_indices: vec![0, 1],
        velocity_indices: vec![],
    };
    let phd = PhdParams {
        p_s: 1.0,
        sensor: rfs::measurement::SensorModel {
            measured: vec![0, 1],
            p_detect: p_d,
            noise: DMatrix::identity(2, 2) * r_noise,
            clutter_rate: clutter,
            region: vec![[-10.0, 10.0]; 2],
        },
        q: DMatrix::zeros(2, 2),
        birth: Mixture::new(2).unwrap(),
        spawn: vec![],
        prune_threshold: 0.0,
        merge_threshold: 0.0,
        cap: ComponentCap::Fixed(1000),
        gate: Some(30.0),
        likelihood_cutoff: 0.0,
        extraction_threshold: 0.5,
    };
    let mut p = LmbParams::new(phd);
    p.track_components = 1000;
    p.existence_prune = 1e-12;
    (model, p)
}

fn ln_normal(z: &[f64], m: &[f64], var: f64) -> f64 {
    let d2: f64 = z.iter().zip(m).map(|(a, b)| (a - b) * (a - b)).sum::<f64>() / var;
    -0.5 * (2.0 * LN_2PI + 2.0 * var.ln() + d2)
}

/// The exact labeled posterior by enumerating every hypothesis (which tracks exist, which
/// measurement each existing one takes): each track's existence and posterior mean.
fn brute_force(
    r: &[f64],
    means: &[[f64; 2]],
    p0: f64,
    rn: f64,
    p_d: f64,
    kappa: f64,
    z: &[[f64; 2]],
) -> (Vec<f64>, Vec<[f64; 2]>) {
    let n = r.len();
    let s = p0 + rn;
    let gain = p0 / s;
    let mut total = 0.0;
    let mut ex = vec![0.0; n];
    let mut mean = vec![[0.0; 2]; n];
    // Per track: 0 = absent, 1 = missed, 2 + j = takes z_j.
    let radix = 2 + z.len();
    for mut code in 0..radix.pow(n as u32) {
        let mut c = vec![0; n];
        for v in c.iter_mut() {
            *v = code % radix;
            code /= radix;
        }
        let mut taken = vec![false; z.len()];
        let mut ok = true;
        let mut w = 1.0;
        for t in 0..n {
            match c[t] {
                0 => w *= 1.0 - r[t],
                1 => w *= r[t] * (1.0 - p_d),
                j => {
                    let j = j - 2;
                    ok &= !taken[j];
                    taken[j] = true;
                    w *= r[t] * p_d * ln_normal(&z[j], &means[t], s).exp() / kappa;
                }
            }
        }
        if !ok {
            continue;
        }
        total += w;
        for t in 0..n {
            let m = match c[t] {
                0 => continue,
                1 => means[t],
                j => {
                    let z = z[j - 2];
                    [
                        means[t][0] + gain * (z[0] - means[t][0]),
                        means[t][1] + gain * (z[1] - means[t][1]),
                    ]
                }
            };
            ex[t] += w;
            mean[t][0] += w * m[0];
            mean[t][1] += w * m[1];
        }
    }
    for t in 0..n {
        mean[t][0] /= ex[t];
        mean[t][1] /= ex[t];
        ex[t] /= total;
    }
    (ex, mean)
}

fn prior(r: &[f64], means: &[[f64; 2]], p0: f64) -> Mixture {
    let mut m = Mixture::new(2).unwrap();
    for (ri, mi) in r.iter().zip(means) {
        m.push(*ri, mi, &[p0, 0.0, 0.0, p0]).unwrap();
    }
    m
}

fn posterior_mean(f: &Lmb, i: usize) -> [f64; 2] {
    let d = &f.state().density;
    let mut m = [0.0; 2];
    for c in f.state().components(i) {
        m[0] += d.weight(c) * d.mean(c)[0];
        m[1] += d.weight(c) * d.mean(c)[1];
    }
    m
}

#[test]
fn the_update_matches_an_enumeration_of_every_labeled_hypothesis() {
    let (p0, rn, p_d, clutter) = (0.3, 0.2, 0.9, 4.0);
    let kappa = clutter / 400.0;
    // (existences, track means, measurements)
    type Case<'a> = (&'a [f64], &'a [[f64; 2]], &'a [[f64; 2]]);
    let cases: [Case; 4] = [
        (
            &[0.9, 0.6],
            &[[0.0, 0.0], [0.8, 0.1]],
            &[[0.3, 0.1], [0.5, -0.2]],
        ),
        (
            &[0.95, 0.5, 0.2],
            &[[0.0, 0.0], [0.6, 0.0], [0.2, 0.7]],
            &[[0.1, 0.0], [0.5, 0.3], [0.0, 0.9], [0.4, 0.4]],
        ),
        // Two clusters far apart: the filter solves two groups, the enumeration one problem.
        (
            &[0.8, 0.7, 0.99],
            &[[0.0, 0.0], [0.4, 0.0], [7.0, 7.0]],
            &[[0.2, 0.1], [7.1, 6.8], [0.3, -0.1]],
        ),
        (
            &[0.5, 0.5, 0.5],
            &[[0.0, 0.0], [0.1, 0.0], [0.0, 0.1]],
            &[[0.05, 0.05]],
        ),
    ];
    for (case, (r, means, z)) in cases.iter().enumerate() {
        let (model, params) = walk(rn, p_d, clutter);
        let mut f = Lmb::with_prior(params, &prior(r, means, p0)).unwrap();
        let rep = f.step(&model, None, z).unwrap();
        let (ex, mean) = brute_force(r, means, p0, rn, p_d, kappa, z);
        assert_eq!(f.state().len(), r.len(), "case {case}");
        for t in 0..r.len() {
            let got = f.state().existence[t];
            assert!(
                (got - ex[t]).abs() < 1e-12,
                "case {case} track {t}: r {got} vs {}",
                ex[t]
            );
            let m = posterior_mean(&f, t);
            for a in 0..2 {
                assert!((m[a] - mean[t][a]).abs() < 1e-10, "case {case} track {t}");
            }
        }
        if case == 2 {
            assert_eq!(rep.groups.groups, 2, "two independent groups");
        }
    }
}

#[test]
fn sampled_groups_approach_the_exact_update() {
    let (p0, rn, p_d, clutter) = (0.3, 0.2, 0.9, 4.0);
    let r = [0.9, 0.8, 0.7, 0.95, 0.6];
    let means = [[0.0, 0.0], [0.5, 0.0], [0.0, 0.5], [0.5, 0.5], [0.25, 0.25]];
    let z = [
        [0.1, 0.0],
        [0.4, 0.1],
        [0.0, 0.4],
        [0.6, 0.6],
        [0.3, 0.2],
        [0.9, 0.9],
    ];
    let run = |hypotheses: usize| {
        let (model, mut params) = walk(rn, p_d, clutter);
        params.hypotheses = hypotheses;
        params.gibbs_sweeps = 30_000;
        let mut f = Lmb::with_prior(params, &prior(&r, &means, p0)).unwrap();
        let rep = f.step(&model, None, &z).unwrap();
        (f.state().existence.clone(), rep.groups)
    };
    let (exact, g0) = run(1_000_000);
    let (sampled, g1) = run(1);
    assert_eq!((g0.sampled, g1.sampled), (0, 1));
    for t in 0..r.len() {
        let e = (exact[t] - sampled[t]).abs();
        assert!(e < 2e-3, "track {t}: {} vs {} exact", sampled[t], exact[t]);
    }
}

fn vo_lmb() -> LmbParams {
    let mut p = LmbParams::new(vo::phd_params());
    p.seed = 2006;
    p
}

/// Cardinality error and label switches of the LMB and the GM-PHD on Vo's simulated scans.
#[test]
fn on_vos_scenario_the_count_beats_the_phds_and_labels_hold() {
    let model = vo::cv_model(1.0).unwrap();
    let sim = rfs::phd::sim::simulate(&vo::sim_params(11, 0.0).unwrap()).unwrap();
    let mut lmb = Lmb::with_prior(vo_lmb(), &Mixture::new(4).unwrap()).unwrap();
    let mut phd = rfs::phd::GmPhd::new(vo::phd_params()).unwrap();
    let (mut e_lmb, mut e_phd) = (0.0, 0.0);
    // Truth id -> the label last seen nearest to it (within 20 m), to count switches.
    let mut last: std::collections::BTreeMap<u64, Label> = Default::default();
    let (mut switches, mut target_scans) = (0, 0);
    for (scan, truth) in sim.scans.iter().zip(&sim.truth) {
        let rep = lmb.step(&model, None, &scan.z).unwrap();
        let prep = phd.step(&model, None, &scan.z).unwrap();
        let n = truth.x.len() as f64;
        e_lmb += (rep.cardinality.mean - n).abs();
        e_phd += (prep.expected_cardinality - n).abs();
        let ids = truth.id.as_ref().unwrap();
        for (x, id) in truth.x.iter().zip(ids) {
            // Nearest in the full state (targets cross at one point, at different velocities).
            let dist = |e: &Vec<f64>| e.iter().zip(x).map(|(a, b)| (a - b) * (a - b)).sum::<f64>();
            let near = rep
                .tracks_extracted
                .iter()
                .zip(&rep.estimates)
                .filter(|(_, e)| (e[0] - x[0]).hypot(e[2] - x[2]) < 20.0)
                .min_by(|a, b| dist(a.1).total_cmp(&dist(b.1)));
            if let Some((&i, _)) = near {
                target_scans += 1;
                let l = lmb.state().labels[i];
                if let Some(prev) = last.insert(*id, l)
                    && prev != l
                {
                    switches += 1;
                }
            }
        }
    }
    let k = sim.scans.len() as f64;
    let (mae_lmb, mae_phd) = (e_lmb / k, e_phd / k);
    assert!(mae_lmb < 0.5 * mae_phd, "LMB {mae_lmb} vs PHD {mae_phd}");
    assert!(target_scans > 500, "{target_scans} target-scans matched");
    assert!(
        100 * switches < target_scans,
        "{switches} label switches in {target_scans} target-scans"
    );
}

#[test]
fn same_scans_same_bits_and_snapshots_restore() {
    let model = vo::cv_model(1.0).unwrap();
    let sim = rfs::phd::sim::simulate(&vo::sim_params(5, 0.0).unwrap()).unwrap();
    let mut a = Lmb::with_prior(vo_lmb(), &Mixture::new(4).unwrap()).unwrap();
    let mut b = a.clone();
    let mut snap = None;
    for (i, scan) in sim.scans.iter().enumerate().take(40) {
        let ra = a.step(&model, None, &scan.z).unwrap();
        if i == 20 {
            snap = Some(a.snapshot());
        }
        let rb = b.step(&model, None, &scan.z).unwrap();
        assert_eq!(ra, rb);
    }
    let mut c = Lmb::with_prior(vo_lmb(), &Mixture::new(4).unwrap()).unwrap();
    c.restore(snap.unwrap()).unwrap();
    let mut d = Lmb::with_prior(vo_lmb(), &Mixture::new(4).unwrap()).unwrap();
    for scan in sim.scans.iter().take(21) {
        d.step(&model, None, &scan.z).unwrap();
    }
    assert_eq!(c.state(), d.state());
}

#[test]
fn bad_input_names_the_problem() {
    let (model, params) = walk(0.2, 0.9, 4.0);
    let mut p = params.clone();
    p.existence_prune = 1.0;
    let e = Lmb::with_prior(p, &Mixture::new(2).unwrap()).unwrap_err();
    assert!(e.to_string().contains("existence_prune"), "{e}");
    let mut p = params.clone();
    p.track_components = 0;
    let e = Lmb::with_prior(p, &Mixture::new(2).unwrap()).unwrap_err();
    assert!(e.to_string().contains("track_components"), "{e}");
    let mut p = params.clone();
    p.phd.sensor.clutter_rate = 0.0;
    let e = Lmb::with_prior(p, &Mixture::new(2).unwrap()).unwrap_err();
    assert!(e.to_string().contains("clutter"), "{e}");
    let e = Lmb::with_prior(params.clone(), &prior(&[2.0], &[[0.0, 0.0]], 1.0)).unwrap_err();
    assert!(e.to_string().contains("prior component 0"), "{e}");
    let mut f = Lmb::with_prior(params, &prior(&[0.9], &[[0.0, 0.0]], 1.0)).unwrap();
    let before = f.snapshot();
    let e = f.step(&model, None, &[[f64::NAN, 0.0]]).unwrap_err();
    assert!(e.to_string().contains("measurement 0"), "{e}");
    assert_eq!(f.snapshot(), before, "state unchanged on error");
    let mut broken = before.clone();
    broken.existence[0] = 1.5;
    assert!(f.restore(broken).is_err());
}

#[test]
fn a_measurement_no_track_takes_starts_a_track_from_the_birth_intensity() {
    let (rn, p_d, clutter) = (0.2, 0.9, 4.0);
    let kappa = clutter / 400.0;
    let (model, mut params) = walk(rn, p_d, clutter);
    let (wb, pb) = (0.1, 2.0);
    params
        .phd
        .birth
        .push(wb, &[1.0, 1.0], &[pb, 0.0, 0.0, pb])
        .unwrap();
    // One track far from the birth; three measurements: its own, two near the birth.
    let mut f = Lmb::with_prior(params, &prior(&[0.9], &[[-6.0, -6.0]], 0.3)).unwrap();
    let z = [[-6.1, -5.9], [1.2, 0.8], [0.7, 1.3]];
    f.step(&model, None, &z).unwrap();
    let st = f.state();
    assert_eq!(st.len(), 3, "the track and two new ones");
    assert_eq!(st.labels[1], Label { birth: 1, index: 1 });
    assert_eq!(st.labels[2], Label { birth: 1, index: 2 });
    for (i, zj) in [(1, z[1]), (2, z[2])] {
        let e = p_d * wb * ln_normal(&zj, &[1.0, 1.0], pb + rn).exp();
        let want = e / (kappa + e);
        assert!(
            (st.existence[i] - want).abs() < 1e-12,
            "{} vs {want}",
            st.existence[i]
        );
        let g = pb / (pb + rn);
        let m = posterior_mean(&f, i);
        for a in 0..2 {
            assert!((m[a] - (1.0 + g * (zj[a] - 1.0))).abs() < 1e-12);
        }
    }
    // The far track kept its measurement (and the near ones are not explained by it).
    assert!(st.existence[0] > 0.99);
}

#[test]
fn a_group_far_over_the_budget_is_sampled_and_stays_a_distribution() {
    // 40 tracks and 40 measurements, every pair gated: one group of about 41^40 hypotheses.
    let (model, mut params) = walk(0.2, 0.9, 4.0);
    params.gibbs_sweeps = 200;
    let r: Vec<f64> = (0..40).map(|i| 0.5 + 0.012 * i as f64).collect();
    let means: Vec<[f64; 2]> = (0..40).map(|i| [0.02 * i as f64, 0.0]).collect();
    let z: Vec<[f64; 2]> = (0..40).map(|i| [0.02 * i as f64 + 0.005, 0.01]).collect();
    let mut f = Lmb::with_prior(params, &prior(&r, &means, 0.3)).unwrap();
    let rep = f.step(&model, None, &z).unwrap();
    assert_eq!(
        (rep.groups.groups, rep.groups.largest, rep.groups.sampled),
        (1, 40, 1)
    );
    assert!(rep.groups.hypotheses > 1);
    let st = f.state();
    assert_eq!(st.labels.iter().filter(|l| l.birth == 0).count(), 40);
    for &e in &st.existence {
        assert!((0.0..=1.0).contains(&e));
    }
    // Detected with p_D = 0.9 against little clutter: every track is confirmed.
    assert!(
        st.existence[..40].iter().all(|&e| e > 0.9),
        "{:?}",
        st.existence
    );
}

mod assoc;
mod cardinality;
