//! The grid searches of the GM-PHD update (measurements inside each component's gate box) and merge
//! (neighbours inside each seed's box) against the exhaustive searches they replace: the same
//! mixtures and statistics, bit for bit, on scenes built to stress the cells (thousands of
//! components, duplicated measurements, measurements on a lattice, wide components, one to three
//! measured coordinates).

use nalgebra::DMatrix;
use rfs::Mixture;
use rfs::phd::{ComponentCap, PhdParams, ReduceWorkspace, UpdateWorkspace, reduce, update, vo};
use rfs::rng::{Stream, TickRng};

fn assert_same(a: &Mixture, b: &Mixture, what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: component count");
    assert_eq!(a.weights(), b.weights(), "{what}: weights");
    assert_eq!(a.means(), b.means(), "{what}: means");
    assert_eq!(a.covs(), b.covs(), "{what}: covariances");
}

/// A predicted-looking intensity: `n` targets in a square of half-width `half`, each with a few
/// components near it (some wide, as fresh births are), plus components on a lattice.
fn scene(n: usize, half: f64, seed: u64) -> (Mixture, Vec<Vec<f64>>) {
    let mut r = TickRng::new(seed, Stream::Init, 0);
    let mut m = Mixture::new(4).unwrap();
    let mut truth = Vec::new();
    for i in 0..n {
        let x = [
            r.uniform_in(-half, half),
            r.normal(),
            r.uniform_in(-half, half),
            r.normal(),
        ];
        truth.push(x);
        for k in 0..(1 + i % 3) {
            let s = if k == 2 {
                900.0
            } else {
                20.0 + 60.0 * r.uniform()
            };
            let mean = [x[0] + 3.0 * r.normal(), x[1], x[2] + 3.0 * r.normal(), x[3]];
            let cov = [
                s, 0.4, 0.0, 0.0, 0.4, 4.0, 0.0, 0.0, 0.0, 0.0, s, 0.4, 0.0, 0.0, 0.4, 4.0,
            ];
            m.push(r.uniform() * 0.9 + 1e-4, &mean, &cov).unwrap();
        }
    }
    for i in 0..40 {
        let v = -half + (i as f64) * half / 20.0;
        m.push(
            0.3,
            &[v, 0.0, v, 0.0],
            &[
                100.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 100.0, 0.0, 0.0, 0.0, 0.0, 1.0,
            ],
        )
        .unwrap();
    }
    // Measurements: detections, clutter, exact duplicates and a lattice of exact values.
    let mut z = Vec::new();
    for x in &truth {
        if r.uniform() < 0.95 {
            z.push(vec![x[0] + 5.0 * r.normal(), x[1], x[2] + 5.0 * r.normal()]);
        }
    }
    for _ in 0..n / 4 {
        z.push(vec![
            r.uniform_in(-half, half),
            r.normal(),
            r.uniform_in(-half, half),
        ]);
    }
    for i in 0..30 {
        let v = -half + (i as f64) * half / 15.0;
        z.push(vec![v, 0.0, v]);
        z.push(vec![v, 0.0, v]);
    }
    (m, z)
}

fn params(measured: &[usize], half: f64) -> PhdParams {
    let nz = measured.len();
    let mut p = vo::phd_params();
    p.sensor.measured = measured.to_vec();
    p.sensor.noise = DMatrix::identity(nz, nz) * 25.0;
    p.sensor.region = vec![[-half, half]; nz];
    p.sensor.clutter_rate = 50.0;
    p.validate().unwrap();
    p
}

#[test]
fn grid_update_equals_the_exhaustive_update() {
    for (seed, n, half) in [(1, 800, 4000.0), (2, 150, 400.0), (3, 50, 50.0)] {
        let (pred, z) = scene(n, half, seed);
        for measured in [vec![0], vec![0, 2], vec![0, 1, 2]] {
            let p = params(&measured, half);
            let scan: Vec<Vec<f64>> = z
                .iter()
                .map(|v| measured.iter().map(|&k| v[k]).collect())
                .collect();
            for min_weight in [0.0, p.prune_threshold] {
                let (mut a, mut b) = (Mixture::new(4).unwrap(), Mixture::new(4).unwrap());
                let sa = update(
                    &p,
                    &pred,
                    &scan,
                    min_weight,
                    &mut a,
                    &mut UpdateWorkspace::default(),
                )
                .unwrap();
                let sb = update(
                    &p,
                    &pred,
                    &scan,
                    min_weight,
                    &mut b,
                    &mut UpdateWorkspace::exhaustive(),
                )
                .unwrap();
                let what = format!("seed {seed}, measured {measured:?}, min weight {min_weight}");
                assert_eq!(sa, sb, "{what}: statistics");
                assert!(
                    sa.pairs > n / 2,
                    "{what}: the scene should gate pairs: {sa:?}"
                );
                assert_same(&a, &b, &what);
            }
        }
    }
    // The workspace is reused across scans of different sizes.
    let p = params(&[0, 2], 8000.0);
    let mut ws = UpdateWorkspace::default();
    for (seed, n) in [(4, 800), (5, 10), (6, 0), (7, 300)] {
        let (pred, z) = scene(n.max(1), 8000.0, seed);
        let scan: Vec<Vec<f64>> = z.iter().take(n).map(|v| vec![v[0], v[2]]).collect();
        let (mut a, mut b) = (Mixture::new(4).unwrap(), Mixture::new(4).unwrap());
        let sa = update(&p, &pred, &scan, 0.0, &mut a, &mut ws).unwrap();
        let sb = update(
            &p,
            &pred,
            &scan,
            0.0,
            &mut b,
            &mut UpdateWorkspace::exhaustive(),
        )
        .unwrap();
        assert_eq!(sa, sb, "reused workspace, seed {seed}");
        assert_same(&a, &b, "reused workspace");
    }
}

#[test]
fn grid_merge_equals_the_exhaustive_merge() {
    for (seed, n, half) in [(11, 800, 1500.0), (12, 100, 150.0), (13, 30, 10.0)] {
        // Merge the updated intensity of a scene, as the filter does.
        let (pred, z) = scene(n, half, seed);
        let p = params(&[0, 2], half);
        let scan: Vec<Vec<f64>> = z.iter().map(|v| vec![v[0], v[2]]).collect();
        let mut upd = Mixture::new(4).unwrap();
        update(
            &p,
            &pred,
            &scan,
            p.prune_threshold,
            &mut upd,
            &mut UpdateWorkspace::default(),
        )
        .unwrap();
        for input in [&pred, &upd] {
            for u in [4.0, 0.0, 50.0] {
                let mut p = p.clone();
                p.merge_threshold = u;
                p.cap = ComponentCap::Fixed(usize::MAX);
                let (mut a, mut b) = (Mixture::new(4).unwrap(), Mixture::new(4).unwrap());
                let sa = reduce(&p, input, &mut a, &mut ReduceWorkspace::default()).unwrap();
                let sb = reduce(&p, input, &mut b, &mut ReduceWorkspace::exhaustive()).unwrap();
                let what = format!("seed {seed}, {} components, U = {u}", input.len());
                assert_eq!(sa, sb, "{what}: statistics");
                if u > 0.0 {
                    assert!(
                        a.len() < input.len(),
                        "{what}: the scene should merge something"
                    );
                }
                assert_same(&a, &b, &what);
            }
        }
    }
}
