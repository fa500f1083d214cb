//! Vo & Ma's standard linear-Gaussian scenario, simulated by `phd::sim`, filtered by `GmPhd`.

use rfs::metrics::ospa;
use rfs::phd::{GmPhd, sim, vo};

const SEED: u64 = 2006;

struct Run {
    ospa: Vec<f64>,
    card_err: Vec<f64>,
    estimates: Vec<Vec<Vec<f64>>>,
    truth: sim::Simulation,
}

fn run(seed: u64, sigma_truth: f64) -> Run {
    let sp = vo::sim_params(seed, sigma_truth).unwrap();
    let simulation = sim::simulate(&sp).unwrap();
    let model = vo::cv_model(1.0).unwrap();
    let mut f = GmPhd::new(vo::phd_params()).unwrap();
    let (mut o, mut c, mut e) = (Vec::new(), Vec::new(), Vec::new());
    for (scan, truth) in simulation.scans.iter().zip(&simulation.truth) {
        let rep = f.step(&model, None, &scan.z).unwrap();
        let d = ospa(&truth.x, &rep.estimates, &[0, 2], 100.0, 1.0).unwrap();
        o.push(d.distance);
        c.push((rep.estimates.len() as f64 - truth.x.len() as f64).abs());
        e.push(rep.estimates);
    }
    Run {
        ospa: o,
        card_err: c,
        estimates: e,
        truth: simulation,
    }
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

#[test]
fn vo_scenario_ospa_and_cardinality() {
    let r = run(SEED, 1.0);
    // Vo's schedule: 3, 6, 8, 10 targets, two dying at 70, two more born at 80; with truth process
    // noise a target that leaves the region dies there, so the counts are at most the schedule's.
    let schedule = |k: usize| match k {
        0..19 => 3,
        19..39 => 6,
        39..59 => 8,
        59..70 => 10,
        70..79 => 8,
        _ => 10,
    };
    let counts: Vec<usize> = r.truth.truth.iter().map(|t| t.x.len()).collect();
    assert_eq!(counts.len(), 100);
    for (k, &n) in counts.iter().enumerate() {
        assert!(n <= schedule(k), "k {k}: {n} targets");
    }
    assert_eq!(
        &counts[..59],
        &(0..59).map(schedule).collect::<Vec<_>>()[..]
    );
    let noiseless = run(SEED, 0.0);
    let exact: Vec<usize> = noiseless.truth.truth.iter().map(|t| t.x.len()).collect();
    assert_eq!(exact, (0..100).map(schedule).collect::<Vec<_>>());
    let (o0, c0) = (mean(&noiseless.ospa[2..]), mean(&noiseless.card_err));
    eprintln!("Vo scenario, noiseless truth: mean OSPA {o0:.2} m, cardinality MAE {c0:.3}");
    assert!(o0 < 20.0 && c0 < 0.6);
    let m_ospa = mean(&r.ospa[2..]);
    let mae = mean(&r.card_err);
    eprintln!(
        "Vo scenario seed {SEED}: mean OSPA (c=100, p=1, from step 3) {m_ospa:.2} m, cardinality MAE {mae:.3}"
    );
    assert!(m_ospa < 20.0, "mean OSPA {m_ospa}");
    assert!(mae < 0.6, "cardinality MAE {mae}");
}

#[test]
fn targets_at_birth_locations_are_picked_up_within_three_scans() {
    let r = run(SEED, 1.0);
    let sp = vo::sim_params(SEED, 1.0).unwrap();
    for (i, t) in sp.targets.iter().enumerate() {
        let mut found = None;
        for k in t.birth..t.birth + 3 {
            let frame = &r.truth.truth[k as usize];
            let pos = frame
                .id
                .as_ref()
                .unwrap()
                .iter()
                .position(|&id| id == i as u64);
            let Some(pos) = pos else { continue };
            let x = &frame.x[pos];
            if r.estimates[k as usize]
                .iter()
                .any(|e| ((e[0] - x[0]).powi(2) + (e[2] - x[2]).powi(2)).sqrt() < 50.0)
            {
                found = Some(k - t.birth);
                break;
            }
        }
        assert!(
            found.is_some(),
            "target {i} born at {} not picked up in 3 scans",
            t.birth
        );
    }
}

#[test]
fn same_seed_same_result_and_snapshot_restore() {
    let a = run(SEED, 1.0);
    let b = run(SEED, 1.0);
    assert_eq!(a.estimates, b.estimates);
    assert_eq!(a.truth, b.truth);
    let c = sim::simulate(&vo::sim_params(SEED + 1, 1.0).unwrap()).unwrap();
    assert_ne!(a.truth.scans, c.scans);

    // Snapshot at step 50, run on, restore and rerun: bit-identical posteriors.
    let model = vo::cv_model(1.0).unwrap();
    let mut f = GmPhd::new(vo::phd_params()).unwrap();
    for s in &a.truth.scans[..50] {
        f.step(&model, None, &s.z).unwrap();
    }
    let snap = f.snapshot();
    for s in &a.truth.scans[50..60] {
        f.step(&model, None, &s.z).unwrap();
    }
    let first = f.posterior().clone();
    f.restore(snap).unwrap();
    for s in &a.truth.scans[50..60] {
        f.step(&model, None, &s.z).unwrap();
    }
    assert_eq!(&first, f.posterior());
}
