use rfs::safety::separation::*;

use crate::unit::test_rng::Lcg;

fn brute(pos: &[f64], d: usize) -> (f64, usize, usize) {
    let n = pos.len() / d;
    let mut best = (f64::INFINITY, 0, 0);
    for i in 0..n {
        for j in i + 1..n {
            let r = dist(&pos[i * d..(i + 1) * d], &pos[j * d..(j + 1) * d]);
            if r < best.0 {
                best = (r, i, j);
            }
        }
    }
    best
}

#[test]
fn the_grid_finds_the_closest_pair_brute_force_finds() {
    for (seed, n, d, spread) in [(1, 300, 2, 10.0), (2, 500, 3, 5.0), (3, 2, 2, 1.0)] {
        let mut r = Lcg(seed);
        // Clusters and outliers: the grid's cells follow the central density.
        let pos: Vec<f64> = (0..n * d)
            .map(|k| {
                let v = spread * r.next();
                if k % 97 == 0 { v * 1e3 } else { v }
            })
            .collect();
        let got = closest_pair(&pos, d).unwrap();
        let want = brute(&pos, d);
        assert_eq!((got.distance, got.i, got.j), want, "seed {seed}");
        let radius = 3.0 * want.0;
        let within = pairs_within(&pos, d, radius);
        let mut all = Vec::new();
        for i in 0..n {
            for j in i + 1..n {
                let q = dist(&pos[i * d..(i + 1) * d], &pos[j * d..(j + 1) * d]);
                if q < radius {
                    all.push((i, j, q));
                }
            }
        }
        assert_eq!(within, all);
    }
    assert!(closest_pair(&[1.0, 2.0], 2).is_none());
}

#[test]
fn two_agents_passing_between_samples_are_caught() {
    // Head-on at 10 m per instant: at the instants they are 5 m apart, in between they meet.
    let path = vec![vec![-5.0, 0.1, 5.0, 0.0], vec![5.0, 0.1, -5.0, 0.0]];
    let c = closest_during(&path, 2).unwrap();
    assert!((c.distance - 0.1).abs() < 1e-12, "{c:?}");
    assert!((c.at - 0.5).abs() < 1e-12);
}

#[test]
fn the_step_minimum_matches_brute_force_over_segments() {
    let mut r = Lcg(7);
    let (n, d, s) = (120, 2, 4);
    let path: Vec<Vec<f64>> = {
        let start: Vec<f64> = (0..n * d).map(|_| 20.0 * r.next()).collect();
        let vel: Vec<f64> = (0..n * d).map(|_| 2.0 * r.next() - 1.0).collect();
        (0..=s)
            .map(|k| {
                start
                    .iter()
                    .zip(&vel)
                    .map(|(p, v)| p + v * k as f64)
                    .collect()
            })
            .collect()
    };
    let got = closest_during(&path, d).unwrap();
    let mut want = f64::INFINITY;
    for k in 0..s {
        for i in 0..n {
            for j in i + 1..n {
                let (m, _) = segment_min(
                    &path[k][i * d..(i + 1) * d],
                    &path[k][j * d..(j + 1) * d],
                    &path[k + 1][i * d..(i + 1) * d],
                    &path[k + 1][j * d..(j + 1) * d],
                );
                want = want.min(m);
            }
        }
    }
    assert_eq!(got.distance, want);
}
